"""`srnn data check / train / evaluate --task brain4cars`, the linear baseline and the predictor hook."""

from __future__ import annotations

import json

import numpy as np
import pytest

from srnn_models.cli import main


@pytest.fixture(autouse=True)
def _no_data_env(monkeypatch):
    monkeypatch.delenv("SRNN_BRAIN4CARS_ROOT", raising=False)


def _last_json(capsys):
    out = capsys.readouterr().out.strip().splitlines()
    return json.loads(out[-1]), "\n".join(out)


@pytest.mark.realdata
def test_data_check_on_real_data(real_data_root, capsys):
    root = real_data_root("SRNN_BRAIN4CARS_ROOT", "brain4cars")
    assert main(["data", "check", "--task", "brain4cars", "--data-root", str(root), "--json"]) == 0
    js, text = _last_json(capsys)
    assert list(js)[-1] == "class_counts"
    assert js["class_counts"] == {"end_action": 235, "lchange": 124, "rchange": 123, "lturn": 58, "rturn": 55}
    assert js["sequences"] == 595 and js["steps"]["min"] == js["steps"]["max"] == 7
    assert js["released_split"]["test"] == 99
    assert js["feature_ranges"]["face_8"][0] < -9 and "left_lane" in text


def test_data_check_synthetic_and_bad_root(tmp_path, capsys):
    assert main(["data", "check", "--task", "brain4cars", "--synthetic-sequences", "50", "--json"]) == 0
    js, _ = _last_json(capsys)
    assert sum(js["class_counts"].values()) == 50 and js["features"] == 13
    assert main(["data", "check", "--task", "brain4cars", "--data-root", str(tmp_path / "missing")]) == 2
    assert "no such folder" in capsys.readouterr().err


def test_tiny_evaluate_on_synthetic_default(tmp_path, capsys):
    argv = ["evaluate", "--task", "brain4cars", "--synthetic-sequences", "100", "--iterations", "30", "--size", "small",
            "--folds", "0", "--settings", "lane,all", "--predictor", "srnn", "--predictor", "srnn-noedge",
            "--predictor", "linear", "--no-progress", "--out", str(tmp_path), "--json"]
    assert main(argv) == 0
    js, text = _last_json(capsys)
    assert "S-RNN (published)" in text and "82.2" in text and "Lane change" in text
    results = {r["predictor"]: r["metrics"] for r in js["results"]}
    assert js["task"] == "brain4cars" and list(results) == ["srnn", "srnn-noedge", "linear"]
    for p in results.values():
        for s in ("lane", "all"):
            assert 0.0 <= p[s]["precision"] <= 1.0 and 0.0 <= p[s]["recall"] <= 1.0
            assert 0.2 <= p[s]["threshold"] <= 0.95
    # the linear baseline learns the synthetic signals
    assert results["linear"]["all"]["recall"] > 0.4
    assert (tmp_path / "threshold_sweep.png").stat().st_size > 1000
    full = json.loads((tmp_path / "results.json").read_text())
    assert len(full["per_fold"]["srnn/all"]) == 1 and len(full["per_fold"]["srnn/all"][0]["confusion"]) == 5
    for bad, message in (("nope", "unknown predictor 'nope'"), ("linear=x.pt", "'linear' takes no checkpoint")):
        with pytest.raises(SystemExit) as exit_:  # a bad --predictor is a usage error
            main(["evaluate", "--task", "brain4cars", "--predictor", bad, "--no-progress"])
        assert exit_.value.code == 2 and message in capsys.readouterr().err
    assert main(["evaluate", "--task", "brain4cars", "--folds", "7", "--no-progress"]) == 2
    assert "--folds [7]" in capsys.readouterr().err


def test_train_writes_checkpoint(tmp_path, capsys):
    argv = ["train", "--task", "brain4cars", "--synthetic-sequences", "60", "--iterations", "20", "--size", "small",
            "--no-progress", "--out", str(tmp_path), "--json"]
    assert main(argv) == 0
    js, _ = _last_json(capsys)
    assert js["model"] == "srnn" and 0.2 <= js["threshold"] <= 0.95
    import torch

    ck = torch.load(tmp_path / "checkpoint.pt", weights_only=False)
    assert ck["model_config"]["node_layers"] == ["rnn:16"] and "driver" in ck["graph"]["node_types"]
    assert len((tmp_path / "metrics.jsonl").read_text().splitlines()) == 20
    # the checkpoint plays the test folds of `srnn evaluate` as it is (no training)
    argv = ["evaluate", "--task", "brain4cars", "--synthetic-sequences", "60", "--folds", "0", "--settings", "all",
            "--predictor", f"srnn={tmp_path}", "--no-progress", "--json"]
    assert main(argv) == 0
    js, _ = _last_json(capsys)
    (r,) = js["results"]
    assert r["predictor"] == f"srnn={tmp_path}" and 0.0 <= r["metrics"]["all"]["precision"] <= 1.0
    assert main(argv[:-4] + ["--predictor", f"srnn-noedge={tmp_path}", "--no-progress"]) == 2
    assert "not a 'srnn-noedge'" in capsys.readouterr().err


def test_linear_classifier_and_predictor():
    from srnn_envs.driving.env import make_env
    from srnn_models.linear import LinearClassifier, LinearPredictor, window_features
    from srnn_models.maneuver import collect_probabilities

    np.testing.assert_array_equal(window_features(np.array([[1.0], [2.0], [3.0]]), 2), [[0, 1], [1, 2], [2, 3]])
    env = make_env(synthetic={"sequences": 80}, split="train")
    bank = env.unwrapped.task.bank
    model = LinearClassifier(env.unwrapped.stgraph, "driver", window=3)
    assert model.input_types == ("inside", "outside") and model.step_size == 13
    seqs = [model.step_features({t: bank.nodes[t][i] for t in model.input_types}) for i in range(len(bank))]
    labels = [bank.targets["driver"][i, :, 0] for i in range(len(bank))]
    stats = model.fit(seqs, labels, iterations=100)
    assert stats["accuracy"] > 0.6
    pred = LinearPredictor(model)
    probs, y = collect_probabilities(env, pred)
    assert len(probs) == len(bank) and probs[0].shape == (7, 5)
    np.testing.assert_allclose(probs[0].sum(axis=1), 1.0, rtol=1e-5)
    # the streaming predictor equals the offline windowed features
    import torch

    with torch.no_grad():
        offline = torch.softmax(model(torch.from_numpy(window_features(seqs[0], 3))), -1).numpy()
    np.testing.assert_allclose(probs[0], offline, atol=1e-5)
    assert (np.array([p[-1].argmax() for p in probs]) == y).mean() > 0.6


def test_predictor_hook_accepts_new_builders():
    from srnn_models import maneuver as b4c

    calls = []

    class Uniform:
        def reset(self, num_envs=1):
            pass

        def act(self, obs):  # one observation or a batch (the evaluation plays the native vector env)
            return np.full(np.shape(obs["node:driver"])[:-2] + (5,), 0.2, np.float32)

    def build(ctx):
        calls.append((ctx.options["setting"], ctx.fold, ctx.make_env("fit").unwrapped.dataset.source))
        return Uniform()

    from srnn_models import registry

    entry = registry.register(registry.PredictorEntry("uniform-test", "uniform", False, build, tasks=("brain4cars",)))
    try:
        res = b4c.run_cross_validation(predictors=["uniform-test"], settings=["all"], folds=[1], synthetic={"sequences": 50})
    finally:
        registry._ENTRIES.pop(("brain4cars", entry.name))
    assert calls and calls[0][:2] == ("all", 1)
    sm = res["summary"]["uniform-test/all"]
    assert sm["recall"] == 0.0 and sm["false_positive_rate"] == 0.0  # uniform never fires: everything "straight"
    with pytest.raises(registry.RegistryError, match="unknown predictor 'nope'"):
        registry.get("brain4cars", "nope")


def test_evaluate_reads_a_generated_lane_only_data_set(tmp_path, capsys):
    """A data set in the release layout with other sizes and no turns (what `srnn generate highway` writes)."""
    from srnn_envs.driving.data import save_maneuver_dataset

    rng = np.random.default_rng(0)
    names = [f"ego{i}" for i in range(3)] + [f"road{i}" for i in range(5)]
    by_class = {}
    for c, shift in (("end_action", 0.0), ("lchange", -1.0), ("rchange", 1.0)):
        by_class[c] = [rng.normal(size=(6, 8)) + shift * np.linspace(0, 2, 6)[:, None] for _ in range(15)]
    save_maneuver_dataset(tmp_path, by_class, names, 5)
    argv = ["evaluate", "--task", "brain4cars", "--data-root", str(tmp_path), "--iterations", "10", "--size", "small",
            "--k", "3", "--folds", "0", "--predictor", "linear", "--predictor", "srnn", "--no-progress", "--json"]
    assert main(argv) == 0
    js, _ = _last_json(capsys)
    linear = js["results"][0]["metrics"]
    assert set(linear) == {"lane", "all"}  # turns: no turn in the data set, skipped
    assert linear["lane"]["recall"] > 0.5


def test_training_batches_and_the_authors_augmentation():
    from srnn_envs.driving.env import make_env
    from srnn_models.maneuver import bank_batch as _bank_batch

    env = make_env(synthetic={"sequences": 40}, split="train")
    bank = env.unwrapped.task.bank
    idx = np.arange(8)
    plain = _bank_batch(env.unwrapped.task, idx)
    assert plain["nodes"]["inside"].shape == (7, 8, 1, 9) and plain["time_mask"].all()
    np.testing.assert_allclose(plain["step_weight"][:, 0].numpy(), np.exp(-np.arange(6, -1, -1)), rtol=1e-6)
    aug = _bank_batch(env.unwrapped.task, idx, np.random.default_rng(0), augment=1.0, min_length=4)
    lengths = aug["time_mask"].sum(axis=0)
    assert lengths.min() >= 4 and lengths.max() <= 7 and (lengths < 7).any()
    for j, i in enumerate(idx):
        L = int(lengths[j])
        x = aug["nodes"]["inside"][:L, j, 0]
        full = bank.nodes["inside"][i, :, 0]
        np.testing.assert_array_equal(x[0], full[0])  # the start state is kept
        starts = [a for a in range(1, 8 - (L - 1) + 1) if np.array_equal(full[a : a + L - 1], x[1:])]
        assert starts, "the rest is a contiguous block of later steps"
        w = aug["step_weight"][:, j].numpy()
        assert w[L - 1] == 1.0 and (w[L:] == 0).all()
        assert (aug["targets"]["driver"][:L, j, 0] == bank.targets["driver"][i, 0, 0]).all()


def _bank_batch_gather(task, idx, rng=None, augment=0.0, min_length=4):
    """The reference: ``_bank_batch`` as it was before it built through ``batch_sequences`` (commit e2fc070), one
    fancy-index gather of the bank with the last picked step repeated past a sequence's end."""
    import torch

    bank = task.bank
    rows = []
    for i in idx:
        L = int(bank.lengths[i])
        r = np.arange(L)
        if rng is not None and augment > 0 and L > min_length and rng.random() < augment:
            e = int(rng.integers(min_length, L + 1))
            a = int(rng.integers(1, e - min_length + 2))
            r = np.concatenate([[0], np.arange(a, e)])
        rows.append(r)
    lengths = np.array([len(r) for r in rows], dtype=np.int64)
    T = int(lengths.max())
    take = np.zeros((len(idx), T), dtype=np.int64)
    for j, r in enumerate(rows):
        take[j, : len(r)] = r
        take[j, len(r):] = r[-1]
    src = np.asarray(idx)[:, None]

    def gather(v):
        return np.ascontiguousarray(v[src, take].swapaxes(0, 1))

    batch = {
        "nodes": {k: gather(v) for k, v in bank.nodes.items()},
        "edges": {k: gather(v) for k, v in bank.edges.items()},
        "node_mask": {k: v[idx] for k, v in bank.node_mask.items()},
        "edge_mask": {k: v[idx] for k, v in bank.edge_mask.items()},
        "targets": {k: gather(v) for k, v in bank.targets.items()},
    }
    t = np.arange(T)[:, None]
    valid = t < lengths[None, :]
    batch["time_mask"] = valid
    batch["step_weight"] = torch.as_tensor(np.where(valid, np.exp(-(lengths[None, :] - 1 - t).clip(min=0)), 0.0), dtype=torch.float32)
    return batch


def _mixed_length_task():
    """A small synthetic Brain4Cars bank whose sequences have 5, 6 and 7 steps (the source's are all 7)."""
    from types import SimpleNamespace

    from srnn_envs.core import SequenceBank
    from srnn_envs.driving.env import make_env
    from srnn_envs.batches import STSequence

    env = make_env(synthetic={"sequences": 40}, split="train")
    bank, graph = env.unwrapped.task.bank, env.unwrapped.stgraph
    seqs = [
        STSequence(*({k: v[i] for k, v in d.items()} for d in (bank.nodes, bank.edges, bank.node_mask, bank.edge_mask,
                                                                 bank.targets))).slice(0, 7 - i % 3)
        for i in range(12)
    ]
    return SimpleNamespace(bank=SequenceBank(graph, seqs)), graph


@pytest.mark.parametrize("augment", [0.0, 0.8])
def test_bank_batches_through_batch_sequences_equal_the_old_gather(augment):
    """The batches built through srnn_envs.batches.batch_sequences are today's batches: the same draws, the same
    steps, masks and decay weights; past a sequence's end they hold the house padding (zeros, label -1)."""
    import torch

    from srnn_models.maneuver import bank_batch as _bank_batch

    task, _ = _mixed_length_task()
    idx = np.random.default_rng(1).choice(len(task.bank), size=16)
    r_old, r_new = np.random.default_rng(3), np.random.default_rng(3)
    old = _bank_batch_gather(task, idx, r_old, augment)
    new = _bank_batch(task, idx, r_new, augment)
    assert r_old.random() == r_new.random()  # the augmentation drew the same numbers
    valid = old["time_mask"]
    assert len(set(valid.sum(axis=0).tolist())) > 1  # sequences of several lengths: padding is exercised
    np.testing.assert_array_equal(new["time_mask"], valid)
    torch.testing.assert_close(new["step_weight"], old["step_weight"], rtol=0, atol=0)
    for part in ("node_mask", "edge_mask"):
        for k, v in old[part].items():
            np.testing.assert_array_equal(new[part][k], v)
    for part in ("nodes", "edges", "targets"):
        assert set(new[part]) == set(old[part])
        for k, v in old[part].items():
            assert new[part][k].dtype == v.dtype and new[part][k].shape == v.shape
            np.testing.assert_array_equal(new[part][k][valid], v[valid])
            assert (new[part][k][~valid] == (-1 if part == "targets" else 0)).all()


def test_brain4cars_training_on_the_built_batches_equals_training_on_the_old_gather():
    """The padding differs (zeros instead of a repeated step) only where the decay weight is 0, so training with
    the same seed gives the same parameters, to the bit."""
    import torch

    from srnn_models.sizes import srnn_config
    from srnn_models.srnn import StructuralRNN
    from srnn_models.maneuver import bank_batch as _bank_batch, decay_loss
    from srnn_models.train import TrainConfig, Trainer

    task, graph = _mixed_length_task()
    params = []
    for build in (_bank_batch_gather, _bank_batch):
        torch.manual_seed(0)
        model = StructuralRNN.from_stgraph(graph, srnn_config("brain4cars", "tiny"))

        def sample(rng, noise, build=build):
            return build(task, rng.choice(len(task.bank), size=8), rng, 0.8)

        cfg = TrainConfig(iterations=6, batch_size=8, optimizer="adam", lr=3e-3, clip_norm=5.0, clip_value=0.0, bptt=0,
                          seed=0, progress=False)
        Trainer(model, cfg, sample, loss_fn=decay_loss()).fit()
        params.append(model.state_dict())
    for k, v in params[0].items():
        torch.testing.assert_close(params[1][k], v, rtol=0, atol=0)


def test_threshold_on_test_is_the_published_protocol_and_never_the_default(tmp_path, capsys):
    """``--threshold-on test`` picks each fold's threshold on the test fold itself (the authors' protocol): its
    test F1 is the best of the sweep, so at least the validation-chosen one's, and the table says so."""
    from srnn_envs.driving.metrics import DEFAULT_THRESHOLDS, choose_threshold, threshold_sweep
    from srnn_envs.driving.metrics import score_fold

    argv = ["evaluate", "--task", "brain4cars", "--synthetic-sequences", "80", "--iterations", "10", "--folds", "0",
            "--settings", "all", "--predictor", "linear", "--no-progress", "--json"]
    runs = {}
    for on in (None, "test"):
        assert main(argv + ([] if on is None else ["--threshold-on", on])) == 0
        runs[on] = _last_json(capsys)
    (js_val, text_val), (js_test, text_test) = runs[None], runs["test"]
    assert js_val["threshold_on"] == "val" and js_val["protocol"] == "ours" and "published protocol" not in text_val
    assert js_test["threshold_on"] == "test" and js_test["protocol"] == "published"
    assert "published protocol: thresholds chosen on the test folds" in text_test
    assert "Linear/SVM-style (ours) [published protocol]" in text_test
    assert js_test["results"][0]["metrics"]["all"]["f1"] >= js_val["results"][0]["metrics"]["all"]["f1"]

    # score_fold: the threshold is the best-F1 one of the test sweep; the validation sweep is still returned
    rng = np.random.default_rng(0)
    val = [rng.dirichlet(np.ones(5), size=4) for _ in range(20)]
    test = [rng.dirichlet(np.ones(5), size=4) for _ in range(20)]
    vy, ty = rng.integers(0, 5, 20), rng.integers(0, 5, 20)
    sc, vsweep = score_fold(val, vy, test, ty, [1, 2, 3, 4], 0.8, "test")
    assert sc.threshold == choose_threshold(threshold_sweep(test, ty, [1, 2, 3, 4], DEFAULT_THRESHOLDS, 0.8))
    assert len(vsweep) == len(DEFAULT_THRESHOLDS)
    with pytest.raises(ValueError, match="threshold_on: expected one of"):
        score_fold(val, vy, test, ty, [1, 2, 3, 4], 0.8, "train")
    with pytest.raises(SystemExit):
        main(argv + ["--threshold-on", "train"])
    assert "invalid choice: 'train'" in capsys.readouterr().err


def test_class_weights_and_the_weighted_decay_loss():
    """Inverse-frequency weights (power 1), all ones at power 0; the weighted loss scales each step's
    cross-entropy by its label's weight, and weights of one give the unweighted loss."""
    import torch

    from srnn_models.maneuver import class_weights, decay_loss

    labels = np.array([0] * 6 + [1] * 3 + [2] * 3)  # 12 sequences, classes 3 and 4 absent
    w = class_weights(labels, 5, 1.0)
    np.testing.assert_allclose(w, [12 / 30, 12 / 15, 12 / 15, 12 / 5, 12 / 5])
    np.testing.assert_allclose(class_weights(labels, 5, 0.0), np.ones(5))
    np.testing.assert_allclose(class_weights(labels, 5, 0.5), np.sqrt(w))

    T, B, C = 3, 4, 5
    gen = torch.Generator().manual_seed(0)
    logits = torch.randn(T, B, 1, C, generator=gen)
    y = torch.tensor([[0, 1, 2, 4]] * T, dtype=torch.float32)[:, :, None]
    step_w = torch.rand(T, B, generator=gen)
    batch = {"targets": {"driver": y}, "step_weight": step_w}

    def model(batch, state):
        return {"driver": logits}, state

    ce = torch.nn.functional.cross_entropy(logits[:, :, 0].reshape(-1, C), y[:, :, 0].long().reshape(-1), reduction="none").reshape(T, B)
    plain, _, _ = decay_loss()(model, batch, None)
    torch.testing.assert_close(plain, (ce * step_w).sum(0).mean())
    ones, _, _ = decay_loss(class_weight=np.ones(C))(model, batch, None)
    torch.testing.assert_close(ones, plain)
    weighted, _, _ = decay_loss(class_weight=w)(model, batch, None)
    per = torch.as_tensor(w, dtype=torch.float32)[y[:, :, 0].long()]
    torch.testing.assert_close(weighted, (ce * per * step_w).sum(0).mean())


def test_balanced_threshold_rule():
    """``balanced``: the threshold where min(precision, recall) is best (ties to the lowest), where the best-F1 rule
    would take a precise, low-recall point; ``--threshold-rule f1`` keeps the best F1."""
    from srnn_envs.driving.metrics import ManeuverScores, choose_threshold
    from srnn_envs.driving.metrics import balanced_threshold, score_fold

    pr_re = [(0.50, 0.80), (0.66, 0.70), (0.70, 0.66), (0.90, 0.62), (0.95, 0.40)]
    sweep = [ManeuverScores(p, r, 1.0, 0.0, th) for (p, r), th in zip(pr_re, (0.3, 0.4, 0.5, 0.6, 0.7))]
    assert choose_threshold(sweep) == 0.6  # best F1 (0.734): precision 0.90, recall 0.62
    assert balanced_threshold(sweep) == 0.4  # min 0.66 at 0.4 and 0.5: the lowest
    with pytest.raises(ValueError, match="empty sweep"):
        balanced_threshold([])
    rng = np.random.default_rng(1)
    seqs = [rng.dirichlet(np.ones(5), size=4) for _ in range(30)]
    y = rng.integers(0, 5, 30)
    from srnn_envs.driving.metrics import DEFAULT_THRESHOLDS, threshold_sweep

    vs = threshold_sweep(seqs, y, [1, 2, 3, 4], DEFAULT_THRESHOLDS, 0.8)
    assert score_fold(seqs, y, seqs, y, [1, 2, 3, 4], 0.8)[0].threshold == balanced_threshold(vs)
    assert score_fold(seqs, y, seqs, y, [1, 2, 3, 4], 0.8, threshold_rule="f1")[0].threshold == choose_threshold(vs)
    with pytest.raises(ValueError, match="threshold_rule: expected one of"):
        score_fold(seqs, y, seqs, y, [1, 2, 3, 4], 0.8, threshold_rule="median")


def test_srnn_recipe_flags_select_the_validation_score(tmp_path, capsys):
    """``--select f1`` (the default) keeps the weights of the best validation F1: the logged validation score is
    minus an F1, in [-1, 0]; ``--select nll`` logs the NLL (> 0). The recipe lands in evaluate's JSON."""
    from srnn_models.train import read_metrics_log

    base = ["train", "--task", "brain4cars", "--synthetic-sequences", "60", "--iterations", "20", "--size", "tiny",
            "--no-progress", "--json"]
    scores = {}
    for select in ("f1", "nll"):
        out = tmp_path / select
        assert main(base + ["--select", select, "--out", str(out)]) == 0
        capsys.readouterr()
        scores[select] = [r["val_loss"] for r in read_metrics_log(out / "metrics.jsonl") if "val_loss" in r]
    assert len(scores["f1"]) == 20 and all(-1.0 <= v <= 0.0 for v in scores["f1"]) and min(scores["f1"]) < 0
    assert all(v > 0 for v in scores["nll"])
    argv = ["evaluate", "--task", "brain4cars", "--synthetic-sequences", "60", "--iterations", "10", "--size", "tiny",
            "--folds", "0", "--settings", "all", "--predictor", "srnn", "--no-progress", "--json"]
    assert main(argv) == 0
    js, _ = _last_json(capsys)
    assert (js["select"], js["class_weight"], js["threshold_rule"]) == ("f1", 1.0, "balanced")
    assert main(argv + ["--class-weight", "0", "--select", "nll", "--threshold-rule", "f1"]) == 0
    js, _ = _last_json(capsys)
    assert (js["select"], js["class_weight"], js["threshold_rule"]) == ("nll", 0.0, "f1")
    with pytest.raises(SystemExit):
        main(argv + ["--class-weight", "-1"])
    assert "expected a value >= 0, got '-1'" in capsys.readouterr().err


def test_srnn_lr_weight_decay_and_dropout_flags_reach_the_training(tmp_path, capsys):
    """``--lr`` is the Adam step of every logged iteration, ``--dropout`` lands in the model config of the
    checkpoint, ``--weight-decay`` shrinks the trained weights (same seed, same batches); all three land in
    evaluate's JSON, and a rate of 1 is an argparse error."""
    import torch

    from srnn_models.train import read_metrics_log

    base = ["train", "--task", "brain4cars", "--synthetic-sequences", "40", "--iterations", "12", "--size", "tiny",
            "--select", "nll", "--no-progress"]
    norms = {}
    for wd in ("0", "0.5"):
        out = tmp_path / wd
        assert main(base + ["--lr", "0.02", "--weight-decay", wd, "--dropout", "0.3", "--edge-dropout", "0.25", "--edge-skip",
                            "--out", str(out)]) == 0
        rows = [r for r in read_metrics_log(out / "metrics.jsonl") if "lr" in r]
        assert rows and all(r["lr"] == pytest.approx(0.02) for r in rows)
        ck = torch.load(out / "checkpoint.pt", weights_only=False)
        assert ck["model_config"]["dropout"] == 0.3 and ck["model_config"]["edge_dropout"] == 0.25
        assert ck["model_config"]["edge_skip"] is True
        norms[wd] = float(sum((v.float() ** 2).sum() for k, v in ck["model"].items() if "weight" in k))
    assert norms["0.5"] < norms["0"]
    capsys.readouterr()
    argv = ["evaluate", "--task", "brain4cars", "--synthetic-sequences", "60", "--iterations", "4", "--size", "tiny",
            "--folds", "0", "--settings", "all", "--predictor", "srnn", "--no-progress", "--json"]
    assert main(argv) == 0
    js, _ = _last_json(capsys)
    from srnn_models.maneuver import SRNN_RECIPE

    assert (js["lr"], js["weight_decay"], js["dropout"]) == tuple(SRNN_RECIPE[k] for k in ("lr", "weight_decay", "dropout"))
    assert js["edge_dropout"] == SRNN_RECIPE["edge_dropout"] == 0.0 and js["edge_skip"] is SRNN_RECIPE["edge_skip"] is False
    assert main(argv + ["--lr", "1e-3", "--weight-decay", "1e-4", "--dropout", "0.2", "--edge-dropout", "0.4"]) == 0
    js, _ = _last_json(capsys)
    assert (js["lr"], js["weight_decay"], js["dropout"], js["edge_dropout"]) == (1e-3, 1e-4, 0.2, 0.4)
    with pytest.raises(SystemExit):
        main(argv + ["--dropout", "1"])
    assert "expected a rate in [0, 1), got '1'" in capsys.readouterr().err
