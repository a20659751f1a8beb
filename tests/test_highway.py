"""highway-env maneuver scenes: labels against what the vehicles did, no ego crash, stable slots, env contract."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

pytest.importorskip("highway_env")

import gymnasium as gym  # noqa: E402

import srnn_envs  # noqa: E402,F401  (registers the ids)
from srnn_envs.driving.data import MANEUVERS, load_maneuver_dataset  # noqa: E402
from srnn_envs.driving.highway import (  # noqa: E402
    HighwayConfig,
    HighwayScene,
    flat_feature_names,
    generate_dataset,
    generate_episode,
    highway_graph,
)
from srnn_envs.stgraph import obs_key  # noqa: E402

FAST = dict(vehicles=3, horizon=1.6, traffic=6, warmup_steps=1, lookahead=5.0)
LANE_WIDTH = 4.0  # highway-env's AbstractLane.DEFAULT_WIDTH


def _episodes(scenario: str, per_class: int, seed: int = 0, **kw):
    cfg = HighwayConfig(scenario=scenario, **{**FAST, **kw})
    scene = HighwayScene(cfg)
    rng = np.random.default_rng(seed)
    return cfg, [generate_episode(scene, m, rng) for m in cfg.classes for _ in range(per_class)]


@pytest.fixture(scope="module")
def highway_eps():
    return _episodes("highway", 2)


@pytest.fixture(scope="module")
def intersection_eps():
    return _episodes("intersection", 1)


def test_graph_layout():
    g = highway_graph(4)
    assert [len(g.nodes_of_type(t)) for t in ("ego", "vehicle", "road")] == [1, 4, 1]
    assert len(g.edges_of_type("ego-vehicle")) == 4
    assert len(g.edges_of_type("vehicle-vehicle")) == 6
    assert g.node_type("ego").classes == len(MANEUVERS)
    assert set(g.edge_types_of("ego")) == {"ego-vehicle", "ego-road", "ego/temporal"}
    assert "vehicle-vehicle" not in {e.name for e in highway_graph(1).edge_types}


def test_config_validation():
    with pytest.raises(ValueError, match="scenario"):
        HighwayConfig(scenario="roundabout")
    with pytest.raises(ValueError, match="whole number of simulation frames"):
        HighwayConfig(step_seconds=0.3)
    with pytest.raises(TypeError, match="unknown argument"):
        HighwayConfig.from_kwargs(vehicle=3)


def test_highway_labels_follow_the_lane_index_and_the_lateral_motion(highway_eps):
    cfg, eps = highway_eps
    step = cfg.step_seconds
    for ep in eps:
        track = ep.meta["track"]  # (time, x, y, heading, speed) over the whole simulated run
        dy = track[-1, 2] - track[0, 2]  # highway-env is y-down: left is -y
        lanes = ep.meta["end_lane"] - ep.meta["start_lane"]
        offset = [f[obs_key("node", "ego")][0, 2] for f in ep.frames]  # lateral offset in the lane (+ right)
        if ep.maneuver == "end_action":
            assert lanes == 0 and abs(dy) < 0.5
            np.testing.assert_allclose(ep.time_to_maneuver, (cfg.steps - np.arange(cfg.steps)) * step)
        elif ep.maneuver == "lchange":
            assert lanes == -1 and dy < -0.6 * LANE_WIDTH
            assert offset[-1] < offset[0] - 0.05  # the ego drifts left before its lane index changes
        else:
            assert ep.maneuver == "rchange"
            assert lanes == 1 and dy > 0.6 * LANE_WIDTH
            assert offset[-1] > offset[0] + 0.05
        assert ep.length == cfg.steps
        ttm = ep.time_to_maneuver
        assert np.all(ttm > 0) and ttm[-1] <= step + 1e-9
        np.testing.assert_allclose(np.diff(ttm), -step)
        # the window ends before the maneuver: every frame shows the ego still in its first lane
        roads = [f[obs_key("node", "road")][0, 1] for f in ep.frames]
        assert len(set(np.round(roads, 4))) == 1


def test_intersection_labels_follow_the_route_and_the_heading_change(intersection_eps):
    cfg, eps = intersection_eps
    seen = set()
    for ep in eps:
        track = ep.meta["track"]
        dh = (track[-1, 3] - track[0, 3] + np.pi) % (2 * np.pi) - np.pi  # y-down frame: right turns are +90 deg
        seen.add(ep.maneuver)
        expected = {"end_action": ("o2", 0.0), "lturn": ("o1", -np.pi / 2), "rturn": ("o3", np.pi / 2)}[ep.maneuver]
        assert ep.meta["exit"] == expected[0]
        assert abs(dh - expected[1]) < 0.35, (ep.maneuver, dh)
        offset = ep.frames[-1][obs_key("node", "ego")][0, 2]  # keeps to the turn's side of its lane (+ right)
        assert {"end_action": abs(offset) < 0.01, "lturn": offset < -0.02, "rturn": offset > 0.02}[ep.maneuver], offset
        dist = [f[obs_key("node", "road")][0, 5] for f in ep.frames]
        assert all(d > 0 for d in dist) and np.all(np.diff(dist) <= 1e-6)  # approaching, not yet inside
        assert np.all(ep.time_to_maneuver > 0)
    assert seen == {"end_action", "lturn", "rturn"}


def test_no_ego_crash_in_generated_episodes(highway_eps, intersection_eps):
    for _, eps in (highway_eps, intersection_eps):
        crashes = sum(ep.meta["rejected"].get("ego crashed", 0) for ep in eps)
        assert crashes <= len(eps) // 3  # the IDM ego and the gap check keep crashes rare; the rest are redrawn
        for ep in eps:
            assert ep.meta["retries"] < 10
            assert ep.meta["ego_crashed"] is False  # the scene at the end of the simulated run


def test_missing_highway_env_gives_a_clear_error(monkeypatch):
    import sys

    from srnn_envs.driving import highway

    monkeypatch.setitem(sys.modules, "highway_env", None)
    with pytest.raises(ImportError, match=r"install the highway extra"):
        highway.HighwayScene(HighwayConfig(**FAST))


def test_slots_are_stable_by_identity_and_masks_match():
    cfg = HighwayConfig(scenario="highway", vehicles=3, traffic=12)
    scene = HighwayScene(cfg)
    scene.reset(seed=3, initial_lane=1)
    prev = None
    g = scene.graph
    pairs = g.edges_of_type("vehicle-vehicle")
    slot = {n: i for i, n in enumerate(g.nodes_of_type("vehicle"))}
    changes = 0
    for step in range(25):
        if step:
            scene.advance()
        f = scene.observe()
        ids = f["slot_ids"]
        mask = f[obs_key("node_mask", "vehicle")].astype(bool)
        np.testing.assert_array_equal(mask, ids >= 0)
        assert len(set(ids[mask].tolist())) == mask.sum()  # one slot per vehicle
        assert np.all(f[obs_key("node", "vehicle")][~mask] == 0)
        np.testing.assert_array_equal(f[obs_key("edge_mask", "ego-vehicle")], mask)
        pm = np.array([mask[slot[a]] and mask[slot[b]] for a, b in pairs])
        np.testing.assert_array_equal(f[obs_key("edge_mask", "vehicle-vehicle")].astype(bool), pm)
        # the observed vehicles are the K nearest ones
        others = [v for v in scene.road.vehicles if v is not scene.ego]
        d = sorted(np.linalg.norm(v.position - scene.ego.position) for v in others)
        got = sorted(np.linalg.norm(v.position - scene.ego.position) for v in scene._slot_vehicle if v is not None)
        np.testing.assert_allclose(got, d[: len(got)])
        if prev is not None:
            for k, vid in enumerate(prev):
                if vid >= 0 and vid in ids:
                    assert ids[k] == vid  # a vehicle that stays observed keeps its slot
                    # its temporal edge joins its own features at t-1 and t
                    te = f[obs_key("edge", "vehicle/temporal")][k]
                    np.testing.assert_allclose(te[:7], prev_x[k])
                elif vid >= 0:
                    changes += 1
        prev, prev_x = ids.copy(), f[obs_key("node", "vehicle")].copy()
    assert not scene.crashed


def _check_env_quietly(env, checker):
    # allowed: the house layout uses unbounded (N, F) Box features and a [0, 1] probability action
    allowed = ("infinity", "unconventional shape", "symmetric and normalized Box action space")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        checker(env)
    bad = [str(w.message) for w in caught if not any(a in str(w.message) for a in allowed)]
    assert not bad, bad


@pytest.mark.parametrize("scenario", ["highway", "intersection"])
def test_check_env_gymnasium_and_sb3(scenario):
    from gymnasium.utils.env_checker import check_env

    env = gym.make("srnn/HighwayManeuver-v0", scenario=scenario, **FAST)
    _check_env_quietly(env.unwrapped, check_env)
    sb3 = pytest.importorskip("stable_baselines3.common.env_checker")
    _check_env_quietly(env.unwrapped, sb3.check_env)


def test_env_episode_contract_and_determinism():
    env = gym.make("srnn/HighwayManeuver-v0", scenario="highway", **FAST)
    assert env.unwrapped.stgraph == highway_graph(3)
    assert env.action_space.shape == (len(MANEUVERS),)

    def play(seed):
        obs, info = env.reset(seed=seed, options={"maneuver": "rchange"})
        out = [obs]
        labels, ttm, rewards = [], [], []
        done = False
        while not done:
            onehot = np.eye(len(MANEUVERS), dtype=np.float32)[info["label"] if "label" in info else 0]
            obs, r, term, trunc, info = env.step(onehot)
            out.append(obs)
            labels.append(info["label"])
            ttm.append(info["time_to_maneuver"])
            rewards.append(r)
            done = term or trunc
        return out, labels, ttm, rewards

    a, labels, ttm, rewards = play(7)
    b, *_ = play(7)
    assert len(a) == HighwayConfig(**FAST).steps + 1
    assert set(labels) == {MANEUVERS.index("rchange")}
    assert rewards == [1.0] * len(rewards)  # the one-hot of the label is a correct prediction
    assert np.all(np.diff(ttm) < 0)
    for x, y in zip(a, b):
        for k in x:
            np.testing.assert_array_equal(x[k], y[k])
    with pytest.raises(RuntimeError):
        env.step(np.ones(5, dtype=np.float32))
    with pytest.raises(ValueError, match="not a class"):
        gym.make("srnn/HighwayManeuver-v0", scenario="highway", maneuvers=["lturn"])


def test_sync_vector_env():
    venv = gym.vector.SyncVectorEnv([lambda: gym.make("srnn/HighwayManeuver-v0", **FAST) for _ in range(2)])
    obs, _ = venv.reset(seed=0)
    assert obs[obs_key("node", "vehicle")].shape == (2, 3, 7)
    steps = HighwayConfig(**FAST).steps
    # both sub-envs play T-step episodes in lockstep: T steps, then one autoreset step (NEXT_STEP), twice over
    for i in range(2 * (steps + 1)):
        obs, r, term, trunc, info = venv.step(venv.action_space.sample())
        assert r.shape == (2,) and obs[obs_key("node", "vehicle")].shape == (2, 3, 7)
        resetting = i % (steps + 1) == steps
        assert not trunc.any()
        np.testing.assert_array_equal(term, [i % (steps + 1) == steps - 1] * 2)
        assert ("time_to_maneuver" in info) == (not resetting)  # an autoreset step carries the reset info
        if resetting:
            np.testing.assert_array_equal(r, 0.0)
        else:
            assert info["time_to_maneuver"].shape == (2,) and np.all(info["time_to_maneuver"] > 0)
    venv.close()


def test_generate_and_load_round_trip(tmp_path):
    summary = generate_dataset(str(tmp_path), episodes=3, scenario="highway", seed=1, progress=False, **FAST)
    ds = load_maneuver_dataset(tmp_path)
    assert ds.class_counts() == {"end_action": 1, "lchange": 1, "rchange": 1, "lturn": 0, "rturn": 0}
    names, n_outside = flat_feature_names(3)
    assert list(ds.feature_names) == names and ds.n_outside == n_outside == 6 + 3 + 8 * 3
    assert ds.step_seconds == pytest.approx(0.8)
    assert all(x.shape == (HighwayConfig(**FAST).steps, len(names)) for x in ds.features)
    assert summary["class_counts"]["lchange"] == 1
    # the same seed writes the same data
    again = tmp_path / "again"
    generate_dataset(str(again), episodes=3, scenario="highway", seed=1, progress=False, **FAST)
    ds2 = load_maneuver_dataset(again)
    for x, y in zip(ds.features, ds2.features):
        np.testing.assert_array_equal(x, y)
