"""`srnn data check|train|evaluate --task cad120` on the synthetic default (tiny budgets) and on the real data."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from srnn_envs.activity.graph import activity_graph, video_to_sequence
from srnn_envs.activity.synthetic import generate_videos
from srnn_models.cli import main
from srnn_models.activity import PUBLISHED, build_model, predict
from srnn_models.train import TrainConfig


def _last_json(capsys) -> dict:
    out = capsys.readouterr().out.strip().split("\n")
    return json.loads(out[-1]), "\n".join(out[:-1])


def test_data_check_synthetic(capsys):
    assert main(["data", "check", "--task", "cad120", "--json", "--no-progress"]) == 0
    d, text = _last_json(capsys)
    assert d["root"] == "synthetic" and d["videos"] == 96 and d["segments"] > 96 * 3
    assert set(d["objects_histogram"]) <= {"1", "2", "3", "4", "5"} and sum(d["objects_histogram"].values()) == 96
    assert "quirks: none" in text


def test_evaluate_tiny_synthetic(tmp_path: Path, capsys):
    out = tmp_path / "eval"
    args = ["evaluate", "--task", "cad120", "--size", "tiny", "--iterations", "3", "--batch-size", "4",
            "--folds", "S1", "--out", str(out), "--json", "--no-progress"]
    assert main(args) == 0
    d, text = _last_json(capsys)
    assert d["task"] == "cad120" and d["folds"] == ["S1"] and d["source"] == "synthetic"
    assert [r["predictor"] for r in d["results"]] == ["srnn-noedge", "srnn", "multitask"]
    for r in (x["metrics"] for x in d["results"]):
        assert len(r["folds"]) == 1
        for key in ("detection/sub_activity", "detection/affordance", "anticipation/sub_activity", "anticipation/affordance"):
            for way in ("f1_mean", "f1_of_means"):
                m = r["mean"][key][way]["mean"]
                assert 0.0 <= m <= 1.0
                assert m == pytest.approx(np.mean([f[key][way] for f in r["folds"]]))
        # anticipation scores one segment fewer per video than detection
        n_det = sum(f["detection/sub_activity"]["count"] for f in r["folds"])
        n_ant = sum(f["anticipation/sub_activity"]["count"] for f in r["folds"])
        assert n_det - n_ant == sum(f["test_videos"] for f in r["folds"])
    assert d["published"]["S-RNN"]["anticipation/affordance"] == 80.7
    for name, row in PUBLISHED.items():
        assert " ".join(f"{x:>12.1f}" for x in row) in text
    assert "S-RNN w/o edgeRNNs (ours)" in text and "mean of per-class F1" in text and "last segment" in text
    assert len(d["plots"]) == 12 and all(Path(p).read_bytes()[:4] == b"\x89PNG" for p in d["plots"])
    assert json.loads((out / "results.json").read_text())["iterations"] == 3
    assert d["recipe"] == {"dropout": 0.5, "input_dropout": 0.6, "select": "f1", "edge_layers": [], "edge_dropout": 0.5,
                           "edge_skip": True, "edge_pool": "sum", "split_edge_rnns": False} and "input dropout 0.6" in text and "edge skip on" in text
    assert "edge pool sum, split edgeRNNs off" in text
    for r in d["results"]:  # the kept weights' validation scores, per fold and task
        (f,) = r["metrics"]["folds"]
        for mode in (("multitask",) if r["predictor"] == "multitask" else ("detection", "anticipation")):
            v = f[f"validation/{mode}"]
            assert 0.0 <= v["best_val_f1"] <= 1.0 and 1 <= v["best_iteration"] <= 3


def test_evaluate_bad_fold_is_a_clear_error(capsys):
    assert main(["evaluate", "--task", "cad120", "--folds", "S9", "--no-progress"]) == 2
    assert "'S9' is not a subject" in capsys.readouterr().err


def test_train_tiny_writes_a_checkpoint(tmp_path: Path, capsys):
    args = ["train", "--task", "cad120", "--model", "multitask", "--size", "tiny", "--iterations", "2",
            "--fold", "S3", "--out", str(tmp_path / "run"), "--json", "--no-progress"]
    assert main(args) == 0
    d, _ = _last_json(capsys)
    assert d["mode"] == "multitask" and d["fold"] == "S3" and Path(d["checkpoint"]).exists()
    assert 0.0 <= d["anticipation/affordance"]["f1_mean"] <= 1.0
    assert (tmp_path / "run" / "metrics.jsonl").read_text().count("\n") == 2


def test_multitask_model_has_two_softmaxes_per_node_rnn():
    g = activity_graph(3)
    single = build_model("srnn", g, "tiny")
    multi = build_model("multitask", g, "tiny")
    noedge = build_model("srnn-noedge", g, "tiny")
    assert len(noedge.edge_rnns) == 0 and len(single.edge_rnns) == 4
    assert multi.num_parameters() - single.num_parameters() == (32 + 1) * (10 + 12)  # one more linear head each
    seqs = [video_to_sequence(v, g, "multitask") for v in generate_videos(1, 8, seed=3) if v.num_objects <= 3]
    torch.manual_seed(0)
    out = predict(multi, "multitask", seqs, g)
    assert set(out["pred"]) == {"detection", "anticipation"}
    total = sum(s.length for s in seqs)
    assert out["pred"]["detection"]["object"].shape == (total, 3)
    assert (out["true"]["anticipation"]["human"] == -1).sum() == len(seqs)  # the last segments
    with pytest.raises(ValueError, match="model must be one of"):
        build_model("erd", g)


def test_evaluate_checkpoint_and_errors(tmp_path: Path, capsys):
    """A trained model's checkpoint is tested on the fold's test videos (its own task's columns only); an unknown
    predictor, a checkpoint of the wrong model and a missing one are clear errors."""
    run = tmp_path / "run"
    assert main(["train", "--task", "cad120", "--model", "srnn", "--mode", "anticipation", "--size", "tiny",
                 "--iterations", "2", "--fold", "S3", "--out", str(run), "--no-progress"]) == 0
    capsys.readouterr()
    assert main(["evaluate", "--task", "cad120", "--predictor", f"srnn={run}", "--folds", "S3", "--json",
                 "--no-progress", "--out", str(tmp_path / "e")]) == 0
    d, _ = _last_json(capsys)
    (r,) = d["results"]
    assert r["predictor"] == f"srnn={run}"
    assert set(r["metrics"]["mean"]) == {"anticipation/sub_activity", "anticipation/affordance"}
    assert main(["evaluate", "--task", "cad120", "--predictor", f"multitask={run}", "--folds", "S3"]) == 2
    assert "holds a 'srnn' model, not 'multitask'" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_:  # a bad --predictor is a usage error
        main(["evaluate", "--task", "cad120", "--predictor", "erd", "--no-progress"])
    assert exit_.value.code == 2
    assert "unknown predictor 'erd' for task 'cad120'" in capsys.readouterr().err


def test_env_play_gives_the_confusions_of_the_direct_outputs():
    """CAD-120 evaluation plays srnn/ActivityAnticipation-v0 through the Predictor interface; its confusion
    matrices equal those of the model's batched forward on the same videos (a tiny model, both modes and the
    multi-task model)."""
    from srnn_envs.activity.env import make_env
    from srnn_envs.activity.protocol import select_fold
    from srnn_envs.activity.metrics import confusion_matrix
    from srnn_models.activity import LabelPredictor, play_confusions

    videos = generate_videos(subjects=2, videos_per_subject=6, seed=1)
    g = activity_graph(5)
    test = select_fold(videos, "S2", "test")
    seqs = [video_to_sequence(v, g, "multitask") for v in test]
    torch.manual_seed(0)
    det, ant, multi = build_model("srnn", g, "tiny"), build_model("srnn", g, "tiny"), build_model("multitask", g, "tiny")
    cases = [({"detection": det, "anticipation": ant}, {"detection": det, "anticipation": ant}),
             ({"multitask": multi}, {"multitask": multi}), ({"anticipation": ant}, {"anticipation": ant})]
    for models, direct in cases:
        pred = LabelPredictor(models, g)
        env = make_env(mode=pred.env_mode, videos=videos, fold="S2", split="test")
        played = play_confusions(env, pred)
        want = {}
        for mode, model in direct.items():
            out = predict(model, mode, seqs, g)
            for task in out["pred"]:
                for label, t, names in (("sub_activity", "human", 10), ("affordance", "object", 12)):
                    want[f"{task}/{label}"] = confusion_matrix(out["true"][task][t], out["pred"][task][t], names)
        assert set(played) == set(want)
        for key in want:
            np.testing.assert_array_equal(played[key], want[key], err_msg=key)
            assert want[key].sum() > 0


def test_training_learns_the_synthetic_task():
    """A few hundred tiny-model steps beat chance on a held-out synthetic subject (the labels are learnable)."""
    from srnn_envs.activity.protocol import select_fold
    from srnn_envs.activity.metrics import confusion_matrix, macro_scores
    from srnn_models.activity import train_model

    torch.manual_seed(0)
    videos = generate_videos(subjects=2, videos_per_subject=16, seed=0)
    g = activity_graph(5)
    tr = [video_to_sequence(v, g, "detection") for v in select_fold(videos, "S2", "train")]
    te = [video_to_sequence(v, g, "multitask") for v in select_fold(videos, "S2", "test")]
    cfg = TrainConfig(iterations=120, batch_size=8, optimizer="adam", lr=3e-3, bptt=0, progress=False)
    model, hist = train_model("srnn", "detection", tr, g, cfg, "tiny")
    assert np.mean([h["train_loss"] for h in hist[-10:]]) < 0.6 * np.mean([h["train_loss"] for h in hist[:5]])
    out = predict(model, "detection", te, g)
    acc = macro_scores(confusion_matrix(out["true"]["detection"]["human"], out["pred"]["detection"]["human"], 10))
    assert acc["accuracy"] > 0.5  # the majority class (moving) is about 30%


@pytest.mark.realdata
def test_data_check_real(real_data_root, capsys):
    root = real_data_root("SRNN_CAD120_ROOT", "cad120")
    assert main(["data", "check", "--task", "cad120", "--data-root", str(root), "--json", "--no-progress"]) == 0
    d, text = _last_json(capsys)
    assert d["videos"] > 0 and d["segments"] >= d["videos"]
    assert sum(d["objects_histogram"].values()) == d["videos"]
    assert set(d["sub_activity_counts"]) == {"reaching", "moving", "pouring", "eating", "drinking", "opening",
                                             "placing", "closing", "null", "cleaning"}
    assert "quirks of the release met" in text
    if d["videos"] == 93:  # the development copy (subjects 1, 3, 4)
        assert d["segments"] == 878 and d["objects_histogram"] == {"1": 27, "2": 38, "3": 18, "4": 6, "5": 4}
        assert d["quirks"] == {"temporal_past_last_segment": 38, "unlisted_segments": 12, "subjects_without_video": 0}
        assert d["videos_per_subject"] == {"S1": 31, "S3": 31, "S4": 31}


def test_input_dropout_zeroes_and_rescales_features_only():
    from srnn_envs.batches import batch_sequences
    from srnn_models.activity import _input_dropout

    g = activity_graph(5)
    seqs = [video_to_sequence(v, g, "detection") for v in generate_videos(1, 6, seed=1)]
    b = batch_sequences(seqs)
    assert _input_dropout(b, 0.0, np.random.default_rng(0)) is b
    d = _input_dropout(b, 0.25, np.random.default_rng(0))
    for part in ("nodes", "edges"):
        for k, x in b[part].items():
            y = d[part][k]
            assert y.dtype == x.dtype and y.shape == x.shape
            on = x != 0
            kept = y[on] != 0
            np.testing.assert_allclose(y[on][kept], x[on][kept] / 0.75, rtol=1e-6)  # inverted dropout
            assert (y[~on] == 0).all()
            assert 0.65 < kept.mean() < 0.85, (part, k, kept.mean())
    for part in ("node_mask", "edge_mask", "targets"):
        assert d[part] is b[part]
    np.testing.assert_array_equal(d["time_mask"], b["time_mask"])
    again = _input_dropout(b, 0.25, np.random.default_rng(0))
    np.testing.assert_array_equal(again["nodes"]["human"], d["nodes"]["human"])  # seeded


def test_recipe_checks_and_validation_scores():
    from srnn_envs.activity.metrics import confusion_matrix, macro_scores
    from srnn_envs.batches import batch_sequences
    from srnn_models.srnn import to_batch
    from srnn_models.activity import Recipe, validation_scores
    from srnn_models.train import masked_loss

    with pytest.raises(ValueError, match="dropout must be in"):
        Recipe(dropout=1.0)
    with pytest.raises(ValueError, match="input_dropout must be in"):
        Recipe(input_dropout=-0.1)
    with pytest.raises(ValueError, match="select must be one of"):
        Recipe(select="accuracy")
    g = activity_graph(5)
    videos = generate_videos(1, 6, seed=2)
    torch.manual_seed(0)
    model = build_model("srnn", g, "tiny").eval()
    seqs = [video_to_sequence(v, g, "anticipation") for v in videos]
    b = batch_sequences(seqs)
    sc = validation_scores(model, "srnn", b, g)
    with torch.no_grad():
        assert sc["loss"] == pytest.approx(float(masked_loss(g)(model, to_batch(b), None)[0]))
    # the F1 columns are those of predict() on the same videos (multitask targets carry the anticipation labels)
    out = predict(model, "anticipation", [video_to_sequence(v, g, "multitask") for v in videos], g)
    want = np.mean([macro_scores(confusion_matrix(out["true"]["anticipation"][t], out["pred"]["anticipation"][t], c))
                    ["f1_mean"] for t, c in (("human", 10), ("object", 12))])
    assert sc["f1"] == pytest.approx(want)
    multi = build_model("multitask", g, "tiny").eval()
    msc = validation_scores(multi, "multitask", batch_sequences([video_to_sequence(v, g, "multitask") for v in videos]), g)
    assert 0.0 <= msc["f1"] <= 1.0 and msc["loss"] > 0


@pytest.mark.parametrize("select", ["f1", "loss"])
def test_training_keeps_the_best_validation_of_the_chosen_score(select: str):
    from srnn_models.activity import Recipe, train_model

    videos = generate_videos(subjects=1, videos_per_subject=14, seed=4)
    g = activity_graph(5)
    seqs = [video_to_sequence(v, g, "detection") for v in videos]
    cfg = TrainConfig(iterations=24, batch_size=4, optimizer="adam", lr=3e-3, bptt=0, progress=False, validate_every=3,
                      weight_decay=1e-4)
    recipe = Recipe(dropout=0.3, input_dropout=0.2, select=select)
    model, hist = train_model("srnn-noedge", "detection", seqs, g, cfg, "tiny", recipe=recipe)
    vals = [(h["val_loss"], h["iteration"]) for h in hist if "val_loss" in h]
    assert len(vals) == 8
    best = min(vals)  # the first of equal scores is kept (strict improvement)
    last = hist[-1]
    assert last["best_iteration"] == min(it for v, it in vals if v == best[0])
    if select == "loss":
        assert last["best_val_loss"] == pytest.approx(best[0], rel=1e-5)
    else:
        assert -last["best_val_f1"] + 1e-3 * last["best_val_loss"] == pytest.approx(best[0], rel=1e-5)
        # the score is the macro F1, not the loss: a better F1 beats any lower loss
        assert last["best_val_f1"] == pytest.approx(max(-v for v, _ in vals), abs=1e-2)


def test_cli_recipe_flags_reach_the_training(tmp_path: Path, capsys):
    from dataclasses import asdict

    from srnn_models.activity import RECIPE, WEIGHT_DECAY

    run = tmp_path / "run"
    assert main(["train", "--task", "cad120", "--model", "srnn", "--size", "tiny", "--iterations", "4",
                 "--weight-decay", "0.01", "--dropout", "0.3", "--input-dropout", "0.1", "--select", "loss",
                 "--edge-dropout", "0.25", "--no-edge-skip", "--edge-pool", "mean", "--split-edge-rnns", "--out", str(run), "--no-progress"]) == 0
    capsys.readouterr()
    ck = torch.load(run / "checkpoint.pt", weights_only=False)
    assert ck["train_config"]["weight_decay"] == 0.01
    assert ck["extra"]["recipe"] == {"dropout": 0.3, "input_dropout": 0.1, "select": "loss", "edge_layers": (),
                                      "edge_dropout": 0.25, "edge_skip": False, "edge_pool": "mean",
                                      "split_edge_rnns": True}
    from types import SimpleNamespace

    from srnn_models.activity import load_predictor

    loaded = load_predictor("srnn", SimpleNamespace(graph=activity_graph(5), device="cpu"), str(run))
    assert [(m.config.edge_pool, m.config.split_edge_rnns, m.config.edge_skip) for m in loaded.models.values()] == [
        ("mean", True, False)]
    capsys.readouterr()  # played back with its own layout
    assert main(["evaluate", "--task", "cad120", "--size", "tiny", "--folds", "S1", "--predictor", f"srnn={run}",
                 "--out", str(tmp_path / "eval"), "--json", "--no-progress"]) == 0
    assert _last_json(capsys)[0]["results"][0]["predictor"] == f"srnn={run}"
    default = tmp_path / "default"
    assert main(["train", "--task", "cad120", "--size", "tiny", "--iterations", "2", "--out", str(default),
                 "--no-progress"]) == 0
    ck = torch.load(default / "checkpoint.pt", weights_only=False)
    assert ck["extra"]["recipe"] == asdict(RECIPE) and ck["train_config"]["weight_decay"] == WEIGHT_DECAY
    assert RECIPE.edge_skip  # the default since the eleventh round: played back with the skip's wider inputs
    assert main(["evaluate", "--task", "cad120", "--size", "tiny", "--folds", "S1", "--predictor", f"srnn={default}",
                 "--out", str(tmp_path / "eval-default"), "--json", "--no-progress"]) == 0
    capsys.readouterr()
    for bad in (["--dropout", "1"], ["--input-dropout", "-0.2"], ["--weight-decay", "-1"], ["--edge-dropout", "1.5"],
                ["--edge-pool", "max"]):
        with pytest.raises(SystemExit) as exit_:
            main(["train", "--task", "cad120", "--size", "tiny", "--iterations", "1", "--no-progress", *bad])
        assert exit_.value.code == 2
        err = capsys.readouterr().err
        assert ("choose from 'sum', 'mean'" if bad[0] == "--edge-pool" else "expected") in err


def test_edge_dropout_acts_on_the_edge_rnn_outputs_in_training_only():
    """``--edge-dropout`` (``Recipe.edge_dropout``, ``SRNNConfig.edge_dropout``) drops edgeRNN outputs while
    training: the same weights give other outputs in train mode, the same outputs in eval mode; S-RNN without
    edgeRNNs gets none."""
    from srnn_envs.batches import batch_sequences
    from srnn_models.srnn import to_batch

    g = activity_graph(5)
    videos = generate_videos(2, 2, seed=0)
    batch = to_batch(batch_sequences([video_to_sequence(v, g) for v in videos]))
    torch.manual_seed(0)
    plain = build_model("srnn", g, "tiny")
    torch.manual_seed(0)
    dropped = build_model("srnn", g, "tiny", edge_dropout=0.5)
    assert dropped.config.edge_dropout == 0.5 and build_model("srnn-noedge", g, "tiny", edge_dropout=0.5).config.edge_dropout == 0
    dropped.load_state_dict(plain.state_dict())
    plain.eval(), dropped.eval()
    a, b = plain(batch)[0], dropped(batch)[0]
    assert all(torch.equal(a[k], b[k]) for k in a)
    dropped.train()
    torch.manual_seed(1)
    c = dropped(batch)[0]
    assert any(not torch.allclose(a[k], c[k]) for k in a)
    with pytest.raises(ValueError, match="edge_dropout"):
        build_model("srnn", g, "tiny", edge_dropout=1.0)


def test_edge_skip_feeds_the_summed_edge_features_beside_the_edge_rnn_outputs():
    """``--edge-skip`` (``Recipe.edge_skip``, ``SRNNConfig.edge_skip``): each nodeRNN reads, beside every edgeRNN
    output, the summed edge features S-RNN without edgeRNNs reads in its place (its input that much wider); the
    features reach the nodeRNN (changing an edge feature changes the output through them alone once the
    edgeRNNs' outputs are held fixed); S-RNN without edgeRNNs is unchanged."""
    from srnn_envs.batches import batch_sequences
    from srnn_models.srnn import to_batch

    g = activity_graph(5)
    plain, skipped = build_model("srnn", g, "tiny"), build_model("srnn", g, "tiny", edge_skip=True)
    noedge = build_model("srnn-noedge", g, "tiny")
    assert skipped.config.edge_skip and not build_model("srnn-noedge", g, "tiny", edge_skip=True).config.edge_skip
    def width(model, spec):  # the nodeRNN's input width: its first layer's input weights
        return next(model.node_rnns[model._key(spec.node_type)].layers[0].parameters()).shape[1]

    for spec in skipped.architecture.node_rnns:
        summed = sum(e.input_size for e in skipped.architecture.edge_rnns if e.name in spec.edge_rnns)
        assert width(skipped, spec) == width(plain, spec) + summed
        assert width(noedge, spec) == spec.input_size + summed  # what the skip adds is what w/o edgeRNNs reads
    batch = to_batch(batch_sequences([video_to_sequence(v, g) for v in generate_videos(2, 2, seed=0)]))
    skipped.eval()
    for stack in skipped.edge_rnns.values():  # edgeRNN outputs fixed at 0: only the skipped features vary
        for prm in stack.parameters():
            prm.data.zero_()
    a = skipped(batch)[0]
    e = next(iter(batch["edges"]))
    batch["edges"][e] = batch["edges"][e] + 1.0
    b = skipped(batch)[0]
    assert any(not torch.allclose(a[k], b[k]) for k in a)


def test_edge_pool_mean_divides_each_node_s_pooled_edges_by_the_edges_present():
    """``--edge-pool mean`` (``Recipe.edge_pool``, ``SRNNConfig.edge_pool``): a node's incident edges of one type
    are averaged over the edges present (mask 1) where ``sum`` adds them. The human's human-object input with k
    objects whose edges are all the same vector x is x (mean) or k x (sum): with mean, the human's outputs do not
    depend on k, with sum they do; padded edges (mask 0, features not zero) count for nothing; with and without
    edgeRNNs; one step at a time gives the whole sequence's outputs."""
    from srnn_models.srnn import SRNNConfig, to_batch

    g = activity_graph(5)
    rng = np.random.default_rng(0)
    T = 3

    def batch_with(k: int) -> dict:
        x = rng.random((T, 1, 1, 400)).astype(np.float32)
        nodes = {"human": rng.random((T, 1, 1, 630)).astype(np.float32),
                 "object": rng.random((T, 1, 5, 180)).astype(np.float32)}
        edges = {"human-object": np.repeat(x, 5, axis=2),  # every slot the same vector, padded ones too
                 "object-object": rng.random((T, 1, 10, 200)).astype(np.float32),
                 "human/temporal": rng.random((T, 1, 1, 160)).astype(np.float32),
                 "object/temporal": rng.random((T, 1, 5, 40)).astype(np.float32)}
        object_mask = (np.arange(5) < k)[None].astype(np.float32)
        return {"nodes": nodes, "edges": edges,
                "node_mask": {"human": np.ones((1, 1), np.float32), "object": object_mask},
                "edge_mask": {"human-object": object_mask, "object-object": np.zeros((1, 10), np.float32),
                              "human/temporal": np.ones((1, 1), np.float32), "object/temporal": object_mask}}

    base = batch_with(1)
    for name in ("srnn", "srnn-noedge"):
        torch.manual_seed(0)
        mean = build_model(name, g, "tiny", edge_pool="mean").eval()
        summ = build_model(name, g, "tiny", edge_pool="sum").eval()
        summ.load_state_dict(mean.state_dict())
        assert mean.config.edge_pool == "mean" and summ.config.edge_pool == "sum"
        outs = {}
        for k in (1, 3, 5):
            objects = (np.arange(5) < k)[None].astype(np.float32)  # the first k object slots present
            b = dict(base, node_mask=dict(base["node_mask"], object=objects),
                     edge_mask=dict(base["edge_mask"], **{"human-object": objects, "object/temporal": objects}))
            tb = to_batch(b)
            with torch.no_grad():
                outs[k] = (mean(tb)[0]["human"], summ(tb)[0]["human"])
                steps, state = [], None
                for t in range(T):
                    one = {part: {key: v[t:t + 1] if part in ("nodes", "edges") else v for key, v in d.items()}
                           for part, d in tb.items()}
                    y, state = mean(one, state)
                    steps.append(y["human"])
                torch.testing.assert_close(torch.cat(steps), outs[k][0])
        for k in (3, 5):
            torch.testing.assert_close(outs[k][0], outs[1][0])  # mean: the number of objects does not show
            assert not torch.allclose(outs[k][1], outs[1][1])    # sum: it does
        torch.testing.assert_close(outs[1][0], outs[1][1])       # one edge: mean and sum agree
    with pytest.raises(ValueError, match="edge_pool"):
        SRNNConfig(edge_pool="max")
    assert {n: build_model(n, g, "tiny").config.edge_pool for n in ("srnn", "multitask", "srnn-noedge")} == {
        "srnn": "sum", "multitask": "sum", "srnn-noedge": "sum"}  # the default: the paper's
    assert SRNNConfig.from_dict(SRNNConfig(edge_pool="mean").to_dict()).edge_pool == "mean"


def test_edge_layers_replace_the_srnn_edge_rnns_only(tmp_path: Path, capsys):
    """``--edge-layers`` (``Recipe.edge_layers``) sets the S-RNN's edgeRNN stack in place of the size's; S-RNN
    without edgeRNNs is the same model; a checkpoint of `srnn train` plays back with its own stack."""
    from srnn_models.activity import Recipe

    g = activity_graph(5)
    torch.manual_seed(0)
    default, narrow = build_model("srnn", g, "tiny"), build_model("srnn", g, "tiny", edge_layers=["lstm:4"])
    assert {s.output_size for s in default.edge_rnns.values()} == {16}  # the tiny size's lstm:16
    assert {s.output_size for s in narrow.edge_rnns.values()} == {4}
    assert narrow.num_parameters() < default.num_parameters()
    noedge = [build_model("srnn-noedge", g, "tiny", edge_layers=e).num_parameters() for e in ((), ("lstm:4",))]
    assert noedge[0] == noedge[1]
    assert Recipe(edge_layers=["lstm:4"]).edge_layers == ("lstm:4",)
    run = tmp_path / "run"
    assert main(["train", "--task", "cad120", "--size", "tiny", "--iterations", "2", "--edge-layers", "lstm:4",
                 "--out", str(run), "--no-progress"]) == 0
    ck = torch.load(run / "checkpoint.pt", weights_only=False)
    assert ck["extra"]["recipe"]["edge_layers"] == ("lstm:4",)
    assert {v.shape[0] for k, v in ck["model"].items() if k.startswith("edge_rnns.") and k.endswith("weight_hh_l0")} == {16}
    capsys.readouterr()
    assert main(["evaluate", "--task", "cad120", "--size", "tiny", "--folds", "S1", "--predictor", f"srnn={run}",
                 "--out", str(tmp_path / "eval"), "--json", "--no-progress"]) == 0
    d, _ = _last_json(capsys)
    assert d["results"][0]["predictor"] == f"srnn={run}"
    with pytest.raises(ValueError, match="lstm:x"):
        build_model("srnn", g, "tiny", edge_layers=["lstm:x"])


def test_validation_subject_selects_on_a_training_subject_the_model_does_not_train_on(tmp_path: Path, capsys):
    """``--validation subject``: the first training subject's videos validate, the other subjects' train (the
    test subject is neither); ``videos`` (the default) holds out a seeded share of every training subject's;
    fewer than two training subjects is an error naming the fix."""
    from srnn_envs.activity.protocol import validation_split

    g = activity_graph(5)
    seqs = [video_to_sequence(v, g) for v in generate_videos(3, 4, seed=0)]
    subjects = sorted({s.meta["subject"] for s in seqs})
    assert len(subjects) >= 3
    pool = [s for s in seqs if s.meta["subject"] != subjects[-1]]  # a fold's training videos
    train, val = validation_split(pool, "subject", 0.15, 0)
    assert {s.meta["subject"] for s in val} == {subjects[0]} and subjects[0] not in {s.meta["subject"] for s in train}
    assert len(train) + len(val) == len(pool)
    train, val = validation_split(pool, "videos", 0.15, 0)
    assert val and {s.meta["subject"] for s in train} == {s.meta["subject"] for s in pool}
    assert validation_split(pool, "subject", 0.0, 0)[1] == []  # validation off
    with pytest.raises(ValueError, match="two training subjects"):
        validation_split([s for s in seqs if s.meta["subject"] == subjects[0]], "subject", 0.15, 0)
    with pytest.raises(ValueError, match="validation must be one of"):
        validation_split(pool, "people", 0.15, 0)
    assert main(["evaluate", "--task", "cad120", "--size", "tiny", "--iterations", "2", "--folds", "0",
                 "--predictor", "srnn", "--validation", "subject", "--json", "--no-progress",
                 "--out", str(tmp_path / "e")]) == 0
    d, text = _last_json(capsys)
    assert d["validation"] == "subject" and "(validation subject)" in text


def test_every_recipe_field_is_a_flag_with_its_help(capsys):
    # the flags are generated from the Recipe's fields: a new hyperparameter is one field
    from dataclasses import fields

    from srnn_models.activity import RECIPE, Recipe

    with pytest.raises(SystemExit):
        main(["train", "--task", "cad120", "--help"])
    out = capsys.readouterr().out
    for f in fields(Recipe):
        assert "--" + f.name.replace("_", "-") in out and f.metadata["help"].split()[0] in out
    assert f"(default {RECIPE.dropout})" in out
