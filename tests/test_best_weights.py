"""One best-weights mechanism for every task: CAD-120 selects on a held-out part of the training fold's videos,
keeps the best validation weights in OUT/best.pt, and a run folder plays them."""

from __future__ import annotations

import json
from pathlib import Path

import torch

from srnn_models.cli import main


def test_cad120_model_selection_holds_out_training_videos(tmp_path: Path, capsys):
    from srnn_envs.activity.protocol import _hold_out
    from srnn_models.activity import VAL_FRACTION

    seqs = list(range(20))
    fit, val = _hold_out(seqs, VAL_FRACTION, 0)
    assert len(val) == 3 and sorted(fit + val) == seqs and not set(fit) & set(val)
    assert _hold_out(seqs, VAL_FRACTION, 0) == (fit, val) and _hold_out(seqs, 0.0, 0) == (seqs, [])
    run = tmp_path / "run"
    assert main(["train", "--task", "cad120", "--model", "srnn", "--size", "tiny", "--iterations", "20",
                 "--fold", "S3", "--out", str(run), "--no-progress"]) == 0
    capsys.readouterr()
    rows = [json.loads(ln) for ln in (run / "metrics.jsonl").read_text().splitlines()]
    vals = {r["iteration"]: r["val_loss"] for r in rows if "val_loss" in r}
    assert sorted(vals) == list(range(1, 21))
    best = torch.load(run / "best.pt", weights_only=False)
    assert best["val_loss"] == min(vals.values()) and best["iteration"] == min(vals, key=vals.get)
    assert best["extra"]["validation_videos"] >= 1
    # the run folder means best.pt: its scores equal those of the file named directly
    scores = []
    for ck in (run, run / "best.pt"):
        assert main(["evaluate", "--task", "cad120", "--predictor", f"srnn={ck}", "--folds", "S3", "--json",
                     "--no-progress", "--out", str(tmp_path / "evaluate")]) == 0
        scores.append(json.loads(capsys.readouterr().out.strip().splitlines()[-1])["results"][0]["metrics"]["mean"])
    assert scores[0] == scores[1]


def test_brain4cars_keeps_the_best_validation_weights(monkeypatch):
    """The Brain4Cars S-RNN trains through the Trainer's mechanism: the returned model holds the weights of the
    best validation NLL, not the last ones."""
    from srnn_models import train as train_module
    from srnn_models import maneuver as brain4cars

    seen = {}
    original = train_module.Trainer.restore_best

    def spy(self):
        seen["best_iteration"], seen["iterations"] = self.best_iteration, self.iteration
        seen["restored"] = original(self)
        seen["state"] = {k: v.clone() for k, v in self.model.state_dict().items()}
        seen["best"] = self.best_state
        return seen["restored"]

    monkeypatch.setattr(train_module.Trainer, "restore_best", spy)
    from srnn_envs.driving.env import load_source, make_env
    from srnn_models.registry import FitContext

    dataset = load_source(None, {"sequences": 60})
    kw = dict(dataset=dataset, data_root=None, fold=0, folds="stratified", k=5, seed=0, setting="all")
    ctx = FitContext(task="brain4cars", make_env=lambda split, **e: make_env(split=split, **{**kw, **e}),
                     size="tiny", iterations=20, seed=0, options={"augment": 0.8})
    pred = brain4cars.build_srnn(ctx)
    assert seen["restored"] and 1 <= seen["best_iteration"] <= 20
    for k, v in pred.model.state_dict().items():
        torch.testing.assert_close(v, seen["best"][k])
