"""`srnn data check|hybrid|cells --task mocap`: what a motion data set holds, and the paper's two S-RNN insights.

data check
    ``srnn data check --task mocap --data-root R [--skeleton F] [--json]`` reads every file of the skeleton's
    layout under R (each checked: column count, numbers; columns in no node must be constant in the training
    subjects' frames) and prints what it holds; ``--json``: the last line is ``{"skeleton": NAME, "subjects": {S:
    {action: [subactions]}}, "frames": N, "columns": C, "constant_columns": [...], "missing": [...]}``.

hybrid
    ``srnn hybrid --task mocap --base A.pt --donor B.pt --node-type left_leg --out DIR`` forecasts the standard test
    windows with :func:`srnn_models.hybrid.swap_node_rnn` (A with B's nodeRNN for the node type) beside A and B,
    prints the error table, writes a GIF of the hybrid's forecast (and A's) and, with ``--json``, a last line
    ``{"task": "mocap", "node_type": T, "errors": {"base"|"donor"|"hybrid": {action: {ms: x}}}, "gifs": [...]}``.

cells
    ``srnn cells --task mocap --checkpoint CK --node-type leg --out DIR [--quantity Q]`` runs the model over the
    test windows (teacher forced), ranks the memory cells of the node type's nodeRNN by |correlation| with the
    quantity ``angular-velocity:JOINT`` (the joint's angular velocity along its main axis), ``speed:JOINT`` or
    ``distance:JOINT,JOINT`` (forward kinematics, e.g. ``distance:right_hand,head``), writes
    ``DIR/cells_{node type}.png`` (the top cells over time beside the quantity, Figure 7 style) and prints a JSON
    line with the correlations.

Without ``--skeleton`` hybrid and cells read the skeleton stored in the checkpoint.
"""

from __future__ import annotations

import argparse
import json


from ..commands import guard, number
from ..motion_insights import run_cells, run_hybrid
from . import mocap as M

__all__ = ["register"]


# ------------------------------------------------------------------------------------------------- data check
def _add_data_check(p: argparse.ArgumentParser) -> None:
    p.description = "Read a motion-capture data set through its skeleton file and say what it holds."
    p.add_argument("--data-root", default=None, help="the data folder (default $SRNN_H36M_ROOT)")
    p.add_argument("--skeleton", default=None, metavar="FILE", help="skeleton file or shipped name (default h36m)")
    p.add_argument("--json", action="store_true", help="print one JSON object on the last line")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _run_data_check(args: argparse.Namespace) -> int:
    from srnn_envs.mocap.data import check_h36m

    s = check_h36m(args.data_root, args.skeleton, progress=not args.no_progress)
    files = sum(len(v) for acts in s["subjects"].values() for v in acts.values())
    print(f"mocap data ({s['skeleton']}): {files} files, {s['frames']} frames of {s['columns']} columns")
    for subject, acts in s["subjects"].items():
        print(f"  {subject}: " + ", ".join(f"{a} {','.join(map(str, subs))}" for a, subs in acts.items()))
    print(f"constant columns in the training subjects' frames: {len(s['constant_columns'])}")
    if s["missing"]:
        print(f"missing ({len(s['missing'])}): " + ", ".join(s["missing"]))
    if args.json:
        print(json.dumps(s))
    return 0


def _add_common(p: argparse.ArgumentParser) -> None:
    M.add_data_arguments(p)
    p.add_argument("--seed-frames", type=number(int), default=50, help="seed frames per window (default 50)")
    p.add_argument("--horizon", type=number(int), default=100, help="forecast frames per window (default 100)")
    p.add_argument("--node-type", required=True, help="the nodeRNN's node type (e.g. left_leg with h36m_legs, leg)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--json", action="store_true", help="print one JSON object on the last line")


# ---------------------------------------------------------------------------------------------------- hybrid
def _add_hybrid(p: argparse.ArgumentParser) -> None:
    p.description = "Forecast with one S-RNN's nodeRNN put into another (hybrid motion, Section 5.1 of the paper)."
    p.add_argument("--base", required=True, help="checkpoint of the model that keeps everything else")
    p.add_argument("--donor", required=True, help="checkpoint of the model that gives the node type's nodeRNN")
    _add_common(p)
    p.add_argument("--gif-action", default=None, help="action of the GIF window (default: the first of --actions)")
    p.add_argument("--window", type=int, default=0, help="index (0-7) of the GIF's test window within the action")


def _add_cells(p: argparse.ArgumentParser) -> None:
    p.description = "Rank a nodeRNN's LSTM memory cells by how strongly they follow a quantity of the motion."
    p.add_argument("--checkpoint", required=True, help="a trained mocap S-RNN (file or run folder)")
    _add_common(p)
    p.add_argument("--quantity", default=None,
                   help="angular-velocity:JOINT, speed:JOINT or distance:JOINT,JOINT (names or numbers; default: "
                        "the angular velocity of the node type's first joint)")
    p.add_argument("--top", type=number(int), default=3, help="cells drawn and listed (default 3)")
    p.add_argument("--plot-window", type=int, default=0, help="test window drawn (default 0, the first)")


def register(registry: dict) -> None:
    for command, add, run in (("data check", _add_data_check, _run_data_check), ("hybrid", _add_hybrid, run_hybrid),
                              ("cells", _add_cells, run_cells)):
        registry[command]["mocap"] = (add, guard(f"srnn {command} --task mocap", run))
