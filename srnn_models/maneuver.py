"""Maneuver anticipation, the torch side shared by Brain4Cars and the highway-env scenes: the S-RNN's training
batches and the authors' exponentially growing loss, the predictors (S-RNN with and without edgeRNNs, the linear
baseline, the S-RNN on the highway st-graph), the cross-validation protocol and its table.

The protocol (:func:`run_cross_validation`): for every setting (Lane change, Turns, All) and fold, each predictor
is trained on the fold's training split less a stratified validation part (or loaded from ``NAME=CHECKPOINT``),
its threshold is chosen on that validation part (:func:`srnn_envs.driving.metrics.score_fold`), and it plays the
test fold through ``srnn/ManeuverAnticipation-v0``. The torch-free parts (splits, metrics, thresholds) are in
:mod:`srnn_envs.driving`.

Adding a predictor: register a :class:`~srnn_models.registry.PredictorEntry` for tasks ``("brain4cars",
"highway")`` whose ``build(ctx)`` takes a :class:`~srnn_models.registry.FitContext`: ``ctx.make_env(split)`` builds
the fold's env (``split`` in fit, val, train, test; extra kwargs go to the env, e.g. ``reward="probability"``),
``ctx.iterations`` / ``ctx.seed`` / ``ctx.progress`` / ``ctx.size`` are the budget, ``ctx.options["setting"]`` and
``ctx.options["augment"]`` the setting and the S-RNN's augmentation (and the :data:`SRNN_RECIPE` keys). The
returned predictor's ``act(obs)`` must give the Box action of maneuver probabilities, (5,) for a single env.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
import torch
from gymnasium import spaces

from srnn_envs.driving.data import MANEUVERS, STEP_SECONDS
from srnn_envs.driving.env import load_source, make_env
from srnn_envs.driving.highway import episode_sequences, highway_graph, make_recorded_vector_env
from srnn_envs.driving.metrics import (
    DEFAULT_THRESHOLDS, PUBLISHED_PROTOCOL, SETTING_TITLES, ManeuverScores, check_threshold_on, fold_summary,
    normalize_probabilities, plot_threshold_sweep, score_fold, threshold_sweep,
)
from srnn_envs.driving.protocol import SETTINGS, fold_splits, setting_maneuvers, stratified_holdout
from srnn_envs.stgraph import STGraph
from srnn_envs.batches import STSequence, batch_sequences

from .evaluation import run_protocol
from .linear import LinearClassifier, LinearPredictor
from .predictor import ModelPredictor, rollout_sequences_vector
from .registry import FitContext, PredictorRequest, resolve
from .sizes import srnn_config
from .srnn import SRNNConfig, StructuralRNN, to_batch
from .train import TrainConfig, Trainer, checkpoint_file, load_checkpoint, resolve_device

__all__ = [
    "PUBLISHED", "SETTING_ORDER", "SRNN_RECIPE", "AUGMENT", "TITLES", "bank_batch", "decay_weights", "class_weights",
    "decay_loss", "build_srnn", "build_srnn_noedge", "build_linear", "load_srnn", "build_graph_srnn",
    "collect_probabilities", "run_cross_validation", "evaluate_graph_srnn", "format_table", "json_summary",
]


#: the published "All maneuvers" rows (S-RNN paper, maneuver-anticipation table): precision %, recall %,
#: time-to-maneuver s. Only the All setting is quoted here; Lane change / Turns print as "-".
PUBLISHED: dict[str, dict[str, tuple[float, float, float]]] = {
    "SVM (published)": {"all": (43.7, 37.7, 1.20)},
    "AIO-HMM (published)": {"all": (77.4, 71.2, 3.53)},
    "S-RNN (published)": {"all": (82.2, 75.9, 3.75)},
}


SETTING_ORDER = ("lane", "turns", "all")


# ------------------------------------------------------------------------------------------ predictors
def bank_batch(
    task: Any, idx: np.ndarray, rng: np.random.Generator | None = None, augment: float = 0.0, min_length: int = 4
) -> dict[str, Any]:
    """A time-major training batch from a ManeuverTask's bank: the house batch layout of
    :func:`srnn_envs.batches.batch_sequences` (zeros and label -1 past a sequence's end, ``time_mask`` (T, B)) plus
    ``step_weight`` (T, B), the decay weights of :func:`decay_weights`.

    ``augment`` > 0: each sequence is, with that probability, replaced by one of the authors' augmented
    sub-sequences (their ``use_data_augmentation`` / ``copy_start_state``): step 0 followed by a contiguous block
    of later steps, at least ``min_length`` steps in all, labelled with the maneuver and weighted from its own end.
    """

    bank = task.bank
    seqs = []
    for i in idx:
        L = int(bank.lengths[i])
        steps: slice | np.ndarray = slice(0, L)  # a view of the bank's padded arrays
        if rng is not None and augment > 0 and L > min_length and rng.random() < augment:
            e = int(rng.integers(min_length, L + 1))  # block end (exclusive)
            a = int(rng.integers(1, e - min_length + 2))  # block start >= 1, so len = 1 + e - a >= min_length
            steps = np.concatenate([[0], np.arange(a, e)])
        seqs.append(STSequence(
            {k: v[i, steps] for k, v in bank.nodes.items()},
            {k: v[i, steps] for k, v in bank.edges.items()},
            {k: v[i] for k, v in bank.node_mask.items()},
            {k: v[i] for k, v in bank.edge_mask.items()},
            {k: v[i, steps] for k, v in bank.targets.items()},
        ))
    batch = batch_sequences(seqs)
    batch["step_weight"] = decay_weights(batch["time_mask"])
    return batch


def decay_weights(time_mask: np.ndarray) -> Any:
    """The step weights of the authors' ``softmax_decay_loss`` from a batch's ``time_mask`` (T, B): step t of an
    L-step sequence weighs exp(-(L - 1 - t)), its last step 1, padded steps 0. A (T, B) float32 tensor."""
    valid = np.asarray(time_mask, dtype=bool)
    lengths = valid.sum(axis=0)
    t = np.arange(valid.shape[0])[:, None]
    return torch.as_tensor(np.where(valid, np.exp(-(lengths[None, :] - 1 - t).clip(min=0)), 0.0), dtype=torch.float32)


def class_weights(labels: np.ndarray, n_classes: int, power: float) -> np.ndarray:
    """Per-class loss weights (C,) from a training split's sequence labels (N,): ``(N / (C * n_c)) ** power`` for
    a class of n_c sequences (``power`` 1: inverse frequency, 0: all ones; a class without sequences counts as
    one). The scores average precision and recall over the maneuver classes, so the rare turns weigh as much as
    the lane changes; unweighted, the S-RNN leaves turns at "straight"."""
    counts = np.bincount(np.asarray(labels, dtype=np.int64), minlength=n_classes)[:n_classes].astype(np.float64)
    return (counts.sum() / (n_classes * np.maximum(counts, 1.0))) ** float(power)


def decay_loss(label_type: str = "driver", class_weight: Sequence[float] | None = None) -> Callable:
    """Cross-entropy of the labelled node weighted by ``step_weight`` (T, B), summed over time, mean over batch;
    ``class_weight`` (C,) scales each step's cross-entropy by the weight of its label (:func:`class_weights`)."""
    cw = None if class_weight is None else torch.as_tensor(np.asarray(class_weight), dtype=torch.float32)

    def loss_fn(model: Any, batch: Mapping[str, Any], state: Any):
        outputs, state = model(batch, state)
        logits = outputs[label_type][:, :, 0, :]  # [T, B, C]
        y = batch["targets"][label_type][:, :, 0].long()  # [T, B]
        T, B, C = logits.shape
        ce = torch.nn.functional.cross_entropy(logits.reshape(-1, C), y.clamp_min(0).reshape(-1), reduction="none",
                                               weight=None if cw is None else cw.to(logits.device)).reshape(T, B)
        w = batch["step_weight"][:T].to(ce.device)
        loss = (ce * w).sum(0).mean()
        return loss, {f"loss:{label_type}": float(loss.detach())}, state

    return loss_fn


def model_probabilities(model: Any, task: Any, label_type: str = "driver") -> list[np.ndarray]:
    """Whole-sequence forward pass over a task's bank (validation only; the test fold is played via the env)."""
    idx = np.arange(len(task.bank))
    batch = bank_batch(task, idx)
    with torch.no_grad():
        model.eval()
        out, _ = model(to_batch({k: batch[k] for k in ("nodes", "edges", "node_mask", "edge_mask")},
                                next(model.parameters()).device))
        model.train()
        p = torch.softmax(out[label_type][:, :, 0, :], dim=-1).cpu().numpy()  # [T, B, C]
    return [p[: int(task.bank.lengths[i]), i] for i in idx]


def _val_nll(model: Any, task: Any) -> float:
    probs = model_probabilities(model, task)
    y = task.dataset.labels
    return float(-np.mean([np.log(max(float(p[-1, int(c)]), 1e-9)) for p, c in zip(probs, y)]))


def _val_f1(model: Any, task: Any, maneuvers: Sequence[int]) -> float:
    """Minus the best F1 of the threshold sweep on a validation task (lower is better, as the Trainer wants):
    the score the evaluation reports, at its best threshold."""
    sweep = threshold_sweep(model_probabilities(model, task), task.dataset.labels, maneuvers, DEFAULT_THRESHOLDS,
                            task.dataset.step_seconds)
    return -max(s.f1 for s in sweep)


#: the S-RNN training recipe of both variants (srnn, srnn-noedge), chosen on the validation parts of the training
#: folds (docs/results/brain4cars.md): ``select`` the validation score that keeps the best weights (``f1``:
#: the best F1 of the threshold sweep, ``nll``: the last step's NLL), ``class_weight`` the power of
#: :func:`class_weights`, ``lr`` Adam's step, ``weight_decay`` its L2 term, ``dropout`` the dropout before the
#: softmax, ``edge_dropout`` the dropout on the edgeRNN outputs (S-RNN only; both training only), ``edge_skip``
#: the driver nodeRNN also reading each edge's features beside its edgeRNN's output (S-RNN only,
#: :attr:`~srnn_models.srnn.SRNNConfig.edge_skip`); the CLI's ``--select`` / ``--class-weight`` / ``--lr`` /
#: ``--weight-decay`` / ``--dropout`` / ``--edge-dropout`` / ``--edge-skip`` set them
SRNN_RECIPE = {"select": "f1", "class_weight": 1.0, "lr": 1e-3, "weight_decay": 0.0, "dropout": 0.3, "edge_dropout": 0.0,
               "edge_skip": False}


#: the probability of replacing an S-RNN training sequence by one of the authors' augmented sub-sequences
#: (``--augment``; the authors' 0.8 gives 4 extra samples per sequence), chosen on validation
#: (docs/results/brain4cars.md)
AUGMENT = 0.5


SELECT_SCORES = ("f1", "nll")


def probability_predictor(model: Any, graph: Any, space: Any, name: str) -> Any:
    """A :class:`~srnn_models.predictor.ModelPredictor` whose action is the driver nodeRNN's softmax (5,)."""
    def to_action(outputs: Mapping[str, Any], single: bool) -> np.ndarray:
        p = torch.softmax(outputs["driver"][:, 0, :], dim=-1).cpu().numpy().astype(np.float32)
        return p[0] if single else p

    pred = ModelPredictor(model, graph, space, to_action=to_action, name=name)
    pred.model_config = model.config  # type: ignore[attr-defined]
    return pred


def train_srnn(ctx: FitContext, use_edge_rnns: bool = True):
    torch.manual_seed(ctx.seed)
    fit_env = ctx.make_env("fit")
    val_env = ctx.make_env("val")
    graph = fit_env.unwrapped.stgraph
    task = fit_env.unwrapped.task
    recipe = {**SRNN_RECIPE, **ctx.options}
    model = StructuralRNN.from_stgraph(graph, srnn_config(
        "brain4cars", ctx.size, use_edge_rnns=use_edge_rnns, dropout=float(recipe["dropout"]),
        edge_dropout=float(recipe["edge_dropout"]) if use_edge_rnns else 0.0,
        edge_skip=bool(recipe["edge_skip"]) and use_edge_rnns))
    n = len(task.bank)
    batch_size = min(64, n)

    def sample(rng: np.random.Generator, noise: float) -> dict[str, Any]:
        return bank_batch(task, rng.choice(n, size=batch_size, replace=n < batch_size), rng, float(ctx.options.get("augment", AUGMENT)))

    select = ctx.options.get("select", SRNN_RECIPE["select"])
    if select not in SELECT_SCORES:
        raise ValueError(f"select: expected one of {list(SELECT_SCORES)}, got {select!r}")
    vtask = val_env.unwrapped.task
    maneuvers = setting_maneuvers(task.dataset, ctx.options.get("setting", "all"))
    validate = (lambda m: _val_f1(m, vtask, maneuvers)) if select == "f1" else (lambda m: _val_nll(m, vtask))
    power = float(ctx.options.get("class_weight", SRNN_RECIPE["class_weight"]))
    weights = class_weights(task.dataset.labels, len(task.dataset.classes), power) if power else None
    tc = TrainConfig(
        iterations=ctx.iterations, batch_size=batch_size, optimizer="adam", lr=float(recipe["lr"]),
        weight_decay=float(recipe["weight_decay"]), clip_norm=5.0, clip_value=0.0,
        bptt=0, validate_every=max(1, ctx.iterations // 20), seed=ctx.seed, progress=ctx.progress, device=ctx.device,
    )
    trainer = Trainer(model, tc, sample, loss_fn=decay_loss(class_weight=weights), validate=validate)
    hist = trainer.fit()
    trainer.restore_best()  # early stopping on the validation part of the training folds (the Trainer's best.pt)
    ctx.train_log.extend(hist)
    return probability_predictor(model, graph, fit_env.action_space, "srnn" if use_edge_rnns else "srnn-noedge")


def load_srnn(name: str, ctx: FitContext, checkpoint: str):
    """An S-RNN of ``srnn train --task brain4cars`` (a checkpoint file or its run folder)."""
    path = checkpoint_file(checkpoint)
    ck = load_checkpoint(path)
    if ck.get("predictor") != name or not ck.get("model_config"):
        raise ValueError(f"{path}: holds {ck.get('predictor')!r}, not a {name!r} of `srnn train --task brain4cars`")
    env = ctx.make_env("test")
    graph = env.unwrapped.stgraph
    saved = STGraph.from_dict(ck["graph"], source=str(path))
    if saved.to_dict() != graph.to_dict():
        raise ValueError(f"{path}: trained on another st-graph (feature sizes differ from this data set's)")
    model = StructuralRNN.from_stgraph(graph, SRNNConfig.from_dict(ck["model_config"]))
    model.load_state_dict(ck["model"])
    return probability_predictor(model.to(resolve_device(ctx.device)).eval(), graph, env.action_space, name)


def build_srnn(ctx: FitContext):
    """S-RNN on the driver/inside/outside graph: LSTM(64) edgeRNNs, RNN(64) driver nodeRNN, softmax(5)."""
    return train_srnn(ctx, True)


def build_srnn_noedge(ctx: FitContext):
    """S-RNN without edgeRNNs: the summed edge features go straight into the RNN(64) nodeRNN."""
    return train_srnn(ctx, False)


def build_linear(ctx: FitContext):
    """The SVM-style linear classifier on the concatenated inside + outside features of the last 7 steps."""
    env = ctx.make_env("fit")
    task = env.unwrapped.task
    model = LinearClassifier(env.unwrapped.stgraph, "driver", window=7)
    bank = task.bank
    seqs = [model.step_features({t: bank.nodes[t][i, : bank.lengths[i]] for t in model.input_types}) for i in range(len(bank))]
    labels = [bank.targets["driver"][i, : bank.lengths[i], 0] for i in range(len(bank))]
    stats = model.fit(seqs, labels, l2=1e-3, iterations=max(50, min(ctx.iterations, 300)), seed=ctx.seed)
    ctx.train_log.append(stats)
    return LinearPredictor(model)


#: the table title of every maneuver predictor
TITLES = {"srnn": "S-RNN (ours)", "srnn-noedge": "S-RNN w/o edgeRNNs (ours)", "linear": "Linear/SVM-style (ours)",
          "ppo": "SB3 PPO (ours)", "srnn-graph": "S-RNN, highway st-graph"}


def collect_probabilities(env: Any, predictor: Any) -> tuple[list[np.ndarray], np.ndarray]:
    """Play every sequence of ``env`` (in order) with ``predictor``; per-step probabilities (T_k, C) (each action
    normalised to sum 1; the env has rejected any action outside [0, 1] or summing to 0) and the sequences' labels."""
    probs, labels = [], []
    for ep in rollout_sequences_vector(env, predictor):
        rows = []
        for action in ep.actions:
            a = np.asarray(action, dtype=np.float64)
            rows.append(normalize_probabilities(a))
        probs.append(np.array(rows))
        labels.append(int(ep.reset_info["label"]))
    return probs, np.array(labels, dtype=np.int64)


def run_cross_validation(
    data_root: str | None = None, split: str = "stratified", k: int = 5, fold_seed: int = 0,
    predictors: Sequence[str | PredictorRequest] = ("srnn", "srnn-noedge", "linear"),
    settings: Sequence[str] = SETTING_ORDER, iterations: int = 600, size: str = "paper", seed: int = 0,
    folds: Sequence[int] | None = None, synthetic: Mapping[str, Any] | None = None, progress: bool = False,
    log: Callable[[str], None] = lambda s: None, augment: float = AUGMENT, task: str = "brain4cars", device: str = "cpu",
    threshold_on: str = "val", threshold_rule: str = "balanced", recipe: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The whole protocol (every setting, then every fold of ``split``; ``folds`` picks fold indices) through
    :func:`~srnn_models.evaluation.run_protocol`; ``predictors`` are registry names (of ``task``) or requests;
    ``threshold_on`` / ``threshold_rule`` where and how each fold's threshold is chosen (:func:`score_fold`;
    ``"test"`` only for the published protocol); ``recipe`` overrides :data:`SRNN_RECIPE` keys. Returns per (predictor label, setting) fold scores, summaries and sweep curves."""

    resolved = resolve(task, [p if isinstance(p, PredictorRequest) else PredictorRequest(p) for p in predictors])
    for _, entry in resolved:
        entry.builder()  # fail fast on an unavailable optional dependency
    dataset = load_source(data_root, synthetic)
    fold_ids = list(range(k)) if split == "stratified" else [0]
    if folds is not None:
        bad = [f for f in folds if f not in fold_ids]
        if bad:
            raise ValueError(f"--folds {bad}: the {split} split has folds {fold_ids}")
        fold_ids = [f for f in fold_ids if f in set(folds)]
    check_threshold_on(threshold_on, threshold_rule)
    results: dict[str, Any] = {"source": dataset.source, "folds": split, "k": len(fold_ids), "scores": {}, "sweeps": {},
                               "threshold_on": threshold_on, "threshold_rule": threshold_rule}
    t0 = time.perf_counter()
    runs = []
    for setting in settings:
        if not setting_maneuvers(dataset, setting):
            log(f"setting {setting}: the data set holds no maneuver of {SETTINGS[setting][1:]}; skipped")
            results.setdefault("skipped_settings", []).append(setting)
            continue
        runs += [(setting, fold) for fold in fold_ids]

    def context(run: tuple[str, int]) -> FitContext:
        setting, fold = run
        env_kw = dict(dataset=dataset, data_root=data_root, fold=fold, folds=split, k=k, seed=fold_seed, setting=setting)
        return FitContext(task=task, make_env=lambda sp, **extra: make_env(split=sp, **{**env_kw, **extra}),
                          size=size, iterations=iterations, seed=seed + fold, fold=fold, progress=progress, log=log,
                          device=device, options={"setting": setting, "augment": augment, **SRNN_RECIPE, **(recipe or {})})

    def score(run: tuple[str, int], ctx: FitContext, pred: Any) -> dict[str, Any]:
        setting, fold = run
        ts = time.perf_counter()
        maneuvers = setting_maneuvers(dataset, setting)
        vp, vy = collect_probabilities(ctx.make_env("val"), pred)
        tp, ty = collect_probabilities(ctx.make_env("test"), pred)
        sc, vsweep = score_fold(vp, vy, tp, ty, maneuvers, dataset.step_seconds, threshold_on, threshold_rule)
        tsweep = threshold_sweep(tp, ty, maneuvers, DEFAULT_THRESHOLDS, dataset.step_seconds)
        log(
            f"[{time.perf_counter() - t0:7.1f}s] {setting:5s} fold {fold} {getattr(pred, 'name', ''):12s} th={sc.threshold:.2f} "
            f"Pr={100 * sc.precision:5.1f} Re={100 * sc.recall:5.1f} TTM={sc.time_to_maneuver:.2f}s "
            f"FPR={100 * sc.false_positive_rate:5.1f} ({time.perf_counter() - ts:.1f}s, {len(ty)} test seq)"
        )
        return {"scores": sc, "sweeps": (vsweep, tsweep)}

    per = run_protocol(resolved, runs, context, score)
    for label, frs in per.items():
        for fr in frs:
            key = f"{label}/{fr.fold[0]}"
            results["scores"].setdefault(key, []).append(fr.metrics["scores"])
            results["sweeps"].setdefault(key, []).append(fr.metrics["sweeps"])
    results["summary"] = {key: fold_summary(v) for key, v in results["scores"].items()}
    results["thresholds"] = list(DEFAULT_THRESHOLDS)
    results["seconds"] = round(time.perf_counter() - t0, 1)
    return results


def title_of(label: str) -> str:
    """The table title of a predictor label (``NAME`` or ``NAME=CHECKPOINT``)."""
    name, _, ckpt = label.partition("=")
    return TITLES.get(name, name) if not ckpt else f"{name} ({Path(ckpt).name})"


def format_table(results: Mapping[str, Any], predictors: Sequence[str], settings: Sequence[str] = SETTING_ORDER) -> str:
    """The maneuver-anticipation table; ``predictors`` are labels (``NAME`` or ``NAME=CHECKPOINT``). Results of
    ``threshold_on="test"`` say so in the method column (``[published protocol]``)."""
    mark = " [published protocol]" if results.get("threshold_on") == "test" else ""
    w = max([28] + [len(title_of(p) + mark) + 1 for p in predictors])
    head = f"{'Method':{w}s}" + "".join(f"| {SETTING_TITLES[s]:^27s}" for s in settings)
    sub = f"{'':{w}s}" + "".join(f"| {'Pr (%)':>8s} {'Re (%)':>8s} {'t (s)':>8s} " for _ in settings)
    lines = [head, sub, "-" * len(sub)]
    for name, rows in PUBLISHED.items():
        lines.append(f"{name:{w}s}" + "".join(
            f"| {rows[s][0]:8.1f} {rows[s][1]:8.1f} {rows[s][2]:8.2f} " if s in rows else f"| {'-':>8s} {'-':>8s} {'-':>8s} "
            for s in settings))
    for p in predictors:
        cells = []
        for s in settings:
            sm = results["summary"].get(f"{p}/{s}")
            if sm is None:
                cells.append(f"| {'-':>8s} {'-':>8s} {'-':>8s} ")
                continue
            t = sm["time_to_maneuver"]
            cells.append(f"| {100 * sm['precision']:8.1f} {100 * sm['recall']:8.1f} {t if t is not None else float('nan'):8.2f} ")
        lines.append(f"{title_of(p) + mark:{w}s}" + "".join(cells))
    lines.append("")
    lines.append("std over folds (Pr, Re, t) and false positive rate on straight sequences:")
    for p in predictors:
        parts = []
        for s in settings:
            sm = results["summary"].get(f"{p}/{s}")
            if sm is None:
                continue
            parts.append(
                f"{s}: ±{100 * (sm['precision_std'] or 0):.1f} ±{100 * (sm['recall_std'] or 0):.1f} ±{sm['time_to_maneuver_std'] or 0:.2f}"
                f" FPR {100 * (sm['false_positive_rate'] or 0):.1f}% th {sm['threshold']:.2f}"
            )
        lines.append(f"  {p:12s} " + "; ".join(parts))
    return "\n".join(lines)


def json_summary(results: Mapping[str, Any], predictors: Sequence[str], settings: Sequence[str],
                  extra: Mapping[str, Any], task: str = "brain4cars") -> dict[str, Any]:
    """The ``srnn evaluate`` JSON object: ``results`` is ``[{"predictor": label, "metrics": {setting: summary}}]``."""
    rows = []
    for p in predictors:
        metrics = {}
        for s in settings:
            sm = results["summary"].get(f"{p}/{s}")
            if sm is not None:
                metrics[s] = {k: (None if v is None else round(float(v), 4)) for k, v in sm.items() if k != "folds"}
        rows.append({"predictor": p, "metrics": metrics})
    return {
        "task": task, "results": rows, "source": results["source"], "folds": results["folds"], "k": results["k"],
        "predictors": list(predictors), "settings": list(settings),
        "published": {k: {s: dict(zip(("precision", "recall", "time_to_maneuver"), v[s])) for s in settings if s in v} for k, v in PUBLISHED.items()},
        "seconds": results["seconds"], **extra,
    }


def plot_sweeps(results: Mapping[str, Any], path: Path) -> str:
    """Mean over folds of the test-fold sweep (precision / recall / F1 vs threshold) with the mean chosen threshold."""
    curves, chosen = {}, {}
    ths = results["thresholds"]
    for key, pairs in results["sweeps"].items():
        mean = []
        for j in range(len(ths)):
            pr = float(np.mean([t[j].precision for _, t in pairs]))
            re = float(np.mean([t[j].recall for _, t in pairs]))
            mean.append(ManeuverScores(pr, re, float("nan"), float("nan"), ths[j]))
        curves[f"{key} (test folds)"] = (ths, mean)
        chosen[f"{key} (test folds)"] = float(np.mean([s.threshold for s in results["scores"][key]]))
    where = "chosen on training folds" if results.get("threshold_on", "val") == "val" else PUBLISHED_PROTOCOL
    return plot_threshold_sweep(curves, str(path), title=f"maneuver anticipation: threshold sweep ({where})", chosen=chosen)


# ------------------------------------------------------------------------------------------ S-RNN on the highway st-graph
def episodes_batch(eps: list, graph: Any) -> dict[str, Any]:
    """Equal-length episodes -> the house batch layout (:func:`srnn_envs.batches.batch_sequences`, numpy) of their
    :func:`~srnn_envs.driving.highway.episode_sequences`: nodes / edges (T, B, N, F), masks (B, N),
    ``targets["ego"]`` (T, B, 1), an all-true ``time_mask``."""
    return batch_sequences(episode_sequences(eps, graph), pad=False)


def graph_probabilities(model: Any, graph: Any, eps: list) -> list:
    """Per-episode (T, 5) maneuver probabilities of the ego from one forward over the episodes' batch (training's
    validation only; the evaluation plays the recorded-scenes env, :func:`evaluate_graph_srnn`)."""
    model.eval()
    with torch.no_grad():
        device = next(model.parameters()).device
        out = model(to_batch(episodes_batch(eps, graph), device))[0]
        p = torch.softmax(out["ego"][:, :, 0, :], dim=-1).cpu().numpy()
    return [p[:, i] for i in range(len(eps))]


def graph_srnn_predictor(model: Any, graph: Any) -> Any:
    """The ``srnn-graph`` predictor: a :class:`~srnn_models.predictor.ModelPredictor` of the S-RNN of the highway
    st-graph whose action is the ego nodeRNN's softmax (5,) (B, 5 from a vector env), the maneuver action of the
    recorded-scenes env (:mod:`srnn_envs.driving.highway.recorded`) and of ``srnn/HighwayManeuver-v0``."""
    def to_action(outputs: Any, single: bool) -> Any:
        p = torch.softmax(outputs["ego"][:, 0, :], dim=-1).cpu().numpy().astype(np.float32)
        return p[0] if single else p

    space = spaces.Box(0.0, 1.0, (len(MANEUVERS),), np.float32)
    pred = ModelPredictor(model.eval(), graph, space, to_action=to_action, name="srnn-graph")
    pred.model_config = model.config  # type: ignore[attr-defined]
    return pred


def train_graph_srnn(fit: list, val: list, graph: Any, iterations: int, size: str, seed: int,
                     progress: bool = False, train_log: list | None = None, device: str = "cpu") -> Any:
    """S-RNN (sizes of :mod:`srnn_models.sizes`, task highway) on the ego label with the house
    :class:`~srnn_models.train.Trainer`: the authors' decay-weighted cross-entropy
    (:func:`decay_loss`: step t of T weighs exp(-(T - 1 - t))), Adam, gradient-norm
    clipping; the weights of the best validation NLL (last step) are kept."""



    torch.manual_seed(seed)
    model = StructuralRNN.from_stgraph(graph, srnn_config("highway", size))
    seqs = episode_sequences(fit, graph)
    n = len(fit)
    batch_size = min(32, n)

    def sample(rng: np.random.Generator, noise: float) -> dict[str, Any]:
        batch = batch_sequences([seqs[i] for i in rng.choice(n, size=batch_size, replace=False)], pad=False)
        batch["step_weight"] = decay_weights(batch["time_mask"])
        return batch

    vy = torch.as_tensor([ep.label for ep in val], dtype=torch.long)

    def validate(m: Any) -> float:
        p = np.stack([q[-1] for q in graph_probabilities(m, graph, val)])  # [V, 5]
        return float(torch.nn.functional.nll_loss(torch.log(torch.as_tensor(p).clamp_min(1e-12)), vy))

    cfg = TrainConfig(iterations=iterations, batch_size=batch_size, optimizer="adam", lr=3e-3, clip_norm=5.0,
                      clip_value=0.0, bptt=0, validate_every=25 if val else 0, seed=seed, progress=progress,
                      device=device)
    trainer = Trainer(model, cfg, sample, loss_fn=decay_loss("ego"), validate=validate if val else None)
    hist = trainer.fit()
    if train_log is not None:
        train_log.extend(hist)
    trainer.restore_best()  # the weights of the best validation NLL (the Trainer's best-weights mechanism)
    return model.eval()


def build_graph_srnn(ctx: Any) -> Any:
    """The ``srnn-graph`` predictor of one (setting, fold): trained on the fold's fit scenes
    (``ctx.options["episodes"]`` and the fold's ``"fit"`` / ``"val"`` index lists)."""
    eps = ctx.options["episodes"]
    model = train_graph_srnn([eps[i] for i in ctx.options["fit"]], [eps[i] for i in ctx.options["val"]], ctx.graph,
                             ctx.iterations, ctx.size, ctx.seed, ctx.progress, ctx.train_log, ctx.device)
    return graph_srnn_predictor(model, ctx.graph)


def evaluate_graph_srnn(eps: list, resolved: Any, k: int, seed: int, settings: tuple, iterations: int, size: str,
                        folds: Any = None, log: Any = lambda s: None, device: str = "cpu") -> dict[str, list]:
    """The Brain4Cars protocol for the S-RNN on the highway st-graph, through
    :func:`~srnn_models.evaluation.run_protocol`: per setting and fold, train on the fold's fit split, choose the
    threshold on its validation split, score the test split (:func:`srnn_envs.driving.metrics.score_fold`). The predictor plays
    the recorded scenes of each split in the native vector env of :mod:`srnn_envs.driving.highway.recorded`
    (:func:`collect_probabilities`: :func:`~srnn_models.predictor.rollout_sequences_vector`, one wave).
    Returns "<label>/<setting>" -> fold scores."""



    graph = highway_graph(eps[0].frames[0]["node_mask:vehicle"].shape[0])
    labels = np.array([ep.label for ep in eps])
    splits = list(enumerate(fold_splits(labels, k, seed)))
    if folds is not None:
        bad = [f for f in folds if not 0 <= f < k]
        if bad:
            raise ValueError(f"--folds {bad}: the stratified split has folds {list(range(k))}")
        splits = [sp for sp in splits if sp[0] in set(folds)]
    runs, parts = [], {}
    for setting in settings:
        keep = np.isin(labels, [MANEUVERS.index(c) for c in SETTINGS[setting]])
        for fold, (train, test) in splits:
            train, test = train[keep[train]], test[keep[test]]
            fit, val = stratified_holdout(train, labels, 0.2, seed)
            runs.append((setting, fold))
            parts[(setting, fold)] = {"fit": fit, "val": val, "test": test}

    def context(run: tuple) -> FitContext:
        return FitContext(task="highway", make_env=None, graph=graph, size=size, iterations=iterations,
                          seed=seed + run[1], fold=run[1], device=device, options={"episodes": eps, **parts[run]})

    def score(run: tuple, ctx: FitContext, pred: Any) -> dict[str, Any]:
        setting, fold = run
        maneuvers = [MANEUVERS.index(c) for c in SETTINGS[setting] if c != MANEUVERS[0]]
        val, test = ctx.options["val"], ctx.options["test"]
        vp, vy = collect_probabilities(make_recorded_vector_env([eps[i] for i in val], len(val)), pred)
        tp, ty = collect_probabilities(make_recorded_vector_env([eps[i] for i in test], len(test)), pred)
        sc, _ = score_fold(vp, vy, tp, ty, maneuvers, STEP_SECONDS)
        log(f"{setting:5s} fold {fold} srnn-graph   th={sc.threshold:.2f} Pr={100 * sc.precision:5.1f} Re={100 * sc.recall:5.1f} "
            f"TTM={sc.time_to_maneuver:.2f}s FPR={100 * sc.false_positive_rate:5.1f} ({len(test)} test seq)")
        return {"scores": sc}

    scores: dict[str, list] = {}
    for label, frs in run_protocol(resolved, runs, context, score).items():
        for fr in frs:
            scores.setdefault(f"{label}/{fr.fold[0]}", []).append(fr.metrics["scores"])
    return scores
