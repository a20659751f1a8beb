"""The generic Trainer: loss falls, clipping, schedules, checkpoints and resume, torchrun data parallel."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from srnn_envs.batches import stack_sequences
from srnn_envs.synthetic import generate_coupled_sequences, synthetic_graph
from srnn_models.srnn import SRNNConfig, StructuralRNN, to_batch
from srnn_models.sizes import srnn_config
from srnn_models.train import (
    PAPER_NOISE_SCHEDULE, TrainConfig, Trainer, load_checkpoint, masked_loss, resolve_device, checkpoint_file,
)

GRAPH = synthetic_graph(2)
POOL = generate_coupled_sequences(GRAPH, 24, 12, seed=3)


def sample(rng: np.random.Generator, noise: float):
    idx = rng.choice(len(POOL), size=6, replace=False)
    b = stack_sequences([POOL[i] for i in idx])
    if noise:
        b["nodes"] = {k: v + rng.normal(0, noise, v.shape).astype(np.float32) for k, v in b["nodes"].items()}
    return b


def model(seed: int = 0) -> StructuralRNN:
    torch.manual_seed(seed)
    return StructuralRNN.from_stgraph(GRAPH, srnn_config("graph", "tiny"))


def test_loss_falls():
    cfg = TrainConfig(iterations=60, optimizer="adam", lr=1e-2, progress=False)
    hist = Trainer(model(), cfg, sample).fit()
    first = np.mean([r["train_loss"] for r in hist[:5]])
    last = np.mean([r["train_loss"] for r in hist[-5:]])
    assert last < 0.5 * first


def test_clipping_bounds_the_update():
    m = model()
    cfg = TrainConfig(iterations=1, optimizer="sgd", lr=1.0, momentum=0.0, clip_value=1e-3, clip_norm=0.0, progress=False)
    before = [p.detach().clone() for p in m.parameters()]
    Trainer(m, cfg, sample).fit()
    step = max(float((p.detach() - b).abs().max()) for p, b in zip(m.parameters(), before))
    assert 0 < step <= 1e-3 + 1e-6  # float32 rounding of p + step - p
    m2 = model()
    cfg2 = TrainConfig(iterations=1, optimizer="sgd", lr=1.0, momentum=0.0, clip_value=0.0, clip_norm=1e-2, progress=False)
    before = torch.cat([p.detach().flatten().clone() for p in m2.parameters()])
    Trainer(m2, cfg2, sample).fit()
    after = torch.cat([p.detach().flatten() for p in m2.parameters()])
    assert float((after - before).norm()) == pytest.approx(1e-2, rel=1e-3)


def test_noise_schedule_and_lr_decay_at():
    cfg = TrainConfig(iterations=1, noise_schedule=PAPER_NOISE_SCHEDULE)
    assert [cfg.noise_at(i) for i in (1, 249, 250, 999, 1000, 3300, 9999)] == [0.0, 0.0, 0.01, 0.05, 0.1, 0.7, 0.7]
    seen = []

    def recording(rng, noise):
        seen.append(noise)
        return sample(rng, noise)

    cfg = TrainConfig(iterations=6, decay_at=(3, 5), lr=1.0, lr_decay=0.5, noise_schedule=((2, 0.1), (4, 0.3)), progress=False)
    hist = Trainer(model(), cfg, recording).fit()
    assert seen == [0.0, 0.1, 0.1, 0.3, 0.3, 0.3]
    assert [r["lr"] for r in hist] == [1.0, 1.0, 0.5, 0.5, 0.25, 0.25]


def test_plateau_decay():
    vals = iter([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    cfg = TrainConfig(iterations=6, lr=1e-3, plateau_patience=2, validate_every=1, lr_decay=0.1, progress=False)
    hist = Trainer(model(), cfg, sample, validate=lambda m: next(vals)).fit()
    lrs = [r["lr"] for r in hist]
    # best at the first validation; two bad ones (it 2, 3) -> decay after it 3, two more -> after it 5
    assert lrs == pytest.approx([1e-3, 1e-3, 1e-3, 1e-4, 1e-4, 1e-5])
    assert [r["val_loss"] for r in hist] == [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]


def test_bptt_windows_carry_state():
    # with state carried across windows, a 2-window TBPTT forward equals the full forward
    m = model()
    b = to_batch(sample(np.random.default_rng(0), 0.0))
    full, _ = m(b)
    calls = []
    inner = masked_loss(GRAPH)

    def loss_fn(mod, batch, state):
        calls.append(state is None)
        out, st = mod(batch, state)
        k = len(calls) - 1
        torch.testing.assert_close(out["leaf"], full["leaf"][k * 5 : k * 5 + 5].detach(), rtol=1e-5, atol=1e-5)
        return inner(mod, batch, state)

    t = Trainer(m, TrainConfig(iterations=1, bptt=5, progress=False), lambda r, n: b, loss_fn=loss_fn)
    t.train_step(b)
    assert calls == [True, False, False]  # 12 steps -> windows of 5, 5, 2


def test_checkpoint_resume_equals_uninterrupted(tmp_path: Path):
    cfg = dict(iterations=8, optimizer="sgd", lr=1e-2, progress=False, noise_schedule=((3, 0.05),))
    ref = model()
    Trainer(ref, TrainConfig(**cfg), sample).fit()

    m = model()
    part = Trainer(m, TrainConfig(**{**cfg, "iterations": 5}, out_dir=str(tmp_path), checkpoint_every=5), sample)
    part.fit()
    ck = load_checkpoint(tmp_path / "checkpoint.pt")
    assert ck["iteration"] == 5 and "model" in ck and ck["train_config"]["iterations"] == 5
    assert not list(tmp_path.glob(".checkpoint.pt.tmp*"))  # atomic write leaves no temporary
    resumed_model = model(seed=99)  # other init: everything must come from the checkpoint
    resumed = Trainer(resumed_model, TrainConfig(**cfg, out_dir=str(tmp_path), resume=True), sample)
    assert resumed.iteration == 5
    resumed.fit()
    for a, b in zip(ref.parameters(), resumed_model.parameters()):
        torch.testing.assert_close(a, b)
    rows = [json.loads(ln) for ln in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert [r["iteration"] for r in rows] == list(range(1, 9))
    assert {"train_loss", "lr", "noise_std", "grad_norm"} <= set(rows[0])


def test_resume_drops_log_lines_after_the_checkpoint(tmp_path: Path):
    t = Trainer(model(), TrainConfig(iterations=4, checkpoint_every=2, out_dir=str(tmp_path), progress=False), sample)
    t.fit()
    # simulate a crash after iteration 3: checkpoint from 2, log up to 3
    t.iteration = 2
    t.save()
    lines = (tmp_path / "metrics.jsonl").read_text().splitlines()[:3]
    (tmp_path / "metrics.jsonl").write_text("\n".join(lines) + "\n")
    r = Trainer(model(), TrainConfig(iterations=4, out_dir=str(tmp_path), resume=True, progress=False), sample)
    assert [h["iteration"] for h in r.history] == [1, 2]


def test_bad_config_and_checkpoint(tmp_path: Path):
    with pytest.raises(ValueError, match="unknown key"):
        TrainConfig.from_dict({"iterations": 3, "learning_rate": 1})
    with pytest.raises(ValueError, match="optimizer"):
        TrainConfig(optimizer="rmsprop")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="bad.pt"):
        load_checkpoint(bad)
    with pytest.raises(FileNotFoundError, match="missing.pt"):
        load_checkpoint(tmp_path / "missing.pt")


def test_best_weights_are_kept_beside_the_last_state(tmp_path: Path):
    # a validation score that is best at iteration 4 and worse afterwards: best.pt holds iteration 4's weights
    scores = iter([3.0, 1.0, 2.0, 5.0])
    snapshots = {}

    def validate(m):
        snapshots[len(snapshots) + 1] = {k: v.clone() for k, v in m.state_dict().items()}
        return next(scores)

    m = model()
    t = Trainer(m, TrainConfig(iterations=8, validate_every=2, optimizer="adam", lr=1e-2, out_dir=str(tmp_path),
                               progress=False), sample, validate=validate, extra={"tag": "x"})
    t.fit()
    best = load_checkpoint(tmp_path / "best.pt")
    assert best["iteration"] == 4 and best["val_loss"] == 1.0 and best["extra"] == {"tag": "x"}
    for k, v in snapshots[2].items():
        torch.testing.assert_close(best["model"][k], v)
    last = load_checkpoint(tmp_path / "checkpoint.pt")
    assert last["iteration"] == 8 and last["best_iteration"] == 4
    assert not any(torch.equal(last["model"][k], best["model"][k]) for k in best["model"] if best["model"][k].numel() > 1)
    assert not list(tmp_path.glob(".best.pt.tmp*"))
    # restore_best puts the best weights back into the model
    assert t.restore_best()
    for k, v in m.state_dict().items():
        torch.testing.assert_close(v, snapshots[2][k])
    # a run folder means its best.pt; a file is used as given; a folder without best.pt falls back to checkpoint.pt
    assert checkpoint_file(tmp_path) == tmp_path / "best.pt"
    assert checkpoint_file(tmp_path / "checkpoint.pt") == tmp_path / "checkpoint.pt"
    (tmp_path / "best.pt").unlink()
    assert checkpoint_file(tmp_path) == tmp_path / "checkpoint.pt"


def test_best_weights_survive_resume(tmp_path: Path):
    scores = iter([1.0, 2.0, 3.0, 4.0])
    cfg = dict(iterations=4, validate_every=2, out_dir=str(tmp_path), progress=False, checkpoint_every=2)
    Trainer(model(), TrainConfig(**cfg), sample, validate=lambda m: next(scores)).fit()
    r = Trainer(model(seed=5), TrainConfig(**{**cfg, "iterations": 8}, resume=True), sample, validate=lambda m: next(scores))
    r.fit()
    assert load_checkpoint(tmp_path / "best.pt")["iteration"] == 2  # the later, worse scores never replace it
    assert r.best_iteration == 2 and r.restore_best()
    for k, v in r.model.state_dict().items():
        torch.testing.assert_close(v, load_checkpoint(tmp_path / "best.pt")["model"][k])


def test_no_validation_means_no_best(tmp_path: Path):
    t = Trainer(model(), TrainConfig(iterations=2, out_dir=str(tmp_path), progress=False), sample)
    t.fit()
    assert not (tmp_path / "best.pt").exists() and not t.restore_best()


def test_device_rule():
    assert resolve_device("cpu") == torch.device("cpu")
    assert resolve_device("auto") == torch.device("cuda" if torch.cuda.is_available() else "cpu")
    with pytest.raises(ValueError, match="expected auto, cpu or cuda"):
        resolve_device("tpu")
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match="CUDA is not available"):
            resolve_device("cuda")
        with pytest.raises(ValueError, match="CUDA is not available"):
            Trainer(model(), TrainConfig(iterations=1, device="cuda", progress=False), sample)


def test_amp_is_refused_before_training_where_bf16_cannot_run(monkeypatch):
    import srnn_models.devices as train_mod

    monkeypatch.setitem(train_mod._BF16_PROBES, "cpu", "could not create a primitive descriptor")
    with pytest.raises(ValueError, match=r"--amp: bf16 autocast cannot run here \(this CPU has no bf16"):
        Trainer(model(), TrainConfig(iterations=1, amp=True, device="cpu", progress=False), sample)


def test_amp_trains_where_bf16_runs():
    from srnn_models.train import bf16_autocast_problem

    problem = bf16_autocast_problem(torch.device("cpu"))
    if problem is not None:
        pytest.skip(f"this CPU cannot run bf16 recurrent layers ({problem})")
    # bf16 autocast on CPU: training runs, parameters stay float32, the loss falls
    m = model()
    hist = Trainer(m, TrainConfig(iterations=40, optimizer="adam", lr=1e-2, amp=True, device="cpu", progress=False), sample).fit()
    assert all(p.dtype == torch.float32 for p in m.parameters())
    assert np.mean([r["train_loss"] for r in hist[-5:]]) < np.mean([r["train_loss"] for r in hist[:5]])


def test_torchrun_replicas_stay_equal(tmp_path: Path):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2",
           str(Path(__file__).with_name("ddp_worker.py")), str(tmp_path)]
    res = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=240)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-4000:]
    r0, r1 = np.load(tmp_path / "rank0.npz"), np.load(tmp_path / "rank1.npz")
    np.testing.assert_array_equal(r0["params"], r1["params"])  # replicas equal after training
    assert not np.array_equal(r0["first"], r1["first"])  # but each rank saw its own data
