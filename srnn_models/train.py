"""The generic trainer: losses from the output spec, clipping, noise curriculum, LR decay, checkpoints, logs,
torchrun data parallel.

The recipe follows the S-RNN paper's supplementary material: SGD with momentum, step size decayed by a factor on
plateau or at given iterations, the gradient clipped element-wise and in L2 norm, truncated back-propagation
through time, and a Gaussian noise curriculum on the inputs. Everything is in :class:`TrainConfig`.

Data comes from ``sample_batch(rng, noise_std)``: it returns a batch in the house batch layout, numpy or torch,
time-major, as :func:`srnn_envs.batches.batch_sequences` builds it (the layout is documented there): ``nodes`` /
``edges`` (T, B, N, F), ``node_mask`` / ``edge_mask`` (B, N), ``targets`` and, optionally, ``time_mask`` (T, B)
marking the valid steps of padded sequences. Classification targets below 0 are ignored. The other (T, B) entries
named in :data:`TIME_MAJOR_PARTS` (Brain4Cars' ``step_weight``) are cut with each truncated-BPTT window like the
features; any other top-level entry reaches the loss function as it is.

Best weights: with validation, the trainer keeps the weights of the best validation score (lower is better): in
memory (:meth:`Trainer.restore_best` loads them back into the model) and, with an ``out_dir``, in ``OUT/best.pt``
beside ``OUT/checkpoint.pt`` (the resumable last state), both written atomically. ``best.pt`` holds ``model`` (the
weights), ``iteration``, ``val_loss`` and ``extra``, so a loader reads it like a checkpoint; :func:`checkpoint_file`
is the one rule for "a run folder or a file" (a folder means its ``best.pt``, else its ``checkpoint.pt``).

Device: ``TrainConfig.device`` is ``auto`` (CUDA when available), ``cpu`` or ``cuda[:i]`` (:func:`resolve_device`;
asking for CUDA without it is a ValueError). ``TrainConfig.amp`` runs the forward pass under bf16 autocast (CUDA
or CPU; bf16 keeps fp32's exponent range, so no loss scaling is needed); the parameters, the optimiser state and
the loss stay float32.

Data parallel: started under ``torchrun --nproc_per_node=N``, every process builds the same model, parameters are
broadcast from rank 0, each rank samples its own batches (seed + rank) and gradients are averaged with an
all-reduce (gloo on CPU) before the optimiser step, so replicas stay equal. Only rank 0 logs and checkpoints.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np
import torch
from torch import Tensor, nn

from srnn_envs.stgraph import STGraph

from .checkpoints import (  # re-exported: the trainer's own names for them
    BEST, CHECKPOINT, TornLogWarning, atomic_save, checkpoint_file, load_checkpoint, read_metrics_log,
)
from .devices import bf16_autocast_problem, check_amp, resolve_device  # noqa: F401 (re-exported)
from .outputs import atomic_write, write_failure
from .srnn import to_batch

__all__ = [
    "TrainConfig", "Trainer", "masked_loss", "PAPER_NOISE_SCHEDULE", "atomic_save", "checkpoint_file", "load_checkpoint",
    "read_metrics_log", "TornLogWarning", "TrainingStopped", "resolve_device", "BEST", "CHECKPOINT", "check_amp", "bf16_autocast_problem",
]


#: the TrainConfig fields a resumed run may change: where and how it runs, not what it learns
RESUME_FREE = frozenset({"out_dir", "resume", "progress", "max_seconds", "device", "checkpoint_every"})

#: the paper's Gaussian noise curriculum for motion: (iteration, std) -- std applies from that iteration on
PAPER_NOISE_SCHEDULE: tuple[tuple[int, float], ...] = (
    (250, 0.01), (500, 0.05), (1000, 0.1), (1300, 0.2), (2000, 0.3), (2500, 0.5), (3300, 0.7),
)

LossFn = Callable[[nn.Module, Mapping[str, Any], Any], tuple[Tensor, dict[str, float], Any]]


class TrainingStopped(KeyboardInterrupt):
    """SIGINT or SIGTERM stopped :meth:`Trainer.fit` at the end of an iteration, after the checkpoint was written
    (``checkpoint``; None without an ``out_dir``). ``status`` is the shell's exit status for it (130, 143)."""

    def __init__(self, signum: int, iteration: int, checkpoint: Path | None) -> None:
        import signal as _signal

        self.signum, self.iteration, self.checkpoint = signum, iteration, checkpoint
        self.status = 128 + int(signum)
        self.name = _signal.Signals(signum).name
        super().__init__(f"{self.name} at iteration {iteration}")


def _catch_stop_signals(stop: list[int]) -> dict[int, Any] | None:
    """While a fit runs, SIGINT and SIGTERM ask it to stop at the end of the iteration (a second SIGINT stops at
    once); returns the handlers to put back (None off the main thread, where signals cannot be caught)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return None

    def ask(signum: int, frame: Any) -> None:
        if stop and signum == signal.SIGINT:
            raise KeyboardInterrupt
        stop.append(signum)

    previous = {}
    for s in (signal.SIGINT, signal.SIGTERM):
        previous[s] = signal.getsignal(s)
        signal.signal(s, ask)
    return previous


def _restore_signals(previous: dict[int, Any] | None) -> None:
    import signal

    for s, handler in (previous or {}).items():
        signal.signal(s, handler)
    if previous:
        previous.clear()


@dataclass(frozen=True)
class TrainConfig:
    """Training hyper-parameters. Unknown keys are rejected by :meth:`from_dict`."""

    iterations: int = 1000
    """number of optimiser steps"""
    batch_size: int = 100
    """sequences per batch (the sampler reads it from the trainer)"""
    optimizer: str = "sgd"
    """sgd (with momentum) or adam"""
    lr: float = 1e-3
    """initial step size"""
    momentum: float = 0.9
    """SGD momentum"""
    weight_decay: float = 0.0
    clip_norm: float = 25.0
    """gradient L2-norm clip (0 disables)"""
    clip_value: float = 5.0
    """element-wise gradient clip to [-v, v] (0 disables)"""
    lr_decay: float = 0.1
    """factor applied at decay_at iterations and on plateau"""
    decay_at: tuple[int, ...] = ()
    """iterations at which the step size is multiplied by lr_decay"""
    plateau_patience: int = 0
    """validations without improvement before a decay (0 disables)"""
    noise_schedule: tuple[tuple[int, float], ...] = ()
    """(iteration, std) pairs: input noise std from that iteration on"""
    bptt: int = 100
    """truncated BPTT window in steps (0: whole sequence)"""
    validate_every: int = 0
    """iterations between validations (0: never)"""
    checkpoint_every: int = 0
    """iterations between checkpoints (0: only at the end); needs out_dir"""
    out_dir: str | None = None
    """where metrics.jsonl and checkpoint.pt go"""
    seed: int = 0
    progress: bool = True
    """show a progress bar"""
    resume: bool = False
    """continue from out_dir/checkpoint.pt when it exists"""
    max_seconds: float = 0.0
    """stop after this wall time (0: no limit)"""
    device: str = "cpu"
    """auto (CUDA when available), cpu or cuda[:i]; see :func:`resolve_device`"""
    amp: bool = False
    """forward pass under bf16 autocast (mixed precision); parameters and optimiser stay float32"""

    def __post_init__(self) -> None:
        if self.iterations < 1:
            raise ValueError(f"TrainConfig.iterations must be >= 1, got {self.iterations}")
        if self.optimizer not in ("sgd", "adam"):
            raise ValueError(f"TrainConfig.optimizer must be 'sgd' or 'adam', got {self.optimizer!r}")
        if self.lr <= 0:
            raise ValueError(f"TrainConfig.lr must be > 0, got {self.lr}")
        if self.bptt < 0:
            raise ValueError(f"TrainConfig.bptt must be >= 0, got {self.bptt}")
        its = [i for i, _ in self.noise_schedule]
        if its != sorted(its):
            raise ValueError(f"TrainConfig.noise_schedule iterations must increase, got {its}")

    def noise_at(self, iteration: int) -> float:
        std = 0.0
        for it, s in self.noise_schedule:
            if iteration >= it:
                std = s
        return std

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["decay_at"] = list(self.decay_at)
        d["noise_schedule"] = [list(p) for p in self.noise_schedule]
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "TrainConfig":
        names = {f.name for f in fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"TrainConfig: unknown key(s) {sorted(unknown)}; known keys {sorted(names)}")
        kw = dict(d)
        if "decay_at" in kw:
            kw["decay_at"] = tuple(int(x) for x in kw["decay_at"])
        if "noise_schedule" in kw:
            kw["noise_schedule"] = tuple((int(a), float(b)) for a, b in kw["noise_schedule"])
        return cls(**kw)


def masked_loss(graph: STGraph) -> LossFn:
    """The default loss from the graph's output spec.

    Regression node types: squared error summed over features, averaged over valid (t, b, node) entries.
    Classification node types: cross-entropy averaged over valid entries (targets < 0 ignored). Valid = node mask
    and, when the batch has one, ``time_mask``. The total is the sum over node types.
    """

    def loss_fn(model: nn.Module, batch: Mapping[str, Any], state: Any) -> tuple[Tensor, dict[str, float], Any]:
        outputs, state = model(batch, state)
        total = torch.zeros((), device=next(iter(outputs.values())).device)
        metrics: dict[str, float] = {}
        for t in graph.node_types:
            if not t.output_size or t.name not in outputs:
                continue
            out = outputs[t.name]  # [T, B, N, out]
            y = batch["targets"][t.name]
            valid = batch["node_mask"][t.name].bool()[None].expand(out.shape[:3])  # [T, B, N]
            if "time_mask" in batch:
                valid = valid & batch["time_mask"].bool()[:, :, None]
            if t.is_classification:
                valid = valid & (y >= 0)
                ce = nn.functional.cross_entropy(out.reshape(-1, t.classes), y.clamp_min(0).reshape(-1).long(), reduction="none")
                per = ce.reshape(valid.shape)
            else:
                per = ((out - y) ** 2).sum(-1)
            n = valid.sum().clamp_min(1)
            lt = (per * valid).sum() / n
            metrics[f"loss:{t.name}"] = float(lt.detach())
            total = total + lt
        return total, metrics, state

    return loss_fn


#: batch parts that are plain (T, B) arrays rather than per-type dicts: cut with the BPTT window like the features
TIME_MAJOR_PARTS = ("time_mask", "step_weight")


def _time_slice(batch: Mapping[str, Any], a: int, b: int) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for part, d in batch.items():
        if part in ("node_mask", "edge_mask"):
            out[part] = d
        elif part in TIME_MAJOR_PARTS:
            out[part] = d[a:b]
        elif isinstance(d, Mapping):
            out[part] = {k: v[a:b] for k, v in d.items()}
        else:
            out[part] = d
    return out


def _detach(state: Any) -> Any:
    if state is None:
        return None
    if isinstance(state, Tensor):
        return state.detach()
    if isinstance(state, dict):
        return {k: _detach(v) for k, v in state.items()}
    if isinstance(state, (list, tuple)):
        return type(state)(_detach(s) for s in state)
    return state


class Trainer:
    """Train ``model`` on batches from ``sample_batch``.

    Args:
        model: a module with ``forward(batch, state) -> (outputs, state)`` (StructuralRNN or a baseline).
        config: the :class:`TrainConfig`.
        sample_batch: ``(rng, noise_std) -> batch`` (numpy or torch data-shape dict with targets).
        loss_fn: ``(model, batch, state) -> (loss, metrics, state)``; default :func:`masked_loss` of
            ``model.graph``.
        validate: ``(model) -> float``, lower is better; logged as ``val_loss`` and used for plateau decay.
        extra: anything to store in checkpoints beside the weights (model config, normalisation stats, graph).
    """

    def __init__(
        self,
        model: nn.Module,
        config: TrainConfig,
        sample_batch: Callable[[np.random.Generator, float], Mapping[str, Any]],
        loss_fn: LossFn | None = None,
        validate: Callable[[nn.Module], float] | None = None,
        extra: Mapping[str, Any] | None = None,
    ) -> None:
        self.model = model
        self.config = config
        self.sample_batch = sample_batch
        if loss_fn is None:
            graph = getattr(model, "graph", None)
            if graph is None:
                raise ValueError("Trainer: the model has no .graph; pass a loss_fn")
            loss_fn = masked_loss(graph)
        self.loss_fn = loss_fn
        self.validate = validate
        self.extra = dict(extra or {})
        self.device = resolve_device(config.device)
        if config.amp:
            check_amp(self.device)
        self.model.to(self.device)
        # data parallel under torchrun
        self.world_size = int(os.environ.get("WORLD_SIZE", "1"))
        self.rank = int(os.environ.get("RANK", "0"))
        if self.world_size > 1:
            import torch.distributed as dist

            if not dist.is_initialized():
                dist.init_process_group("gloo")
            for p in self.model.parameters():
                dist.broadcast(p.data, src=0)
        params = [p for p in model.parameters() if p.requires_grad]
        if config.optimizer == "sgd":
            self.optimizer: torch.optim.Optimizer = torch.optim.SGD(
                params, lr=config.lr, momentum=config.momentum, weight_decay=config.weight_decay
            )
        else:
            self.optimizer = torch.optim.Adam(params, lr=config.lr, weight_decay=config.weight_decay)
        self.rng = np.random.default_rng([config.seed, self.rank])
        self.iteration = 0  # iterations completed
        self.best = math.inf
        self.best_iteration = 0
        self.best_state: dict[str, Tensor] | None = None  # CPU copy of the best validation weights
        self.bad_validations = 0
        self.history: list[dict[str, Any]] = []
        #: seconds of the run before a resume (the last kept log row's elapsed_s): elapsed_s continues from it
        self.elapsed_offset = 0.0
        self.out_dir = Path(config.out_dir) if config.out_dir else None
        if config.resume:
            if self.out_dir is None:
                raise ValueError("TrainConfig.resume needs out_dir")
            if (self.out_dir / CHECKPOINT).exists():
                self._restore(self.out_dir / CHECKPOINT)
        elif self.is_main and self.out_dir is not None and (self.out_dir / CHECKPOINT).exists():
            raise ValueError(f"{self.out_dir / CHECKPOINT} exists: pass --resume to continue that run, or choose "
                             "another --out")

    # ------------------------------------------------------------------ checkpoints
    @property
    def is_main(self) -> bool:
        return self.rank == 0

    @property
    def lr(self) -> float:
        return float(self.optimizer.param_groups[0]["lr"])

    def state_dict(self) -> dict[str, Any]:
        return {
            "model": self.model.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "iteration": self.iteration,
            "rng": self.rng.bit_generator.state,
            "torch_rng": torch.get_rng_state(),
            "best": self.best,
            "best_iteration": self.best_iteration,
            "bad_validations": self.bad_validations,
            "train_config": self.config.to_dict(),
            "extra": self.extra,
        }

    def save(self, path: str | os.PathLike | None = None) -> Path:
        if path is None:
            if self.out_dir is None:
                raise ValueError("Trainer.save: no path and no out_dir")
            path = self.out_dir / CHECKPOINT
        atomic_save(self.state_dict(), path)
        return Path(path)

    def _check_resumed_config(self, path: Path, ck: Mapping[str, Any]) -> None:
        """A resumed run continues the recipe it was started with: a field that differs from the checkpoint's is
        refused naming both values, except ``iterations`` (applied, with a warning, when it is not below the
        iterations done) and the fields of where and how it runs (:data:`RESUME_FREE`)."""
        import warnings

        if not isinstance(ck.get("train_config"), Mapping):
            return  # a checkpoint from before the recipe was saved
        try:
            then = TrainConfig.from_dict(ck["train_config"])
        except (TypeError, ValueError):
            return
        now, done = self.config, int(ck.get("iteration", 0))
        if now.iterations < done:
            raise ValueError(f"--resume: {path} has done {done} iterations already; --iterations {now.iterations} is "
                             f"below that (give {done} or more)")
        differ = [f.name for f in fields(TrainConfig) if f.name not in RESUME_FREE | {"iterations"}
                  and getattr(now, f.name) != getattr(then, f.name)]
        if differ:
            what = ", ".join(f"{k} {getattr(then, k)!r} -> {getattr(now, k)!r}" for k in differ)
            raise ValueError(f"--resume: {path} was trained with another recipe ({what}); a resumed run keeps its "
                             "own (its optimiser state holds it): drop those options, or start a new --out")
        if now.iterations != then.iterations:
            warnings.warn(f"--resume: iterations changed from {then.iterations} to {now.iterations} "
                          f"({done} done)", stacklevel=3)

    def _restore(self, path: Path) -> None:
        ck = load_checkpoint(path)
        self._check_resumed_config(path, ck)
        self.model.load_state_dict(ck["model"])
        self.optimizer.load_state_dict(ck["optimizer"])
        self.best_iteration = int(ck.get("best_iteration", 0))
        if (path.parent / BEST).exists():
            self.best_state = load_checkpoint(path.parent / BEST)["model"]
        self.iteration = int(ck["iteration"])
        self.rng.bit_generator.state = ck["rng"]
        torch.set_rng_state(ck["torch_rng"])
        self.best = float(ck["best"])
        self.bad_validations = int(ck["bad_validations"])
        log = path.parent / "metrics.jsonl"
        if log.exists():
            # drop log lines written after the checkpoint, so the log and the weights agree
            rows = [r for r in read_metrics_log(log) if r["iteration"] <= self.iteration]
            atomic_write(log, lambda tmp: tmp.write_text("".join(json.dumps(r) + "\n" for r in rows)), "the metrics log")
            self.history = rows
            self.elapsed_offset = float(rows[-1].get("elapsed_s", 0.0)) if rows else 0.0

    # ------------------------------------------------------------------ one step
    def _to_device(self, batch: Mapping[str, Any]) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for part, d in batch.items():
            if part == "time_mask":
                out[part] = torch.as_tensor(np.asarray(d) if not isinstance(d, Tensor) else d).bool().to(self.device)
            elif isinstance(d, Mapping):
                out[part] = to_batch({part: d}, self.device)[part]
            else:
                out[part] = d
        return out

    def train_step(self, batch: Mapping[str, Any]) -> dict[str, float]:
        """One optimiser step on ``batch``, with truncated BPTT over windows of ``bptt`` steps."""
        cfg = self.config
        self.model.train()
        batch = self._to_device(batch)
        T = next(iter(batch["nodes"].values())).shape[0]
        window = cfg.bptt if cfg.bptt and cfg.bptt < T else T
        chunks = list(range(0, T, window))
        self.optimizer.zero_grad(set_to_none=True)
        state = None
        total = 0.0
        metrics: dict[str, float] = {}
        for a in chunks:
            with torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=cfg.amp):
                loss, m, state = self.loss_fn(self.model, _time_slice(batch, a, min(a + window, T)), state)
            loss = loss.float()
            (loss / len(chunks)).backward()
            state = _detach(state)
            total += float(loss.detach()) / len(chunks)
            for k, v in m.items():
                metrics[k] = metrics.get(k, 0.0) + v / len(chunks)
        params = [p for p in self.model.parameters() if p.grad is not None]
        if self.world_size > 1:
            import torch.distributed as dist

            for p in params:
                dist.all_reduce(p.grad, op=dist.ReduceOp.SUM)
                p.grad /= self.world_size
        if cfg.clip_value:
            torch.nn.utils.clip_grad_value_(params, cfg.clip_value)
        grad_norm = torch.nn.utils.clip_grad_norm_(params, cfg.clip_norm if cfg.clip_norm else float("inf"))
        self.optimizer.step()
        metrics["grad_norm"] = float(grad_norm)
        metrics["train_loss"] = total
        return metrics

    def _keep_best(self, val: float) -> None:
        """A new best validation score: keep a CPU copy of the weights (and write ``OUT/best.pt``)."""
        self.best, self.best_iteration = val, self.iteration
        self.best_state = {k: v.detach().to("cpu", copy=True) for k, v in self.model.state_dict().items()}
        if self.is_main and self.out_dir is not None:
            atomic_save({"model": self.best_state, "iteration": self.iteration, "val_loss": val,
                         "train_config": self.config.to_dict(), "extra": self.extra}, self.out_dir / BEST)

    def restore_best(self) -> bool:
        """Load the best validation weights into the model (early stopping); False when there are none (no
        validation ran), and the model keeps its last weights."""
        if self.best_state is None:
            return False
        self.model.load_state_dict(self.best_state)
        return True

    def _decay(self) -> None:
        for g in self.optimizer.param_groups:
            g["lr"] *= self.config.lr_decay

    # ------------------------------------------------------------------ loop
    def fit(self) -> list[dict[str, Any]]:
        from tqdm.auto import tqdm

        cfg = self.config
        log = None
        log_path = None if self.out_dir is None else self.out_dir / "metrics.jsonl"
        if self.is_main and log_path is not None:
            try:
                self.out_dir.mkdir(parents=True, exist_ok=True)
                log = open(log_path, "a", encoding="utf-8")
            except OSError as err:
                raise write_failure(log_path, "the metrics log", err) from None
        start = time.perf_counter()
        bar = tqdm(
            total=cfg.iterations, initial=self.iteration, disable=not (cfg.progress and self.is_main),
            desc="train", unit="it", dynamic_ncols=True,
        )
        stop: list[int] = []  # the signal that asked the run to stop (SIGINT, SIGTERM), at an iteration's end
        previous = _catch_stop_signals(stop)
        try:
            while self.iteration < cfg.iterations and not stop:
                it = self.iteration + 1
                if it in cfg.decay_at:
                    self._decay()
                noise = cfg.noise_at(it)
                batch = self.sample_batch(self.rng, noise)
                row: dict[str, Any] = {"iteration": it, "lr": self.lr, "noise_std": noise}
                row.update(self.train_step(batch))
                self.iteration = it
                if self.validate is not None and cfg.validate_every and it % cfg.validate_every == 0:
                    self.model.eval()
                    with torch.no_grad():
                        val = float(self.validate(self.model))
                    row["val_loss"] = val
                    if val < self.best - 1e-12:
                        self._keep_best(val)
                        self.bad_validations = 0
                    else:
                        self.bad_validations += 1
                        if cfg.plateau_patience and self.bad_validations >= cfg.plateau_patience:
                            self._decay()
                            self.bad_validations = 0
                row["elapsed_s"] = round(self.elapsed_offset + time.perf_counter() - start, 3)
                self.history.append(row)
                if log is not None:
                    try:
                        log.write(json.dumps(row) + "\n")
                        log.flush()
                    except OSError as err:
                        raise write_failure(log_path, "the metrics log", err) from None
                bar.update(1)
                bar.set_postfix(loss=f"{row['train_loss']:.4g}", lr=f"{self.lr:.2g}", noise=noise)
                if self.is_main and self.out_dir is not None and cfg.checkpoint_every and it % cfg.checkpoint_every == 0:
                    self.save()
                if cfg.max_seconds and time.perf_counter() - start > cfg.max_seconds:
                    break
        except BaseException:
            _restore_signals(previous)  # no save after a failed iteration
            raise
        finally:
            bar.close()
            if log is not None:
                try:
                    log.close()
                except OSError:
                    pass  # the write error above is the one to report
        try:  # the stop handlers stay through the save: a SIGTERM meanwhile waits for it
            if self.is_main and self.out_dir is not None:
                self.save()
        finally:
            _restore_signals(previous)
        if stop:
            raise TrainingStopped(stop[0], self.iteration,
                                  self.out_dir / CHECKPOINT if self.is_main and self.out_dir is not None else None)
        return self.history
