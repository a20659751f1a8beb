"""srnn/MocapForecast-v0: closed loop after the seed frames, the protocol replay, reward and info, the evaluation
reproduced from a rollout, the native vector env, bad arguments, the env checkers, and the real S11 data."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

import srnn_envs  # noqa: F401  (registers the ids)
import srnn_envs.mocap as mdata  # the package re-exports the data, graph and synthetic names these tests use
from srnn_envs.mocap.env import (
    MocapForecastEnv,
    MocapForecastTask,
    MocapForecastVectorEnv,
    make_env,
    make_vector_env,
)
from srnn_envs.mocap.evaluate import evaluate_protocol, protocol_errors_from_episodes
from srnn_envs.mocap.metrics import at_horizons, euler_error, evaluation_ground_truth, mean_over_windows, step_euler_error
from srnn_envs.mocap import protocol as mprotocol
from srnn_envs.mocap.protocol import protocol_windows
from srnn_envs.stgraph import obs_key

SMALL = dict(actions=["walking", "eating"], seed_frames=10, horizon=20)


def zero_velocity(obs):
    """Repeat the last seen frame: the action is the observation's node features."""
    return {k: np.array(obs[k]) for k in obs if k.startswith("node:")}


def random_action(env, rng):
    return {k: rng.normal(size=sp.shape).astype(np.float32) for k, sp in env.action_space.spaces.items()}


def split(task, frames99):
    """99-column frames -> normalised node features per type (float32), as the env builds them."""
    return {k: v.astype(np.float32) for k, v in mdata.split_nodes(task.stats.normalize(frames99), task.stats, task.graph).items()}


# ------------------------------------------------------------------------------------------------ closed loop
def test_seed_frames_show_ground_truth_then_the_env_feeds_back_the_action():
    env = make_env(**SMALL)
    task = env.task
    obs, info = env.reset(seed=3)
    S = task.seed_frames
    seq, start = info["sequence"], info["start"]
    raw25 = mdata.downsample(mdata.synthetic_h36m([task.subject], [info["action"]])[(task.subject, info["action"], info["subaction"])])
    gt = split(task, raw25)
    rng = np.random.default_rng(0)
    prev_nodes = None
    for t in range(task.episode_length):
        nodes = {t_: obs[obs_key("node", t_)] for t_ in task.graph.node_type_names}
        if t < S:
            for k in nodes:
                np.testing.assert_array_equal(nodes[k], gt[k][start + t])
        else:
            for k in nodes:
                np.testing.assert_array_equal(nodes[k], action[obs_key("node", k)])  # noqa: F821 (previous step's)
        # edges: spatial = concat of the current ends, temporal = concat(previous observation, current)
        expected = task.graph.default_edge_features(
            {k: v[None] for k, v in nodes.items()},
            {k: v[None] for k, v in (prev_nodes or nodes).items()},
        )
        for e, v in expected.items():
            np.testing.assert_array_equal(obs[obs_key("edge", e)], v[0])
        action = random_action(env, rng)
        prev_nodes = nodes
        obs, r, term, trunc, step_info = env.step(action)
        assert step_info["forecast_step"] == (t - (S - 1) if t >= S - 1 else -1)
        assert term == (t == task.episode_length - 1) and not trunc
    with pytest.raises(RuntimeError, match="reset"):
        env.step(action)


def test_closed_loop_observation_ignores_the_ground_truth():
    """Two different action streams give different observations after the seed, identical ones before."""
    outs = []
    for scale in (0.0, 1.0):
        env = make_env(**SMALL)
        obs, _ = env.reset(seed=1)
        seen = []
        for t in range(env.task.episode_length):
            seen.append(obs["node:arm"].copy())
            obs, *_ = env.step({k: np.full(sp.shape, scale, np.float32) for k, sp in env.action_space.spaces.items()})
        outs.append(np.stack(seen))
    S = SMALL["seed_frames"]
    np.testing.assert_array_equal(outs[0][:S], outs[1][:S])
    np.testing.assert_array_equal(outs[0][S:], 0.0)
    np.testing.assert_array_equal(outs[1][S:], 1.0)


# ------------------------------------------------------------------------------------------------ reward and info
def test_reward_is_minus_the_euler_error_of_the_prediction():
    env = make_env(**SMALL)
    task = env.task
    obs, info = env.reset(seed=5)
    rng = np.random.default_rng(2)
    for t in range(task.episode_length):
        a = random_action(env, rng)
        obs, r, term, _, step = env.step(a)
        assert isinstance(r, float) and r == -step["euler_error"] and step["euler_error"].dtype == np.float64
        assert step["t"] == t and step["frame_index"] == info["start"] + t + 1 and step["window"] == -1
        pred = task.stats.unnormalize(mdata.join_nodes({k.split(":")[1]: v for k, v in a.items()}, task.stats, task.graph))
        np.testing.assert_array_equal(step["prediction"], pred)
        np.testing.assert_array_equal(step["frame"], task.ground_truth[info["sequence"], info["start"] + t + 1])
        for k in task.graph.node_type_names:
            assert step[f"target:{k}"].shape == env.action_space[obs_key("node", k)].shape
    # perfect predictions score 0
    env.reset(seed=5)
    for t in range(task.episode_length):
        idx = info["start"] + t + 1
        x = {k: v[info["sequence"], idx - 1] for k, v in task.bank.targets.items()}
        _, r, *_ = env.step({obs_key("node", k): v for k, v in x.items()})
        assert abs(r) < 1e-5


def test_step_euler_error_equals_the_window_metric_bit_for_bit():
    rng = np.random.default_rng(0)
    gt = rng.normal(scale=0.5, size=(3, 12, 99))
    gt[..., 90:] = 0.1  # constant columns are not scored
    pred = gt + rng.normal(scale=0.1, size=gt.shape)
    from srnn_envs.mocap.metrics import euler_columns, expmap_to_euler

    cols = np.zeros((3, 99), bool)
    for w in range(3):
        cols[w, euler_columns(expmap_to_euler(gt[w]))] = True
    cols[2, 40] = False  # a window with another column set
    for k in range(12):
        got = step_euler_error(pred[:, k], gt[:, k], cols)
        for w in range(3):
            want = euler_error(pred[w], gt[w], np.flatnonzero(cols[w]))[k]
            assert got[w] == want


# ------------------------------------------------------------------------------------------------ protocol
def test_protocol_replays_the_standard_windows_in_order():
    env = make_env(protocol=True, **SMALL)
    task = env.task
    raw = mdata.synthetic_h36m([task.subject], task.actions)
    S, H = task.seed_frames, task.horizon
    for round_ in range(2):
        for a_i, action in enumerate(task.actions):
            T1, T2 = (mdata.downsample(raw[(task.subject, action, s)]).shape[0] for s in (1, 2))
            draws = mprotocol.test_windows(T1, T2)
            windows = protocol_windows(raw, task.subject, action, S, H)
            for i, w in enumerate(windows):
                obs, info = env.reset(seed=0) if (round_, a_i, i) == (0, 0, 0) else env.reset()
                assert (info["action"], info["subaction"], info["draw"]) == (action, *draws[i]) == (action, w.subaction, w.start)
                assert info["window"] == a_i * 8 + i and info["first_target"] == w.start + 50
                seed_nodes = split(task, w.seed)
                frames = []
                for t in range(task.episode_length):
                    if t < S:
                        for k, v in seed_nodes.items():
                            np.testing.assert_array_equal(obs[obs_key("node", k)], v[t])
                    obs, r, term, _, step = env.step(zero_velocity(obs))
                    if step["forecast_step"] >= 0:
                        frames.append(step["frame"])
                assert term
                np.testing.assert_array_equal(np.stack(frames), evaluation_ground_truth(w.target, task.stats))
    # a seeded reset restarts the replay; options pick a window
    _, info = env.reset(seed=1)
    assert info["window"] == 0
    _, info = env.reset(options={"window": 11})
    assert info["window"] == 11 and info["action"] == "eating"
    _, info = env.reset()
    assert info["window"] == 12


def test_protocol_option_and_random_windows():
    env = make_env(**SMALL)
    _, info = env.reset(seed=0)
    assert info["window"] == -1
    _, info = env.reset(options={"protocol": True})
    assert info["window"] == 0
    _, info = env.reset()
    assert info["window"] == 1
    _, info = env.reset(options={"protocol": False})
    assert info["window"] == -1
    _, info = env.reset(options={"sequence": 3, "start": 7})
    assert (info["sequence"], info["start"], info["action"], info["subaction"]) == (3, 7, "eating", 2)


def test_zero_velocity_rollout_reproduces_the_metric_computed_directly():
    kwargs = dict(actions=["walking", "smoking"], seed_frames=50, horizon=100)
    task = MocapForecastTask(**kwargs)
    result = evaluate_protocol(zero_velocity, env=MocapForecastVectorEnv(task, len(task.windows)))
    raw = mdata.synthetic_h36m([task.subject], task.actions)
    for action in task.actions:
        exact, f64 = [], []
        for w in protocol_windows(raw, task.subject, action):
            gt = evaluation_ground_truth(w.target, task.stats)
            last = split(task, w.seed[-1:])  # what the env shows: float32 normalised
            pred = task.stats.unnormalize(mdata.join_nodes(last, task.stats, task.graph))
            exact.append(euler_error(np.repeat(pred, 100, axis=0), gt))
            f64.append(euler_error(np.repeat(evaluation_ground_truth(w.seed[-1:], task.stats), 100, axis=0), gt))
        np.testing.assert_array_equal(result.errors[action], np.stack(exact))
        np.testing.assert_allclose(result.mean[action], mean_over_windows(f64), rtol=1e-5, atol=1e-7)
        assert result.table()[action] == at_horizons(mean_over_windows(exact))
        assert set(result.table()[action]) == {80, 160, 320, 400, 560, 1000}

    # the same numbers from single-env episodes
    from dataclasses import dataclass, field

    @dataclass
    class Ep:
        reset_info: dict
        infos: list = field(default_factory=list)

    env = MocapForecastEnv(task)  # the same task behind the single env (its slot buffers follow the batch size)
    eps = []
    for i in range(len(task.windows)):
        obs, info = env.reset(seed=0, options={"protocol": True}) if i == 0 else env.reset()
        ep = Ep(info)
        done = False
        while not done:
            obs, r, done, _, step = env.step(zero_velocity(obs))
            ep.infos.append(step)
        eps.append(ep)
    errs = protocol_errors_from_episodes(eps)
    for action in task.actions:
        np.testing.assert_array_equal(errs[action], result.errors[action])


def test_stats_from_a_trained_model_are_used():
    env = make_env(**SMALL)
    fitted = env.task.stats
    assert fitted.size == 54 and len(fitted.meta["files"]) == 6 * 2 * 2
    assert all("S5" not in f for f in fitted.meta["files"])
    other = mdata.NormStats(fitted.mean + 0.1, fitted.std * 2, fitted.dims_to_use)
    for given in (other, other.to_dict()):
        env2 = make_env(stats=given, **SMALL)
        assert env2.task.stats == other
        o1, _ = env.reset(seed=0)
        o2, _ = env2.reset(seed=0)
        assert not np.allclose(o1["node:torso"], o2["node:torso"])


# ------------------------------------------------------------------------------------------------ vector env
def test_vector_env_matches_single_envs_and_autoresets():
    B = 5
    venv = gym.make_vec("srnn/MocapForecast-v0", num_envs=B, vectorization_mode="vector_entry_point", protocol=True, **SMALL)
    single = make_env(protocol=True, **SMALL)
    L = single.task.episode_length
    obs, info = venv.reset(seed=0)
    np.testing.assert_array_equal(info["window"], np.arange(B))
    for k, sp in venv.single_observation_space.spaces.items():
        assert obs[k].shape == (B,) + sp.shape
    single.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = [{k: rng.normal(size=(B,) + sp.shape).astype(np.float32) for k, sp in venv.single_action_space.spaces.items()} for _ in range(L + 1)]
    rewards = []
    for t in range(L):
        obs, r, term, trunc, info = venv.step(actions[t])
        rewards.append(r)
        assert r.shape == (B,) and info["euler_error"].shape == (B,) and info["prediction"].shape == (B, 99)
        assert term.all() == (t == L - 1) and not trunc.any()
    # slot 0 equals a single env on window 0
    for t in range(L):
        _, r, *_ = single.step({k: v[0] for k, v in actions[t].items()})
        assert r == rewards[t][0]
    # NEXT_STEP autoreset: the next step ignores the action and starts windows B .. 2B-1
    obs, r, term, trunc, info = venv.step(actions[L])
    assert info["_reset"].all() and (r == 0).all() and not term.any()
    assert (info["forecast_step"] == -1).all() and (info["euler_error"] == 0).all()
    assert venv.unwrapped.task._window.tolist() == list(range(B, 2 * B))
    first = single.reset(options={"window": B})[0]
    for k in first:
        np.testing.assert_array_equal(obs[k][0], first[k])
    venv.close()


def test_vector_env_random_windows_are_seeded():
    a = make_vector_env(4, **SMALL)
    b = make_vector_env(4, **SMALL)
    oa, ia = a.reset(seed=7)
    ob, ib = b.reset(seed=7)
    np.testing.assert_array_equal(ia["start"], ib["start"])
    for k in oa:
        np.testing.assert_array_equal(oa[k], ob[k])
    assert (ia["window"] == -1).all()


# ------------------------------------------------------------------------------------------------ bad arguments
@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(actions=["jumping"]), "unknown action 'jumping'"),
        (dict(actions=[]), "at least one action"),
        (dict(actions=["walking", "walking"]), "twice"),
        (dict(actions=["walking"], seed_frames=0), "seed_frames must be a positive integer"),
        (dict(actions=["walking"], horizon=1.5), "horizon must be a positive integer"),
        (dict(actions=["walking"], seed_frames=50, horizon=600, synthetic_frames=1200), "a window of seed_frames=50 \\+ horizon=600 needs 650"),
        (dict(actions=["walking"], subject="five"), "subject"),
        (dict(actions=["walking"], train_subjects=["S1", "S5"]), "includes the test subject"),
        (dict(actions=["walking"], stats=3.0), "stats must be"),
    ],
)
def test_bad_arguments_raise_clear_errors(kwargs, match):
    with pytest.raises((ValueError, TypeError), match=match):
        make_env(**kwargs)


def test_window_longer_than_a_real_file_names_the_file(tmp_path):
    d = tmp_path / "dataset"
    for (s, a, sub), x in mdata.synthetic_h36m(["S5", "S1"], ["walking"], frames=400).items():
        (d / s).mkdir(parents=True, exist_ok=True)
        np.savetxt(d / s / f"{a}_{sub}.txt", x, delimiter=",")
    with pytest.raises(ValueError, match=r"S5/walking_1.txt: 200 frames at 25 Hz \(400 at 50 Hz\).*needs 250"):
        make_env(data_root=tmp_path, actions=["walking"], seed_frames=50, horizon=200)
    with pytest.raises(FileNotFoundError, match="no such directory"):
        make_env(data_root=tmp_path / "nope", actions=["walking"])


def test_a_source_too_short_for_the_protocol_still_plays_random_windows():
    env = make_env(actions=["walking"], seed_frames=10, horizon=20, synthetic_frames=300)  # 150 frames at 25 Hz
    env.reset(seed=0)
    with pytest.raises(ValueError, match="standard test windows do not fit.*too short"):
        env.reset(options={"protocol": True})
    with pytest.raises(ValueError, match="standard test windows do not fit"):
        make_env(actions=["walking"], seed_frames=10, horizon=20, synthetic_frames=300, protocol=True)


def test_bad_actions_and_options_raise():
    env = make_env(**SMALL)
    env.reset(seed=0)
    good = {k: np.zeros(sp.shape, np.float32) for k, sp in env.action_space.spaces.items()}
    with pytest.raises(ValueError, match="do not match the action space"):
        env.step({k: v for k, v in good.items() if k != "node:arm"})
    with pytest.raises(ValueError, match=r"action\['node:arm'\] has shape \(10,\), expected \(2, 10\)"):
        env.step({**good, "node:arm": np.zeros(10, np.float32)})
    with pytest.raises(ValueError, match="non-finite"):
        env.step({**good, "node:leg": np.full((2, 8), np.nan, np.float32)})
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"windw": 1})
    with pytest.raises(ValueError, match="'window'=16"):
        env.reset(options={"window": 16})
    with pytest.raises(ValueError, match="'start'=9999"):
        env.reset(options={"sequence": 0, "start": 9999})


# ------------------------------------------------------------------------------------------------ checkers
def test_gymnasium_and_sb3_env_checkers_pass():
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    # the explained warnings (anything else fails the test):
    gym_allowed = (
        # normalised joint angles have no natural bound, and neither has a predicted frame
        "A Box observation space minimum value is -infinity",
        "A Box observation space maximum value is infinity",
        "A Box action space minimum value is -infinity",
        "A Box action space maximum value is infinity",
    )
    sb3_allowed = (
        # SB3 algorithms take Box/Discrete actions; a forecast is one frame per node type (a Dict of Box)
        "The action space is not based off a numpy array",
        # the house data shape: (nodes, features) per node type and (edges, features) per edge type
        "has an unconventional shape (neither an image, nor a 1D vector)",
    )
    env = gym.make("srnn/MocapForecast-v0", **SMALL)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    unexplained = [str(w.message) for w in caught if not any(a in str(w.message) for a in gym_allowed)]
    assert unexplained == [] and caught  # the allow-list is not empty by accident
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_check_env(make_env(**SMALL))
    unexplained = [str(w.message) for w in caught if not any(a in str(w.message) for a in sb3_allowed)]
    assert unexplained == []
    # two envs seeded alike replay alike, step by step
    e1, e2 = make_env(**SMALL), make_env(**SMALL)
    o1, _ = e1.reset(seed=11)
    o2, _ = e2.reset(seed=11)
    rng = np.random.default_rng(0)
    for _ in range(5):
        a = random_action(e1, rng)
        o1, r1, *_ = e1.step(a)
        o2, r2, *_ = e2.step(a)
        assert r1 == r2 and all(np.array_equal(o1[k], o2[k]) for k in o1)


def test_render_rgb_array():
    env = make_env(render_mode="rgb_array", **SMALL)
    obs, _ = env.reset(seed=0)
    img = env.render()
    assert img.ndim == 3 and img.shape[2] == 3 and img.dtype == np.uint8 and img.std() > 0  # something is drawn
    env.step(zero_velocity(obs))
    after = env.render()
    assert after.shape == img.shape and not np.array_equal(after, img)  # the step's prediction and title are drawn


# ------------------------------------------------------------------------------------------------ real data
@pytest.mark.realdata
def test_real_s11_protocol_zero_velocity(real_data_root):
    root = real_data_root("SRNN_H36M_ROOT", "h36m")
    present, _ = mdata.available_h36m(root, ["S11"], ["walking"])
    if len(present) < 2:
        pytest.skip(f"{root} has no S11 walking files")
    task = MocapForecastTask(data_root=root, subject="S11", actions=["walking"])
    result = evaluate_protocol(zero_velocity, env=MocapForecastVectorEnv(task, len(task.windows)))
    assert task.stats.size == 54 and all("S11" not in f for f in task.stats_files)
    raw = mdata.load_h36m(root, ["S11"], ["walking"])
    direct = []
    for w in protocol_windows(raw, "S11", "walking"):
        gt = evaluation_ground_truth(w.target, task.stats)
        direct.append(euler_error(np.repeat(evaluation_ground_truth(w.seed[-1:], task.stats), 100, axis=0), gt))
    np.testing.assert_allclose(result.mean["walking"], mean_over_windows(direct), rtol=1e-5, atol=1e-7)
    e = result.table()["walking"]
    assert 0.05 < e[80] < e[1000] < 3.0


# ------------------------------------------------------------------------------------------------ with the models
@pytest.mark.parametrize("name", ["srnn", "erd", "lstm3lr"])
def test_models_play_the_env_through_the_predictor_interface(name):
    """ZeroVelocity through ModelPredictor gives the numbers above; a tiny S-RNN's (or absolute-output ERD's and
    LSTM-3LR's) closed-loop rollout in the env equals srnn_models.motion.forecast on the same seed frames (the env
    seeds the model with every seed frame and feeds back exactly what forecast does)."""
    torch = pytest.importorskip("torch")
    from srnn_models.baselines import build_model
    from srnn_models.motion import forecast
    from srnn_models.predictor import ModelPredictor

    kwargs = dict(actions=["walking"], seed_frames=10, horizon=15)
    venv = make_vector_env(8, protocol=True, **kwargs)
    graph = venv.stgraph
    zv = ModelPredictor(build_model("zero-velocity", graph), graph, venv.single_action_space, name="zero-velocity")
    a = evaluate_protocol(zv, env=venv)
    b = evaluate_protocol(zero_velocity, **kwargs)
    np.testing.assert_array_equal(a.errors["walking"], b.errors["walking"])
    with pytest.raises(ValueError, match="has 3 slots; it needs one per window \\(8\\)"):
        evaluate_protocol(zero_velocity, env=make_vector_env(3, protocol=True, **kwargs))

    torch.manual_seed(0)
    model = build_model(name, graph, size="tiny")
    pred = ModelPredictor(model, graph, venv.single_action_space)
    obs, _ = venv.reset(seed=0)
    pred.reset(8)
    seeds, actions = [], []
    task = venv.task
    for t in range(task.episode_length):
        if t < task.seed_frames:
            seeds.append({k: obs[obs_key("node", k)].copy() for k in graph.node_type_names})
        act = pred.act(obs)
        actions.append(act)
        obs, *_ = venv.step(act)
    seed_nodes = {k: torch.as_tensor(np.stack([s[k] for s in seeds])) for k in graph.node_type_names}
    mask = {k: torch.ones(8, len(graph.nodes_of_type(k)), dtype=torch.bool) for k in graph.node_type_names}
    model.eval()
    with torch.no_grad():
        _, preds, _ = forecast(model, seed_nodes, mask, task.horizon)
    for k in graph.node_type_names:
        env_preds = np.stack([a_[obs_key("node", k)] for a_ in actions[task.seed_frames - 1 :]])
        np.testing.assert_allclose(env_preds, preds[k].numpy(), rtol=1e-4, atol=1e-5)
