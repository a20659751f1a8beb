"""The paper's two S-RNN insights on motion, run on the mocap task: hybrid motion (one model's nodeRNN put into
another, :func:`srnn_models.hybrid.swap_node_rnn`) and the memory cells of a nodeRNN ranked by a quantity of the
motion (:mod:`srnn_models.cells`). The command line is :mod:`srnn_models.tasks.mocap_skeleton`.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from .commands import CommandError, set_threads
from .motion_task import load_predictor, play_protocol, protocol_env, skeleton_of

__all__ = ["run_hybrid", "run_cells", "parse_quantity"]


# --------------------------------------------------------------------------------------------------- shared
def _checkpoint(path: str) -> tuple[str, dict[str, Any]]:
    from .train import checkpoint_file, load_checkpoint

    path = str(checkpoint_file(path))
    extra = load_checkpoint(path).get("extra") or {}
    if extra.get("task") != "mocap" or "model" not in extra:
        raise CommandError(f"{path}: not a checkpoint of `srnn train --task mocap`")
    return path, extra


def _model(args: argparse.Namespace, path: str):
    """(model, stats, checkpoint path) of a trained mocap S-RNN; the first one also sets the skeleton."""
    path, extra = _checkpoint(path)
    if args.skeleton is None and getattr(args, "_skeleton", None) is None and extra.get("skeleton") is not None:
        args.skeleton = extra["skeleton"]
    model, stats, _ = load_predictor(extra["model"], path, args, {})
    return model, stats, path


def _play(model, stats, args):
    from .predictor import ModelPredictor

    env = protocol_env(args, stats)
    try:
        return play_protocol(env, ModelPredictor(model, env.task.graph, env.single_action_space)), env.task
    finally:
        env.close()


def run_hybrid(args: argparse.Namespace) -> int:
    from srnn_envs.mocap import skeleton as pictures
    from srnn_envs.mocap.metrics import at_horizons, format_table, mean_over_windows
    from srnn_envs.mocap.protocol import N_WINDOWS

    from .hybrid import swap_node_rnn

    set_threads()
    base, stats_a, path_a = _model(args, args.base)
    donor, stats_b, path_b = _model(args, args.donor)
    sk = skeleton_of(args)
    try:
        hybrid = swap_node_rnn(base, donor, args.node_type).eval()
    except (TypeError, KeyError) as err:
        raise CommandError(err.args[0] if err.args else str(err)) from None
    action = args.gif_action or args.actions[0]
    if action not in args.actions or not 0 <= args.window < N_WINDOWS:
        raise CommandError(f"--gif-action {action!r} must be among --actions {args.actions} and --window in 0..7")
    # the hybrid reads and writes the base model's normalisation (the body it keeps); each model on its own
    plays = {"base": _play(base, stats_a, args)[0], "donor": _play(donor, stats_b, args)[0],
             "hybrid": _play(hybrid, stats_a, args)[0]}
    errors = {}
    for name, play in plays.items():
        acts = np.asarray(play["actions"])
        errors[name] = {a: at_horizons(mean_over_windows(play["errors"][acts == a]), rate=float(skeleton_of(args).target_rate))
                        for a in args.actions}
    print(f"mocap hybrid: {path_a} with the {args.node_type} nodeRNN of {path_b}; subject {args.subject}, "
          f"{len(plays['base']['actions'])} windows")
    for a in args.actions:
        print()
        print(format_table({n: e[a] for n, e in errors.items()}, title=a))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    gifs = []
    if sk.joints is None:
        print(f"note: skeleton {sk.name} has no joints (forward-kinematics tree): no GIF", file=sys.stderr)
    else:
        for name in ("hybrid", "base"):
            play = plays[name]
            idx = [i for i, a in enumerate(play["actions"]) if a == action][args.window]
            gif = out / f"{name}_{args.node_type}_{args.subject}_{action}_{args.window}.gif"
            pictures.render_gif(play["forecasts"][idx], play["truth"][idx], gif, seed_frames=play["seed"][idx],
                                title=f"{name} ({args.node_type} of the donor)" if name == "hybrid" else name,
                                skeleton=sk, fps=round(sk.target_rate))
            print(f"wrote {gif}")
            gifs.append(str(gif))
    if args.json:
        print(json.dumps({"task": "mocap", "node_type": args.node_type, "base": path_a, "donor": path_b,
                          "subject": args.subject,
                          "errors": {n: {a: {str(m): round(v, 6) for m, v in r.items()} for a, r in e.items()}
                                     for n, e in errors.items()}, "gifs": gifs}))
    return 0


# ----------------------------------------------------------------------------------------------------- cells
def parse_quantity(text: str | None, sk, node_type: str, graph) -> tuple[str, str, list[int]]:
    """(kind, canonical text, joints) of ``--quantity``: ``angular-velocity:J``, ``speed:J``, ``distance:A,B``;
    None: the angular velocity of the first joint of the node type's first node."""
    from srnn_envs.mocap.skeleton import joint_nodes

    owners = joint_nodes(sk)
    if text is None:
        node = graph.nodes_of_type(node_type)[0]
        joint = next(j for j in range(sk.joints.count) if owners[j] == node)
        text = f"angular-velocity:{sk.joints.names[joint]}"
    kind, _, rest = text.partition(":")
    names = [x.strip() for x in rest.split(",") if x.strip()]
    want = {"angular-velocity": 1, "speed": 1, "distance": 2}
    if kind not in want or len(names) != want[kind]:
        raise CommandError(f"--quantity {text!r}: expected angular-velocity:JOINT, speed:JOINT or distance:JOINT,JOINT")
    try:
        joints = [sk.joints.index(n) for n in names]
    except KeyError as err:
        raise CommandError(f"--quantity {text!r}: {err.args[0]}") from None
    return kind, text, joints


def run_cells(args: argparse.Namespace) -> int:
    from srnn_envs.mocap.graph import frames_to_sequence
    from srnn_envs.mocap.skeleton import joint_angular_velocity, joint_distance, joint_nodes
    from srnn_envs.batches import batch_sequences

    from .cells import lstm_cell_states, plot_cells, rank_cells
    from .srnn import StructuralRNN, to_batch

    set_threads()
    model, stats, path = _model(args, args.checkpoint)
    sk = skeleton_of(args)
    if not isinstance(model, StructuralRNN):
        raise CommandError(f"{path}: holds a {type(model).__name__}; memory cells of a nodeRNN need an S-RNN")
    if sk.joints is None:
        raise CommandError(f"skeleton {sk.name} ({sk.source}) has no joints: the quantities need forward kinematics")
    graph = model.graph
    if args.node_type not in graph.node_type_names:
        raise CommandError(f"--node-type {args.node_type!r}: the model's node types are {', '.join(graph.node_type_names)}")
    kind, text, joints = parse_quantity(args.quantity, sk, args.node_type, graph)
    node = joint_nodes(sk)[joints[0]]
    if sk.node_types[node] != args.node_type:
        raise CommandError(f"--quantity {text!r}: joint {sk.joints.names[joints[0]]} belongs to node {node} of type "
                              f"{sk.node_types[node]}, not {args.node_type}")
    env = protocol_env(args, stats)
    task = env.task
    L = task.seed_frames + task.horizon
    frames = [task.ground_truth[ep.seq, ep.start : ep.start + L] for ep in task.windows]
    env.close()
    seqs = [frames_to_sequence(graph, stats, f, skeleton=sk) for f in frames]
    cells = lstm_cell_states(model, to_batch(batch_sequences(seqs, pad=False)), args.node_type)  # (L-1, W, N, H)
    n = graph.nodes_of_type(args.node_type).index(node)
    steps = cells.shape[0]
    if kind == "distance":
        q = np.stack([joint_distance(f, joints[0], joints[1], sk)[:steps] for f in frames])
        axis = None
    else:
        w = np.stack([joint_angular_velocity(f, joints[0], sk)[:steps] for f in frames])  # (W, steps, 3)
        if kind == "speed":
            q, axis = np.linalg.norm(w, axis=-1), None
        else:  # along the joint's main axis of rotation over all the windows (sign: its largest entry positive)
            _, vecs = np.linalg.eigh(np.cov(w.reshape(-1, 3).T))
            axis = vecs[:, -1] * np.sign(vecs[np.argmax(np.abs(vecs[:, -1])), -1])
            q = w @ axis
    traces = cells[:, :, n, :].transpose(1, 0, 2)  # (W, steps, H)
    order, r = rank_cells(traces.reshape(-1, traces.shape[-1]), q.reshape(-1))
    top = [int(i) for i in order[: args.top]]
    pw = args.plot_window
    if not 0 <= pw < len(frames):
        raise CommandError(f"--plot-window must be in 0..{len(frames) - 1}")
    out = Path(args.out)
    unit = "mm" if kind == "distance" else "rad/s"
    png = plot_cells(out / f"cells_{args.node_type}.png", q[pw], traces[pw][:, top],
                     [f"cell {i} (r={r[i]:+.2f})" for i in top], f"{text} ({unit})", sk.target_rate,
                     title=f"{args.node_type} nodeRNN ({node}), {task.windows[pw].action} window {task.windows[pw].window}")
    print(f"mocap cells: {args.node_type} nodeRNN of {path}, node {node}: {traces.shape[-1]} cells over "
          f"{len(frames)} windows x {steps} steps; |r| with {text}: " +
          ", ".join(f"cell {i} {r[i]:+.3f}" for i in top))
    print(f"wrote {png}")
    print(json.dumps({"task": "mocap", "checkpoint": path, "node_type": args.node_type, "node": node,
                      "quantity": text, "axis": None if axis is None else [round(float(x), 6) for x in axis],
                      "windows": len(frames), "steps": int(steps),
                      "top": [{"cell": i, "r": round(float(r[i]), 6)} for i in top],
                      "r": [round(float(x), 6) for x in r], "png": str(png)}))
    return 0
