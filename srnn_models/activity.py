"""CAD-120 activity detection and anticipation, the torch side (the paper's Table 2): its predictors, their
training, the env play that scores them and the tables; the command line is :mod:`srnn_models.tasks.cad120`.

Predictors (registered in :mod:`srnn_models.registry`; all on the human-object st-graph of
:func:`srnn_envs.activity.graph.activity_graph`, sizes from :mod:`srnn_models.sizes`):

- ``srnn``: S-RNN, one model per task (detection; anticipation), edgeRNNs LSTM(128), nodeRNNs LSTM(256) and a
  softmax per nodeRNN (``--size paper``);
- ``multitask``: one S-RNN for both tasks: each nodeRNN gets a second softmax. Built here by
  giving every nodeRNN's output layer 2C outputs instead of C: the first C logits are the detection softmax, the
  last C the anticipation softmax (two independent linear maps of the same hidden state, i.e. two heads); the
  loss is the sum of the two masked cross-entropies;
- ``srnn-noedge``: S-RNN without edgeRNNs (``use_edge_rnns=False``), one model per task.

Protocol: leave-one-subject-out over the subjects of the source (``subjects.tsv`` for the real data): train on
the other subjects' videos, test on the held-out subject's by playing ``srnn/ActivityAnticipation-v0`` (mode
multitask: both tasks' labels of every segment) through the :class:`~srnn_models.predictor.Predictor` interface,
one video per episode; macro F1 over classes both ways (:mod:`srnn_envs.activity.metrics`), per fold and averaged
over folds. Training: the house :class:`~srnn_models.train.Trainer` with :func:`~srnn_models.train.masked_loss`
(targets < 0 ignored), Adam, mini-batches of whole videos padded to the longest (``time_mask``), no truncation of
BPTT. ``srnn evaluate --task cad120 --predictor srnn=CHECKPOINT`` tests a model of ``srnn train --task cad120`` on
every ``--folds`` subject's videos (its own task only).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import torch
from torch import nn

from srnn_envs.activity.graph import NEXT_SUFFIX
from srnn_envs.activity.data import AFFORDANCES, SUB_ACTIVITIES
from srnn_envs.activity.protocol import validation_split
from srnn_envs.activity.metrics import confusion_matrix, macro_scores
from srnn_envs.stgraph import STGraph, obs_key
from srnn_envs.batches import STSequence, batch_sequences
from srnn_models.commands import rate
from srnn_models.predictor import ModelPredictor, Predictor, rollout_sequences_vector
from srnn_models.registry import FitContext
from srnn_models.sizes import srnn_config
from srnn_models.srnn import EDGE_POOLS, StructuralRNN, to_batch
from srnn_models.train import TrainConfig, Trainer, checkpoint_file, load_checkpoint, masked_loss, resolve_device

__all__ = [
    "MODELS",
    "PUBLISHED",
    "Recipe",
    "LabelPredictor",
    "build_model",
    "train_model",
    "validation_scores",
    "predict",
    "play_confusions",
    "validation_split",
    "fit_predictor",
    "load_predictor",
]

MODELS = ("srnn", "multitask", "srnn-noedge")
TASKS = ("detection", "anticipation")
LABELS = (("sub_activity", "human", SUB_ACTIVITIES), ("affordance", "object", AFFORDANCES))
#: the result keys "<task>/<label>", in the column order of the paper's Table 2
COLUMNS = tuple(f"{t}/{lab}" for t in TASKS for lab, _, _ in LABELS)

#: the paper's Table 2 (Jain et al. CVPR 2016): F1 (%) detection sub-activity, detection affordance,
#: anticipation sub-activity, anticipation affordance
PUBLISHED: dict[str, tuple[float, float, float, float]] = {
    "Koppula et al.": (80.4, 81.5, 37.9, 36.7),
    "S-RNN": (83.2, 88.7, 62.3, 80.7),
    "S-RNN multi-task": (82.4, 91.1, 65.6, 80.9),
}
TITLES = {"srnn-noedge": "S-RNN w/o edgeRNNs", "srnn": "S-RNN", "multitask": "S-RNN multi-task"}
_PUBLISHED_OF = {"srnn": "S-RNN", "multitask": "S-RNN multi-task"}


# ---------------------------------------------------------------------------------------------------- models
def build_model(name: str, graph: STGraph, size: str = "paper", dropout: float = 0.0,
                edge_layers: Sequence[str] = (), edge_dropout: float = 0.0, edge_skip: bool = False,
                edge_pool: str = "sum", split_edge_rnns: bool = False) -> StructuralRNN:
    """The S-RNN of a predictor (module docstring) at a size of :mod:`srnn_models.sizes`, ``dropout`` before the
    softmax layers and ``edge_dropout`` on the edgeRNN outputs (training only; the weights do not depend on
    them), ``edge_layers`` the edgeRNNs' layer stack in place of the size's (empty: the size's), ``edge_skip``
    the summed edge features beside the edgeRNN outputs (:class:`~srnn_models.srnn.SRNNConfig`; these three have
    no effect without edgeRNNs); ``edge_pool`` how a node's incident edges of one type are pooled (``sum`` or
    ``mean``, for any predictor); ``split_edge_rnns`` one human-object edgeRNN for the human and one for the
    objects (no effect without edgeRNNs). The multi-task model's heads give 2C logits per node."""
    if name not in MODELS:
        raise ValueError(f"CAD-120 model must be one of {MODELS}, got {name!r}")
    config = srnn_config("cad120", size, use_edge_rnns=name != "srnn-noedge", dropout=dropout,
                         edge_dropout=edge_dropout if name != "srnn-noedge" else 0.0,
                         edge_skip=bool(edge_skip) and name != "srnn-noedge", edge_pool=edge_pool,
                         split_edge_rnns=bool(split_edge_rnns) and name != "srnn-noedge")
    if edge_layers:
        config = config.with_(edge_layers=tuple(edge_layers))
    model = StructuralRNN.from_stgraph(graph, config)
    if name == "multitask":
        for key, head in list(model.heads.items()):
            model.heads[key] = nn.Linear(head.in_features, 2 * head.out_features)
    return model


def _split_outputs(graph: STGraph, outputs: Mapping[str, torch.Tensor]) -> tuple[dict, dict]:
    """Multi-task outputs {type: (T, B, N, 2C)} -> (detection {type: (..., C)}, anticipation {type: (..., C)})."""
    det, ant = {}, {}
    for t in graph.node_types:
        if t.name in outputs:
            c = t.classes
            det[t.name], ant[t.name] = outputs[t.name][..., :c], outputs[t.name][..., c:]
    return det, ant


def multitask_loss(graph: STGraph):
    """Sum of :func:`masked_loss` on the detection heads (targets ``type``) and on the anticipation heads
    (targets ``type:next``)."""
    base = masked_loss(graph)

    def loss_fn(model: nn.Module, batch: Mapping[str, Any], state: Any):
        outputs, state = model(batch, state)
        det, ant = _split_outputs(graph, outputs)
        l_det, m_det, _ = base(lambda b, s: (det, state), batch, state)
        nxt = {**batch, "targets": {t.name: batch["targets"][t.name + NEXT_SUFFIX] for t in graph.node_types}}
        l_ant, m_ant, _ = base(lambda b, s: (ant, state), nxt, state)
        metrics = {f"det:{k}": v for k, v in m_det.items()} | {f"ant:{k}": v for k, v in m_ant.items()}
        return l_det + l_ant, metrics, state

    return loss_fn


#: the part of a fold's training videos held out for validation (model selection never sees the test subject)
VAL_FRACTION = 0.15
#: what the validation videos select: ``f1`` (the mean macro F1 of the model's columns, the paper's measure) or
#: ``loss`` (the masked cross-entropy)
SELECT = ("f1", "loss")


@dataclass(frozen=True)
class Recipe:
    """The training knobs of a CAD-120 model beyond :class:`~srnn_models.train.TrainConfig` (the same for every
    predictor, so that S-RNN and S-RNN without edgeRNNs are compared like with like).

    - ``dropout``: dropout before each softmax layer;
    - ``input_dropout``: dropout on every node and edge feature of a training batch (each feature of each node /
      edge and segment zeroed with this probability, the rest scaled by 1/(1-p)); the features the edgeRNNs read
      (or, without edgeRNNs, the nodeRNNs) are the same ones;
    - ``select``: the validation score of :data:`SELECT` whose best validation keeps the weights;
    - ``edge_layers``: the edgeRNNs' layer stack (``("lstm:64",)``) in place of the size's (empty: the size's);
      S-RNN without edgeRNNs has none, so it is the same model whatever this is;
    - ``edge_dropout``: dropout on the edgeRNN outputs the nodeRNNs read (likewise no effect without edgeRNNs);
    - ``edge_skip``: the nodeRNNs also read each edge type's summed features beside its edgeRNN's output
      (likewise);
    - ``edge_pool``: ``sum`` (the paper's) or ``mean``: how each node's incident edges of one type are pooled
      before the edgeRNN (without edgeRNNs: before the nodeRNN), for every predictor,
      :attr:`~srnn_models.srnn.SRNNConfig.edge_pool`;
    - ``split_edge_rnns``: the human-object edgeRNN split in one for the human node and one for the object nodes
      (:attr:`~srnn_models.srnn.SRNNConfig.split_edge_rnns`; no effect without edgeRNNs).
    """

    dropout: float = field(default=0.0, metadata={"help": "dropout before the softmax layers", "type": rate})
    input_dropout: float = field(default=0.0, metadata={
        "help": "dropout on the node and edge features of training batches", "type": rate})
    select: str = field(default="f1", metadata={
        "help": "what the validation videos select the weights by", "choices": SELECT})
    edge_layers: tuple[str, ...] = field(default=(), metadata={
        "help": "the S-RNN's edgeRNN layer stack in place of the size's (e.g. lstm:64; none: the size's)",
        "metavar": "LAYER"})
    edge_dropout: float = field(default=0.0, metadata={"help": "dropout on the S-RNN's edgeRNN outputs", "type": rate})
    edge_skip: bool = field(default=False, metadata={
        "help": "the S-RNN's nodeRNNs also read each edge type's summed features beside its edgeRNN's output"})
    edge_pool: str = field(default="sum", metadata={
        "help": "how each node's incident edges of one type are pooled before the edgeRNN (w/o edgeRNNs: the "
                "nodeRNN), for every predictor: sum (the paper's) or mean over the edges present",
        "choices": EDGE_POOLS})
    split_edge_rnns: bool = field(default=False, metadata={
        "help": "the S-RNN's human-object edgeRNN split in one for the human and one for the objects (the paper "
                "shares one)"})

    def __post_init__(self) -> None:
        if self.edge_pool not in EDGE_POOLS:
            raise ValueError(f"Recipe.edge_pool must be one of {EDGE_POOLS}, got {self.edge_pool!r}")
        for name in ("dropout", "input_dropout", "edge_dropout"):
            v = getattr(self, name)
            if not 0.0 <= v < 1.0:
                raise ValueError(f"Recipe.{name} must be in [0, 1), got {v}")
        if self.select not in SELECT:
            raise ValueError(f"Recipe.select must be one of {SELECT}, got {self.select!r}")
        object.__setattr__(self, "edge_layers", tuple(self.edge_layers))


#: the default recipe of `srnn train|evaluate --task cad120`, chosen on validation videos of the training subjects
#: only (docs/results/cad120.md)
RECIPE = Recipe(dropout=0.5, input_dropout=0.6, select="f1", edge_dropout=0.5, edge_skip=True)
WEIGHT_DECAY = 0.0
#: the :class:`Recipe` fields, under the same names in a FitContext's options, on the command line and in checkpoints
RECIPE_FIELDS = tuple(f.name for f in fields(Recipe))


def _recipe_model(name: str, graph: STGraph, size: str, recipe: Recipe) -> StructuralRNN:
    """:func:`build_model` with a recipe's model fields (its dropouts act in training only)."""
    return build_model(name, graph, size, recipe.dropout, recipe.edge_layers, recipe.edge_dropout, recipe.edge_skip,
                       recipe.edge_pool, recipe.split_edge_rnns)


#: the default iterations of every CAD-120 model (chosen with the recipe on the validation videos)
ITERATIONS = 600


def _input_dropout(batch: dict[str, Any], p: float, rng: np.random.Generator) -> dict[str, Any]:
    """``batch`` (of :func:`batch_sequences`) with inverted dropout of rate ``p`` on its node and edge features."""
    if p <= 0:
        return batch
    keep = 1.0 - p
    out = dict(batch)
    for part in ("nodes", "edges"):
        out[part] = {k: v * (rng.random(v.shape) < keep).astype(v.dtype) / np.float32(keep)
                     for k, v in batch[part].items()}
    return out


@torch.no_grad()
def validation_scores(model: nn.Module, name: str, batch: Mapping[str, Any], graph: STGraph) -> dict[str, float]:
    """``{"loss", "f1"}`` of ``model`` on a batch of validation videos (targets of the model's mode, both tasks'
    for ``multitask``): the masked cross-entropy and the mean over the model's columns (sub-activity, affordance;
    per task) of the macro F1 (mean of per-class F1)."""
    loss_fn = multitask_loss(graph) if name == "multitask" else masked_loss(graph)
    tb = to_batch(batch, next(model.parameters()).device)
    loss = float(loss_fn(model, tb, None)[0])
    outputs, _ = model(tb)
    heads = _split_outputs(graph, outputs) if name == "multitask" else (outputs,)
    tm = np.asarray(batch["time_mask"])
    f1 = []
    for k, outs in enumerate(heads):
        for _, t, classes in LABELS:
            key = t if k == 0 else t + NEXT_SUFFIX
            pred = outs[t].argmax(-1).cpu().numpy()[tm]
            f1.append(macro_scores(confusion_matrix(np.asarray(batch["targets"][key])[tm], pred, len(classes)))["f1_mean"])
    return {"loss": loss, "f1": float(np.mean(f1))}


def train_model(
    name: str,
    mode: str,
    train_seqs: Sequence[STSequence],
    graph: STGraph,
    config: TrainConfig,
    size: str = "paper",
    max_objects: int = 5,
    val_fraction: float = VAL_FRACTION,
    recipe: Recipe = RECIPE,
    validation: str = "videos",
) -> tuple[StructuralRNN, list[dict[str, Any]]]:
    """Train one model on ``train_seqs`` (targets of ``mode``; ``multitask`` for the multi-task model).

    Model selection stays inside the training videos (:func:`validation_split`): with ``validation="videos"`` a
    seeded ``val_fraction`` of them (at least one, when there are two or more), with ``"subject"`` every video of
    their first subject (sorted; the model trains on the other subjects'), held out from training and scored every
    ``config.validate_every`` iterations
    (:func:`validation_scores`); the returned model has the weights of the best validation (the Trainer's
    best-weights mechanism, ``OUT/best.pt`` with an ``out_dir``): the highest macro F1 with ``recipe.select ==
    "f1"`` (among equal F1, the lower loss: the score is ``-f1 + 1e-3 * loss``), the lowest loss with ``"loss"``.
    The last history row carries ``best_iteration``, ``best_val_f1`` and ``best_val_loss`` of the returned weights."""
    torch.manual_seed(config.seed)
    model = _recipe_model(name, graph, size, recipe)
    train_seqs, val_seqs = validation_split(train_seqs, validation, val_fraction if config.validate_every else 0.0,
                                            config.seed)
    bs = min(config.batch_size, len(train_seqs))

    def sample(rng: np.random.Generator, noise: float):
        idx = rng.choice(len(train_seqs), size=bs, replace=False)
        return _input_dropout(batch_sequences([train_seqs[i] for i in idx]), recipe.input_dropout, rng)

    loss = multitask_loss(graph) if name == "multitask" else masked_loss(graph)
    extra = {"task": "cad120", "model": name, "mode": mode, "size": size, "max_objects": max_objects,
             "validation_videos": len(val_seqs), "validation": validation, "recipe": asdict(recipe)}
    validate = None
    if val_seqs:
        val_batch = batch_sequences(list(val_seqs))

        def validate(m: nn.Module) -> float:
            sc = validation_scores(m, name, val_batch, graph)
            return sc["loss"] if recipe.select == "loss" else -sc["f1"] + 1e-3 * sc["loss"]

    trainer = Trainer(model, config, sample, loss_fn=loss, validate=validate, extra=extra)
    history = trainer.fit()
    if trainer.restore_best() and history:
        model.eval()
        sc = validation_scores(model, name, val_batch, graph)
        history[-1].update(best_iteration=trainer.best_iteration, best_val_f1=sc["f1"], best_val_loss=sc["loss"])
    return model, history


@torch.no_grad()
def predict(model: StructuralRNN, mode: str, seqs: Sequence[STSequence], graph: STGraph, batch_size: int = 32
            ) -> dict[str, dict[str, dict[str, np.ndarray]]]:
    """Labels of a model trained for ``mode`` on ``seqs`` (which carry the multitask targets), from its batched
    forward pass: the reference that :func:`play_confusions` (the env road) is tested against.

    Returns ``{"pred": {task: {type: (S, N)}}, "true": {...}}`` over the S valid segments of ``seqs``, for
    task = ``mode`` (detection or anticipation) or both tasks for a multi-task model. Entries with true label -1
    (padding, the last segment in anticipation) are kept and ignored by the metrics.
    """
    model.eval()
    preds: dict[str, dict[str, list]] = {}
    trues: dict[str, dict[str, list]] = {}
    for a in range(0, len(seqs), batch_size):
        chunk = list(seqs[a : a + batch_size])
        b = batch_sequences(chunk)
        tm = np.asarray(b["time_mask"])
        outputs, _ = model(to_batch({k: v for k, v in b.items() if k != "time_mask" and k != "targets"},
                                    next(model.parameters()).device))
        if mode == "multitask":
            det, ant = _split_outputs(graph, outputs)
            by_task = {"detection": det, "anticipation": ant}
        else:
            by_task = {mode: outputs}
        for task, outs in by_task.items():
            for t in ("human", "object"):
                key = t if task == "detection" else t + NEXT_SUFFIX
                p = outs[t].argmax(-1).cpu().numpy()  # [T, B, N]
                y = np.asarray(b["targets"][key])
                preds.setdefault(task, {}).setdefault(t, []).append(p[tm])
                trues.setdefault(task, {}).setdefault(t, []).append(y[tm])
    return {
        "pred": {k: {t: np.concatenate(v) for t, v in d.items()} for k, d in preds.items()},
        "true": {k: {t: np.concatenate(v) for t, v in d.items()} for k, d in trues.items()},
    }


# ---------------------------------------------------------------------------------------------------- playing
class LabelPredictor(Predictor):
    """Plays ``srnn/ActivityAnticipation-v0`` with one model per task, or one multi-task model: each step's
    labels are the argmax of the model's logits (S-RNN's softmax per nodeRNN).

    ``models``: mode -> model (``detection``, ``anticipation`` or ``multitask``). :attr:`env_mode` is the env mode
    whose action has exactly this predictor's outputs: the model's own mode for one single-task model, else
    ``multitask`` (detection labels under ``node:<type>``, anticipation labels under ``node:<type>:next``).
    """

    def __init__(self, models: Mapping[str, nn.Module], graph: STGraph, name: str = "srnn") -> None:
        self.models = dict(models)
        bad = [m for m in self.models if m not in (*TASKS, "multitask")]
        if bad or not self.models:
            raise ValueError(f"LabelPredictor: modes must be among {TASKS + ('multitask',)}, got {list(self.models)}")
        self.graph = graph
        self.name = name
        self.env_mode = next(iter(self.models)) if len(self.models) == 1 else "multitask"
        # the models' raw outputs {type: (B, N, C)}; labels are taken below, per task
        self._players = {m: ModelPredictor(model, graph, None, to_action=lambda out, single: out, name=name)
                         for m, model in self.models.items()}

    def reset(self, num_envs: int = 1) -> None:
        for p in self._players.values():
            p.reset(num_envs)

    def reset_slots(self, done: np.ndarray) -> None:
        for p in self._players.values():
            p.reset_slots(done)

    def act(self, observation: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        single = np.asarray(observation[obs_key("node", "human")]).ndim == 2
        action: dict[str, np.ndarray] = {}
        for mode, player in self._players.items():
            outputs = player.act(observation)
            heads = dict(zip(TASKS, _split_outputs(self.graph, outputs))) if mode == "multitask" else {mode: outputs}
            for task, outs in heads.items():
                suffix = NEXT_SUFFIX if task == "anticipation" and self.env_mode == "multitask" else ""
                for t in ("human", "object"):
                    labels = outs[t].argmax(-1).cpu().numpy().astype(np.int64)  # [B, N]
                    action[obs_key("node", t + suffix)] = labels[0] if single else labels
        return action


def play_confusions(env: Any, predictor: Predictor) -> dict[str, np.ndarray]:
    """Play every video of an ``srnn/ActivityAnticipation-v0`` env once (one episode each) and score the labels
    against each step's ``info["target:<key>"]``: ``{"<task>/<label>": (C, C) confusion matrix}`` for the tasks
    of the env's mode (both for ``multitask``). Unlabelled entries (padded slots, the last segment in
    anticipation) carry target -1 and are ignored by :func:`~srnn_envs.activity.metrics.confusion_matrix`."""
    task = env.unwrapped.task

    def task_of(tkey: str) -> str:
        if task.mode != "multitask":
            return task.mode
        return "anticipation" if tkey.endswith(NEXT_SUFFIX) else "detection"

    true: dict[str, list[np.ndarray]] = {}
    pred: dict[str, list[np.ndarray]] = {}
    for ep in rollout_sequences_vector(env, predictor):
        for action, info in zip(ep.actions, ep.infos):
            for akey, tkey, t in task.outputs:
                label = next(lab for lab, node, _ in LABELS if node == t)
                key = f"{task_of(tkey)}/{label}"
                true.setdefault(key, []).append(np.asarray(info[f"target:{tkey}"]).reshape(-1))
                pred.setdefault(key, []).append(np.asarray(action[akey]).reshape(-1))
    classes = {label: len(names) for label, _, names in LABELS}
    return {key: confusion_matrix(np.concatenate(true[key]), np.concatenate(pred[key]), classes[key.split("/")[1]])
            for key in COLUMNS if key in true}


# ---------------------------------------------------------------------------------------------------- predictors
def train_config(ctx: FitContext) -> TrainConfig:
    return TrainConfig(
        iterations=ctx.iterations, batch_size=int(ctx.options.get("batch_size", 16)), optimizer="adam",
        lr=float(ctx.options.get("lr", 1e-3)), bptt=0, seed=ctx.seed, progress=ctx.progress, out_dir=ctx.out_dir,
        weight_decay=float(ctx.options.get("weight_decay", WEIGHT_DECAY)),
        validate_every=max(1, ctx.iterations // 20), device=ctx.device,
    )


def recipe_of(ctx: FitContext) -> Recipe:
    """The recipe of ``ctx.options``: :data:`RECIPE` with the fields the options give (None: RECIPE's)."""
    return replace(RECIPE, **{k: ctx.options[k] for k in RECIPE_FIELDS if ctx.options.get(k) is not None})


def fit_predictor(name: str, ctx: FitContext) -> LabelPredictor:
    """Train ``name`` on the fold's training videos (one model per task, or one multi-task model)."""
    modes = ["multitask"] if name == "multitask" else list(TASKS)
    cfg = train_config(ctx)
    models = {}
    for mode in modes:
        seqs = ctx.make_env("train", mode=mode).unwrapped.task.sequences
        ctx.log(f"fold {ctx.fold}: training {name} ({mode}) on {len(seqs)} videos, {cfg.iterations} iterations")
        models[mode], hist = train_model(name, mode, seqs, ctx.graph, cfg, ctx.size, len(ctx.graph.nodes_of_type("object")),
                                         recipe=recipe_of(ctx), validation=str(ctx.options.get("validation", "videos")))
        ctx.train_log.extend({"mode": mode, **r} for r in hist)
        if "best_val_f1" in hist[-1]:
            ctx.log(f"fold {ctx.fold}: {name} ({mode}) kept iteration {hist[-1]['best_iteration']}: validation macro F1 "
                    f"{100 * hist[-1]['best_val_f1']:.1f}, loss {hist[-1]['best_val_loss']:.3f}")
    return LabelPredictor(models, ctx.graph, name)


def load_predictor(name: str, ctx: FitContext, checkpoint: str) -> LabelPredictor:
    """A model of ``srnn train --task cad120`` (a checkpoint file or its run folder), for its own task."""
    path = checkpoint_file(checkpoint)
    ck = load_checkpoint(path)
    extra = ck.get("extra") or {}
    if extra.get("task") != "cad120" or "mode" not in extra:
        raise ValueError(f"{path}: not a checkpoint of `srnn train --task cad120`")
    if extra.get("model") != name:
        raise ValueError(f"{path}: holds a {extra.get('model')!r} model, not {name!r}")
    slots = len(ctx.graph.nodes_of_type("object"))
    if int(extra.get("max_objects", slots)) != slots:
        raise ValueError(f"{path}: trained with --max-objects {extra['max_objects']}, evaluated with {slots}")
    # its recipe as trained; a field an older checkpoint lacks has Recipe's default, which it was trained with
    recipe = Recipe(**{k: v for k, v in (extra.get("recipe") or {}).items() if k in RECIPE_FIELDS})
    model = _recipe_model(name, ctx.graph, extra["size"], recipe)
    model.load_state_dict(ck["model"])
    return LabelPredictor({extra["mode"]: model.to(resolve_device(ctx.device)).eval()}, ctx.graph, name)


# ---------------------------------------------------------------------------------------------------- tables
def _cell(score: Mapping[str, float] | None) -> str:
    """An :func:`average_folds` entry ``{"mean", "std"}`` as 'mean±std' in %."""
    return "-" if score is None else f"{100 * score['mean']:5.1f}±{100 * score['std']:4.1f}"


def _row_title(request: Any) -> str:
    title = TITLES.get(request.name, request.name)
    return f"{title} ({'ours' if request.checkpoint is None else Path(request.checkpoint).name})"


def format_table(rows: Sequence[tuple[Any, Mapping[str, Any]]], way: str) -> str:
    """Table 2: the published rows and ours (``rows``: (request, {column: average_folds entry})), mean±std over
    folds of ``way`` (``f1_mean`` or ``f1_of_means``)."""
    head = f"{'method':<34} {'det. sub-act':>12} {'det. afford':>12} {'ant. sub-act':>12} {'ant. afford':>12}"
    lines = [head, "-" * len(head)]
    lines.append(f"{'Koppula et al. (published)':<34} " + " ".join(f"{x:>12.1f}" for x in PUBLISHED["Koppula et al."]))
    shown: set[str] = set()
    for request, mean in rows:
        pub = _PUBLISHED_OF.get(request.name)
        if pub and pub not in shown:
            shown.add(pub)
            lines.append(f"{TITLES[request.name] + ' (published)':<34} " + " ".join(f"{x:>12.1f}" for x in PUBLISHED[pub]))
        lines.append(f"{_row_title(request):<34} " + " ".join(
            f"{_cell(mean[c][way] if c in mean else None):>12}" for c in COLUMNS))
    return "\n".join(lines)


def format_folds(rows: Sequence[tuple[Any, Sequence[Mapping[str, Any]]]], way: str) -> str:
    lines = [f"{'method':<22} {'fold':<8} {'det. sub-act':>12} {'det. afford':>12} {'ant. sub-act':>12} {'ant. afford':>12}"]
    for request, folds in rows:
        for f in folds:
            lines.append(f"{request.label:<22} {f['subject']:<8} " + " ".join(
                f"{100 * f[c][way]:>12.1f}" if c in f else f"{'-':>12}" for c in COLUMNS))
    return "\n".join(lines)
