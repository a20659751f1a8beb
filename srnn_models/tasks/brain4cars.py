"""`srnn ... --task brain4cars`: data check, train and the paper's maneuver-anticipation table.

``srnn data check --task brain4cars --data-root R [--json]``
    sequences per class, steps, feature ranges (and the released split when R has ``rnn_splits``).
``srnn train --task brain4cars [--data-root R] [--model srnn] [--fold F] --out DIR``
    trains one predictor on a fold's training split, picks its threshold on the validation part, writes
    ``DIR/checkpoint.pt`` (S-RNN weights + config + threshold) and ``DIR/metrics.jsonl``, reports the test fold.
``srnn evaluate --task brain4cars [--data-root R] [--split stratified|released] [--folds 0 1 ...] --predictor srnn ...``
    cross-validation: for every setting (Lane change, Turns, All) and fold, each predictor is trained on the
    fold's training split less a stratified validation part (or loaded from ``NAME=CHECKPOINT``), its threshold is
    chosen on that validation part (training folds only), and it plays the test fold through
    ``srnn/ManeuverAnticipation-v0``; the table gives precision, recall and time-to-maneuver (mean over folds, std
    in parentheses) beside the published rows, and the last line is one JSON object. ``--out DIR`` also writes the
    threshold sweep plot and results.json.

Adding a predictor: register a :class:`~srnn_models.registry.PredictorEntry` for tasks ``("brain4cars",
"highway")`` whose ``build(ctx)`` takes a :class:`~srnn_models.registry.FitContext`: ``ctx.make_env(split)`` builds
the fold's env (``split`` in fit, val, train, test; extra kwargs go to the env, e.g. ``reward="probability"``),
``ctx.iterations`` / ``ctx.seed`` / ``ctx.progress`` / ``ctx.size`` are the budget, ``ctx.options["setting"]`` and
``ctx.options["augment"]`` the setting and the S-RNN's augmentation (and ``select`` / ``class_weight`` / ``lr`` /
``weight_decay`` / ``dropout``, the :data:`SRNN_RECIPE` keys). The returned predictor's ``act(obs)`` must give the
Box action of maneuver probabilities, (5,) for a single env; it is played one sequence at a time with
``reset(1)`` before each.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ..evaluation import EvaluateCommand, Evaluation, Resolved, add_device_arguments, add_folds_argument, add_training_arguments
from ..evaluation import folds_of, run_protocol, stderr_log
from ..commands import set_threads
from ..evaluation import number as _number
from ..evaluation import rate as _rate
from ..registry import FitContext, PredictorEntry, PredictorRequest
from ..registry import register as register_predictor
from ..registry import resolve

__all__ = [
    "PUBLISHED",
    "TITLES",
    "collect_probabilities",
    "run_cross_validation",
    "register",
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
def _bank_batch(
    task: Any, idx: np.ndarray, rng: np.random.Generator | None = None, augment: float = 0.0, min_length: int = 4
) -> dict[str, Any]:
    """A time-major training batch from a ManeuverTask's bank: the house batch layout of
    :func:`srnn_envs.stgraph.batch_sequences` (zeros and label -1 past a sequence's end, ``time_mask`` (T, B)) plus
    ``step_weight`` (T, B), the decay weights of :func:`decay_weights`.

    ``augment`` > 0: each sequence is, with that probability, replaced by one of the authors' augmented
    sub-sequences (their ``use_data_augmentation`` / ``copy_start_state``): step 0 followed by a contiguous block
    of later steps, at least ``min_length`` steps in all, labelled with the maneuver and weighted from its own end.
    """
    from srnn_envs.stgraph import STSequence, batch_sequences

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
    import torch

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
    import torch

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


def _model_probabilities(model: Any, task: Any, label_type: str = "driver") -> list[np.ndarray]:
    """Whole-sequence forward pass over a task's bank (validation only; the test fold is played via the env)."""
    import torch

    from ..srnn import to_batch

    idx = np.arange(len(task.bank))
    batch = _bank_batch(task, idx)
    with torch.no_grad():
        model.eval()
        out, _ = model(to_batch({k: batch[k] for k in ("nodes", "edges", "node_mask", "edge_mask")},
                                next(model.parameters()).device))
        model.train()
        p = torch.softmax(out[label_type][:, :, 0, :], dim=-1).cpu().numpy()  # [T, B, C]
    return [p[: int(task.bank.lengths[i]), i] for i in idx]


def _val_nll(model: Any, task: Any) -> float:
    probs = _model_probabilities(model, task)
    y = task.dataset.labels
    return float(-np.mean([np.log(max(float(p[-1, int(c)]), 1e-9)) for p, c in zip(probs, y)]))


def _val_f1(model: Any, task: Any, maneuvers: Sequence[int]) -> float:
    """Minus the best F1 of the threshold sweep on a validation task (lower is better, as the Trainer wants):
    the score the evaluation reports, at its best threshold."""
    from srnn_envs.driving.metrics import DEFAULT_THRESHOLDS, threshold_sweep

    sweep = threshold_sweep(_model_probabilities(model, task), task.dataset.labels, maneuvers, DEFAULT_THRESHOLDS,
                            task.dataset.step_seconds)
    return -max(s.f1 for s in sweep)


#: the S-RNN training recipe of both variants (srnn, srnn-noedge), chosen on the validation parts of the training
#: folds (README "Maneuver anticipation"): ``select`` the validation score that keeps the best weights (``f1``:
#: the best F1 of the threshold sweep, ``nll``: the last step's NLL), ``class_weight`` the power of
#: :func:`class_weights`, ``lr`` Adam's step, ``weight_decay`` its L2 term, ``dropout`` the dropout before the
#: softmax, ``edge_dropout`` the dropout on the edgeRNN outputs (S-RNN only; both training only), ``edge_skip``
#: the driver nodeRNN also reading each edge's features beside its edgeRNN's output (S-RNN only,
#: :attr:`~srnn_models.srnn.SRNNConfig.edge_skip`); the CLI's ``--select`` / ``--class-weight`` / ``--lr`` /
#: ``--weight-decay`` / ``--dropout`` / ``--edge-dropout`` / ``--edge-skip`` set them
SRNN_RECIPE = {"select": "f1", "class_weight": 1.0, "lr": 1e-3, "weight_decay": 0.0, "dropout": 0.3, "edge_dropout": 0.0,
               "edge_skip": False}
#: the probability of replacing an S-RNN training sequence by one of the authors' augmented sub-sequences
#: (``--augment``; the authors' 0.8 gives 4 extra samples per sequence): 0.5 won the third validation round
#: (README "Maneuver anticipation"; validation min(P, R) 79.3 against 77.8 at 0.8)
AUGMENT = 0.5
SELECT_SCORES = ("f1", "nll")


def _srnn_predictor(model: Any, graph: Any, space: Any, name: str) -> Any:
    """A :class:`~srnn_models.predictor.ModelPredictor` whose action is the driver nodeRNN's softmax (5,)."""
    import torch

    from ..predictor import ModelPredictor

    def to_action(outputs: Mapping[str, Any], single: bool) -> np.ndarray:
        p = torch.softmax(outputs["driver"][:, 0, :], dim=-1).cpu().numpy().astype(np.float32)
        return p[0] if single else p

    pred = ModelPredictor(model, graph, space, to_action=to_action, name=name)
    pred.model_config = model.config  # type: ignore[attr-defined]
    return pred


def _build_srnn(ctx: FitContext, use_edge_rnns: bool = True):
    import torch

    from ..sizes import srnn_config
    from ..srnn import StructuralRNN
    from ..train import TrainConfig, Trainer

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
        return _bank_batch(task, rng.choice(n, size=batch_size, replace=n < batch_size), rng, float(ctx.options.get("augment", AUGMENT)))

    select = ctx.options.get("select", SRNN_RECIPE["select"])
    if select not in SELECT_SCORES:
        raise ValueError(f"select: expected one of {list(SELECT_SCORES)}, got {select!r}")
    vtask = val_env.unwrapped.task
    maneuvers = _setting_maneuvers(task.dataset, ctx.options.get("setting", "all"))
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
    return _srnn_predictor(model, graph, fit_env.action_space, "srnn" if use_edge_rnns else "srnn-noedge")


def load_srnn(name: str, ctx: FitContext, checkpoint: str):
    """An S-RNN of ``srnn train --task brain4cars`` (a checkpoint file or its run folder)."""
    from srnn_envs.stgraph import STGraph

    from ..srnn import SRNNConfig, StructuralRNN
    from ..train import checkpoint_file, load_checkpoint, resolve_device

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
    return _srnn_predictor(model.to(resolve_device(ctx.device)).eval(), graph, env.action_space, name)


def build_srnn(ctx: FitContext):
    """S-RNN on the driver/inside/outside graph: LSTM(64) edgeRNNs, RNN(64) driver nodeRNN, softmax(5)."""
    return _build_srnn(ctx, True)


def build_srnn_noedge(ctx: FitContext):
    """S-RNN without edgeRNNs: the summed edge features go straight into the RNN(64) nodeRNN."""
    return _build_srnn(ctx, False)


def build_linear(ctx: FitContext):
    """The SVM-style linear classifier on the concatenated inside + outside features of the last 7 steps."""
    from ..linear import LinearClassifier, LinearPredictor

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
_MANEUVER_TASKS = ("brain4cars", "highway")
for _e in (
    PredictorEntry("srnn", TITLES["srnn"], True, build_srnn, lambda ctx, ck: load_srnn("srnn", ctx, ck),
                   tasks=_MANEUVER_TASKS, description="driver/inside/outside st-graph, the authors' decay loss"),
    PredictorEntry("srnn-noedge", TITLES["srnn-noedge"], True, build_srnn_noedge,
                   lambda ctx, ck: load_srnn("srnn-noedge", ctx, ck), tasks=_MANEUVER_TASKS),
    PredictorEntry("linear", TITLES["linear"], True, build_linear, tasks=_MANEUVER_TASKS,
                   description="softmax regression on the last 7 steps' features"),
    PredictorEntry("ppo", TITLES["ppo"], True, "srnn_models.sb3_predictor:build_maneuver_ppo", tasks=_MANEUVER_TASKS,
                   description="stable-baselines3 PPO (the sb3 extra)"),
):
    register_predictor(_e)


def collect_probabilities(env: Any, predictor: Any) -> tuple[list[np.ndarray], np.ndarray]:
    """Play every sequence of ``env`` (in order) with ``predictor``; per-step probabilities (T_k, C) (each action
    normalised to sum 1; the env has rejected any action outside [0, 1] or summing to 0) and the sequences' labels."""
    from srnn_envs.driving.metrics import normalize_probabilities

    from ..predictor import rollout_sequences_vector

    probs, labels = [], []
    for ep in rollout_sequences_vector(env, predictor):
        rows = []
        for action in ep.actions:
            a = np.asarray(action, dtype=np.float64)
            rows.append(normalize_probabilities(a))
        probs.append(np.array(rows))
        labels.append(int(ep.reset_info["label"]))
    return probs, np.array(labels, dtype=np.int64)


# ------------------------------------------------------------------------------------------ cross-validation
#: where a fold's threshold is chosen: ``val`` (the validation part of the training folds, the default) or
#: ``test`` (the test fold itself: the authors' protocol, reported only as "published protocol")
THRESHOLD_ON = ("val", "test")
PUBLISHED_PROTOCOL = "published protocol: thresholds chosen on the test folds"


#: how a threshold is chosen from a sweep: ``balanced`` (the default) the best min(precision, recall),
#: ``f1`` the best F1 (:func:`srnn_envs.driving.metrics.choose_threshold`)
THRESHOLD_RULES = ("balanced", "f1")


def _check_threshold_on(threshold_on: str, rule: str = "balanced") -> None:
    if threshold_on not in THRESHOLD_ON:
        raise ValueError(f"threshold_on: expected one of {list(THRESHOLD_ON)}, got {threshold_on!r}")
    if rule not in THRESHOLD_RULES:
        raise ValueError(f"threshold_rule: expected one of {list(THRESHOLD_RULES)}, got {rule!r}")


def balanced_threshold(sweep: Sequence[Any]) -> float:
    """The threshold of a sweep (ManeuverScores) where the worse of precision and recall is best; ties go to the
    lowest threshold. The table is judged on both; the best-F1 threshold of a confident model sits where its
    precision is well above its recall."""
    if not sweep:
        raise ValueError("balanced_threshold: empty sweep")
    best = max(range(len(sweep)), key=lambda i: (round(min(sweep[i].precision, sweep[i].recall), 12), -i))
    return sweep[best].threshold


def score_fold(
    val_probs: Sequence[np.ndarray], val_labels: np.ndarray, test_probs: Sequence[np.ndarray], test_labels: np.ndarray,
    maneuvers: Sequence[int], step_seconds: float, threshold_on: str = "val", threshold_rule: str = "balanced",
) -> tuple[Any, list]:
    """One fold of the protocol: the threshold chosen by ``threshold_rule`` (:data:`THRESHOLD_RULES`) on the
    validation split (``threshold_on="test"``: the best F1 on the test split itself, the authors' choice,
    optimistic), the test split scored at it. Returns (test ManeuverScores, validation sweep)."""
    from srnn_envs.driving.metrics import DEFAULT_THRESHOLDS, choose_threshold, evaluate_probabilities, threshold_sweep

    _check_threshold_on(threshold_on, threshold_rule)
    vsweep = threshold_sweep(val_probs, val_labels, maneuvers, DEFAULT_THRESHOLDS, step_seconds)
    if threshold_on == "test":
        th = choose_threshold(threshold_sweep(test_probs, test_labels, maneuvers, DEFAULT_THRESHOLDS, step_seconds))
    else:
        th = balanced_threshold(vsweep) if threshold_rule == "balanced" else choose_threshold(vsweep)
    return evaluate_probabilities(test_probs, test_labels, th, maneuvers, step_seconds), vsweep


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
    from srnn_envs.driving.env import load_source
    from srnn_envs.driving.env import make_env
    from srnn_envs.driving.metrics import DEFAULT_THRESHOLDS, fold_summary, threshold_sweep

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
    _check_threshold_on(threshold_on, threshold_rule)
    results: dict[str, Any] = {"source": dataset.source, "folds": split, "k": len(fold_ids), "scores": {}, "sweeps": {},
                               "threshold_on": threshold_on, "threshold_rule": threshold_rule}
    t0 = time.perf_counter()
    runs = []
    for setting in settings:
        if not _setting_maneuvers(dataset, setting):
            log(f"setting {setting}: the data set holds no maneuver of {_setting_classes(setting)[1:]}; skipped")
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
        maneuvers = _setting_maneuvers(dataset, setting)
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


def _setting_classes(setting: str) -> tuple[str, ...]:
    from srnn_envs.driving.protocol import SETTINGS

    return SETTINGS[setting]


def _setting_maneuvers(dataset: Any, setting: str) -> list[int]:
    """Indices of the setting's maneuver classes (straight left out) that ``dataset`` holds (a generated highway
    set may lack turns)."""
    counts = dataset.class_counts()
    return [dataset.classes.index(c) for c in _setting_classes(setting) if c != dataset.classes[0] and counts.get(c, 0) > 0]


def _title(label: str) -> str:
    """The table title of a predictor label (``NAME`` or ``NAME=CHECKPOINT``)."""
    name, _, ckpt = label.partition("=")
    return TITLES.get(name, name) if not ckpt else f"{name} ({Path(ckpt).name})"


def format_table(results: Mapping[str, Any], predictors: Sequence[str], settings: Sequence[str] = SETTING_ORDER) -> str:
    """The maneuver-anticipation table; ``predictors`` are labels (``NAME`` or ``NAME=CHECKPOINT``). Results of
    ``threshold_on="test"`` say so in the method column (``[published protocol]``)."""
    from srnn_envs.driving.metrics import SETTING_TITLES

    mark = " [published protocol]" if results.get("threshold_on") == "test" else ""
    w = max([28] + [len(_title(p) + mark) + 1 for p in predictors])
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
        lines.append(f"{_title(p) + mark:{w}s}" + "".join(cells))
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


def _json_summary(results: Mapping[str, Any], predictors: Sequence[str], settings: Sequence[str],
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


def _plot(results: Mapping[str, Any], path: Path) -> str:
    """Mean over folds of the test-fold sweep (precision / recall / F1 vs threshold) with the mean chosen threshold."""
    from srnn_envs.driving.metrics import ManeuverScores, plot_threshold_sweep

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


# ------------------------------------------------------------------------------------------ commands
def _add_common(p: argparse.ArgumentParser, common: bool = True) -> None:
    if common:
        p.add_argument("--data-root", default=None, help="Brain4Cars folder (features/*.mat); default $SRNN_BRAIN4CARS_ROOT, else synthetic")
        p.add_argument("--json", action="store_true", help="print one JSON object on the last line")
    p.add_argument("--synthetic-sequences", type=_number(int), default=200, help="size of the synthetic source (no data root)")


def _add_data_check(p: argparse.ArgumentParser) -> None:
    _add_common(p)


def _run_data_check(args: argparse.Namespace) -> int:
    from srnn_envs.driving.data import ManeuverDataError, released_split, resolve_root
    from srnn_envs.driving.env import load_source

    try:
        ds = load_source(args.data_root, {"sequences": args.synthetic_sequences})
    except ManeuverDataError as err:
        print(f"srnn data check: {err}", file=sys.stderr)
        return 2
    s = ds.summary()
    print(f"source: {s['source']}")
    print(f"sequences: {s['sequences']}   features: {s['features']} ({s['inside_features']} inside, {s['outside_features']} outside)   step: {s['step_seconds']} s")
    print(f"steps per sequence: min {s['steps']['min']}, max {s['steps']['max']}, histogram {s['steps']['histogram']}")
    print("sequences per class:")
    for c, n in s["class_counts"].items():
        print(f"  {c:12s} {n:5d}")
    print("feature ranges:")
    for name, (lo, hi) in s["feature_ranges"].items():
        print(f"  {name:14s} [{lo:9.4f}, {hi:9.4f}]")
    out = {k: v for k, v in s.items() if k != "class_counts"}
    out["steps"] = {**s["steps"], "histogram": {str(k): v for k, v in s["steps"]["histogram"].items()}}
    root = resolve_root(args.data_root)  # the folder load_source read (argument or $SRNN_BRAIN4CARS_ROOT)
    if root is not None and (root / "rnn_splits").is_dir():
        try:
            rs = released_split(ds, root).summary()
            print(f"released split (rnn_splits/all/fold_1): {rs['train']} train, {rs['test']} test, {rs['unused']} unused sequences "
                  f"({rs['train_columns_matched']}/{rs['train_columns']} augmented training columns matched)")
            out["released_split"] = rs
        except ManeuverDataError as err:
            print(f"released split: {err}", file=sys.stderr)
            return 2
    out["class_counts"] = s["class_counts"]  # last key, as documented
    if args.json:
        print(json.dumps(out))
    return 0


def _add_cv_args(p: argparse.ArgumentParser, common: bool = True) -> None:
    p.add_argument("--split", choices=("stratified", "released"), default="stratified",
                   help="stratified k-fold split (seeded) or the authors' released split (one shared test set)")
    p.add_argument("--k", type=_number(int), default=5, help="number of stratified folds")
    p.add_argument("--fold-seed", type=int, default=0, help="seed of the stratified folds")
    add_training_arguments(p, "brain4cars", "paper", 600)
    p.add_argument("--augment", type=_number(float, zero_ok=True), default=AUGMENT,
                   help=f"probability of replacing an S-RNN training sequence by an augmented sub-sequence (default {AUGMENT}, "
                        "chosen on validation; 0.8: the authors' 4 extra samples per sequence; 0 disables)")
    p.add_argument("--threshold-on", choices=THRESHOLD_ON, default="val",
                   help="where each fold's threshold is chosen: val (the validation part of the training folds, the "
                        "default) or test (the test fold itself, as the authors did: printed as 'published protocol', "
                        "optimistic; use it with --split released to compare with the published rows)")
    p.add_argument("--threshold-rule", choices=THRESHOLD_RULES, default="balanced",
                   help="how the validation sweep picks the threshold: balanced (the best min(precision, recall), the "
                        "default) or f1 (the best F1)")
    p.add_argument("--select", choices=SELECT_SCORES, default=SRNN_RECIPE["select"],
                   help="S-RNN early stopping on the validation part: f1 (the best F1 of the threshold sweep, the "
                        "default) or nll (the last step's NLL)")
    p.add_argument("--class-weight", type=_number(float, zero_ok=True), default=SRNN_RECIPE["class_weight"],
                   help="S-RNN loss weight of a class: (N / (C * n_c)) ** this (1: inverse frequency, the default; 0: "
                        "unweighted)")
    p.add_argument("--lr", type=_number(float), default=SRNN_RECIPE["lr"],
                   help=f"S-RNN Adam step size (default {SRNN_RECIPE['lr']})")
    p.add_argument("--weight-decay", type=_number(float, zero_ok=True), default=SRNN_RECIPE["weight_decay"],
                   help=f"S-RNN Adam weight decay (default {SRNN_RECIPE['weight_decay']})")
    p.add_argument("--dropout", type=_rate, default=SRNN_RECIPE["dropout"],
                   help=f"S-RNN dropout before the softmax, training only (default {SRNN_RECIPE['dropout']})")
    p.add_argument("--edge-dropout", type=_rate, default=SRNN_RECIPE["edge_dropout"],
                   help=f"S-RNN dropout on the edgeRNN outputs, training only (default {SRNN_RECIPE['edge_dropout']})")
    p.add_argument("--edge-skip", action=argparse.BooleanOptionalAction, default=SRNN_RECIPE["edge_skip"],
                   help="the S-RNN's driver nodeRNN also reads each edge's features beside its edgeRNN's output "
                        f"(default {'on' if SRNN_RECIPE['edge_skip'] else 'off'})")
    if common:
        p.add_argument("--no-progress", action="store_true", help="no progress lines on stderr")


def _recipe(args: argparse.Namespace) -> dict[str, Any]:
    """The :data:`SRNN_RECIPE` keys of the command line."""
    return {"select": args.select, "class_weight": args.class_weight, "lr": args.lr, "weight_decay": args.weight_decay,
            "dropout": args.dropout, "edge_dropout": args.edge_dropout, "edge_skip": args.edge_skip}


def _add_train(p: argparse.ArgumentParser) -> None:
    _add_common(p)
    _add_cv_args(p)
    p.add_argument("--model", default="srnn", help="a trainable predictor of the registry (srnn evaluate --task brain4cars --list-predictors)")
    p.add_argument("--fold", type=int, default=0, help="0-based fold")
    p.add_argument("--setting", choices=SETTING_ORDER, default="all")
    p.add_argument("--out", default=None, help="folder for checkpoint.pt, metrics.jsonl, results.json")
    add_device_arguments(p)


def _run_train(args: argparse.Namespace) -> int:
    from srnn_envs.driving.data import ManeuverDataError
    from srnn_envs.driving.env import load_source
    from srnn_envs.driving.env import make_env

    from ..outputs import atomic_write
    from ..registry import RegistryError, get
    from ..train import atomic_save

    set_threads()
    try:
        entry = get("brain4cars", args.model)
        if not entry.trainable:
            raise RegistryError(f"predictor {args.model!r} is training-free; nothing to train")
        dataset = load_source(args.data_root, {"sequences": args.synthetic_sequences})
        env_kw = dict(dataset=dataset, data_root=args.data_root, fold=args.fold, folds=args.split, k=args.k, seed=args.fold_seed, setting=args.setting)
        test_env = make_env(split="test", **env_kw)
        log = stderr_log(args)
        ctx = FitContext(task="brain4cars", make_env=lambda split, **kw: make_env(split=split, **{**env_kw, **kw}),
                         size=args.size, iterations=args.iterations, seed=args.seed, fold=args.fold,
                         progress=not args.no_progress, log=log, device=args.device,
                         options={"setting": args.setting, "augment": args.augment, **_recipe(args)})
        pred = entry.builder()(ctx)
    except (ManeuverDataError, ValueError) as err:
        print(f"srnn train: {err}", file=sys.stderr)
        return 2
    maneuvers = _setting_maneuvers(dataset, args.setting)
    if not maneuvers:
        print(f"srnn train: the data set holds no maneuver of setting {args.setting!r}", file=sys.stderr)
        return 2
    vp, vy = collect_probabilities(ctx.make_env("val"), pred)
    tp, ty = collect_probabilities(test_env, pred)
    sc, _ = score_fold(vp, vy, tp, ty, maneuvers, dataset.step_seconds, args.threshold_on, args.threshold_rule)
    th = sc.threshold
    where = "validation part of the training folds" if args.threshold_on == "val" else PUBLISHED_PROTOCOL.replace("folds", "fold")
    print(f"{args.model} fold {args.fold} ({args.split}, {args.setting}): threshold {th:.2f} ({where})")
    print(f"test: precision {100 * sc.precision:.1f}%  recall {100 * sc.recall:.1f}%  time-to-maneuver {sc.time_to_maneuver:.2f} s  "
          f"FPR {100 * sc.false_positive_rate:.1f}%  ({sc.sequences} sequences)")
    row = {"task": "brain4cars", "model": args.model, "fold": args.fold, "split": args.split, "setting": args.setting,
           "source": dataset.source, "threshold_on": args.threshold_on, **sc.to_dict()}
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        model = getattr(pred, "model", None)
        if model is not None:
            cfg = getattr(pred, "model_config", None)
            atomic_save({"model": model.state_dict(), "predictor": args.model, "threshold": th,
                         "model_config": cfg.to_dict() if cfg is not None else None,
                         "graph": test_env.unwrapped.stgraph.to_dict(), "stats": [s.tolist() for s in test_env.unwrapped.task.stats or ()]},
                        out / "checkpoint.pt")
        atomic_write(out / "metrics.jsonl", lambda tmp: tmp.write_text("".join(json.dumps(r) + "\n" for r in ctx.train_log)),
                     "the metrics log")
        atomic_write(out / "results.json", lambda tmp: tmp.write_text(json.dumps(row, indent=1)), "the results file")
        row["out"] = str(out)
    if args.json:
        print(json.dumps(row))
    return 0


def _settings(text: str) -> list[str]:
    settings = [s.strip() for s in text.split(",") if s.strip()]
    bad = [s for s in settings if s not in SETTING_ORDER]
    if bad or not settings:
        raise argparse.ArgumentTypeError(f"unknown setting(s) {bad or text!r}; choose from {list(SETTING_ORDER)}")
    return settings


def _fold_indices(args: argparse.Namespace) -> list[int] | None:
    folds = folds_of(args)
    if folds is None:
        return None
    try:
        return [int(f) for f in folds]
    except ValueError:
        raise ValueError(f"--folds: expected 0-based fold indices, got {folds}") from None


def _add_evaluate(p: argparse.ArgumentParser) -> None:
    _add_common(p, common=False)
    _add_cv_args(p, common=False)
    add_folds_argument(p, "0-based fold indices of --split")
    p.add_argument("--settings", type=_settings, default=list(SETTING_ORDER), help="comma-separated from lane, turns, all")
    p.add_argument("--out", default=None, help="folder for threshold_sweep.png and results.json")


def _run_evaluate(args: argparse.Namespace, resolved: Resolved) -> Evaluation:
    set_threads()
    requests = [r for r, _ in resolved]
    labels = [r.label for r in requests]
    res = run_cross_validation(
        args.data_root, args.split, args.k, args.fold_seed, requests, args.settings, args.iterations, args.size,
        args.seed, _fold_indices(args), {"sequences": args.synthetic_sequences}, progress=False,
        log=stderr_log(args), augment=args.augment, device=args.device, threshold_on=args.threshold_on,
        threshold_rule=args.threshold_rule, recipe=_recipe(args),
    )
    from ..outputs import atomic_write

    where = "thresholds chosen on the training folds" if args.threshold_on == "val" else PUBLISHED_PROTOCOL
    lines = [f"Maneuver anticipation on {res['source']} ({res['folds']} folds: {res['k']}; {where})",
             format_table(res, labels, args.settings)]
    extra: dict[str, Any] = {"iterations": args.iterations, "size": args.size, "augment": args.augment,
                             "threshold_on": args.threshold_on, "threshold_rule": args.threshold_rule, **_recipe(args),
                             "protocol": "ours" if args.threshold_on == "val" else "published"}
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        extra["plot"] = _plot(res, out / "threshold_sweep.png")
        full = _json_summary(res, labels, args.settings, extra)
        full["per_fold"] = {k: [s.to_dict() for s in v] for k, v in res["scores"].items()}
        atomic_write(out / "results.json", lambda tmp: tmp.write_text(json.dumps(full, indent=1)), "the results file")
        lines.append(f"wrote {out / 'results.json'} and {extra['plot']}")
    summary = _json_summary(res, labels, args.settings, extra)
    return Evaluation("brain4cars", summary.pop("results"), "\n".join(lines), {k: v for k, v in summary.items() if k != "task"})


EVALUATE = EvaluateCommand(
    _add_evaluate, _run_evaluate, default_predictors=("srnn", "srnn-noedge", "linear"),
    data_root_help="Brain4Cars folder (features/*.mat); default $SRNN_BRAIN4CARS_ROOT, else synthetic",
)


def register(registry: dict[str, dict[str, Any]]) -> None:
    registry["data check"]["brain4cars"] = (_add_data_check, _run_data_check)
    registry["train"]["brain4cars"] = (_add_train, _run_train)
    registry["evaluate"]["brain4cars"] = EVALUATE
