"""The env contract, driven by the registry: every id in ``srnn_envs.ENV_IDS`` is checked the same way.

For each id: gymnasium's and stable-baselines3's ``check_env`` with every warning either in the commented allow-list
below or a failure; seeded determinism (same seed, same trace; different seeds, different traces);
``env.unwrapped.stgraph``; observations that match the space and the graph; the native vector env (batch shapes,
NEXT_STEP autoreset with ``info["_reset"]``, a one-slot vector env replaying the single env across an autoreset).
Task envs whose module has not been written yet are skipped ("env module not landed") and are covered as soon as
their module imports. Last, on the synthetic task: a trained S-RNN played through ModelPredictor with its recurrent
state beats the same model with its state cleared every step.
"""

from __future__ import annotations

import copy
import importlib
import re
import warnings
from typing import Any, Callable

import gymnasium
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.utils.env_checker import check_env as gym_check_env
from gymnasium.vector.utils import concatenate, create_empty_array

import srnn_envs
from srnn_envs.stgraph import STGraph, obs_key

#: Small configurations so every id checks in well under a second; ids not listed use their registered defaults
#: (which must be the synthetic source: the data-root variables are cleared below).
SMALL_KWARGS: dict[str, dict[str, Any]] = {
    "srnn/SyntheticCoupled-v0": {"sequences": 8, "length": 12},
    "srnn/MocapForecast-v0": {"seed_frames": 5, "horizon": 5, "synthetic_frames": 400},  # 9-step episodes
    "srnn/HighwayManeuver-v0": {"traffic": 4},  # a live simulation: fewer vehicles to simulate per step
}
#: The variables that point a task at its real data; cleared so every env runs on its synthetic source, offline.
from srnn_envs.sources import DATA_ROOT_VARIABLES

DATA_ENV_VARS = tuple(DATA_ROOT_VARIABLES.values())

#: Warnings that are acceptable, each with why. Anything else the checkers (or the passive checker of
#: gymnasium.make) emit fails the test.
ALLOWED_WARNINGS: tuple[tuple[str, str], ...] = (
    # gymnasium: features are unbounded reals (normalised exp-map angles, positions, sums of edge features) and a
    # regression action is an unbounded prediction of them; a finite bound would be a made-up number.
    (r"A Box observation space minimum value is -infinity", "unbounded real-valued node/edge features"),
    (r"A Box observation space maximum value is infinity", "unbounded real-valued node/edge features"),
    (r"A Box action space minimum value is -infinity", "a regression action predicts unbounded features"),
    (r"A Box action space maximum value is infinity", "a regression action predicts unbounded features"),
    # stable-baselines3: the action is one prediction per node type (a Dict); these envs are played by predictors
    # (srnn_models.predictor), while the observation Dict is what SB3's MultiInputPolicy accepts.
    (r"The action space is not based off a numpy array", "Dict action: one prediction per node type"),
    # stable-baselines3: the maneuver envs' action is a probability per maneuver, Box(0, 1, (classes,)); it is a
    # forecast scored against the label, not a control, so rescaling it to [-1, 1] would change its meaning.
    (r"We recommend you to use a symmetric and normalized Box action space", "probability-vector action in [0, 1]"),
    # stable-baselines3: node/edge features are (N, F) per type, neither an image nor a vector; MultiInputPolicy
    # flattens each key, and keeping the node axis is what the S-RNN reads.
    (r"has an unconventional shape \(neither an image, nor a 1D vector\)", "(N, F) node/edge feature Boxes"),
)


def unexplained(records: list[warnings.WarningMessage]) -> list[str]:
    return [
        f"{r.category.__name__}: {r.message}"
        for r in records
        if not any(re.search(pattern, str(r.message)) for pattern, _ in ALLOWED_WARNINGS)
    ]


@pytest.fixture(autouse=True)
def _synthetic_sources(monkeypatch):
    for name in DATA_ENV_VARS:
        monkeypatch.delenv(name, raising=False)


def require_landed(env_id: str, vector: bool = False) -> None:
    """Skip when the id's entry module is not in the tree yet (a task issue still being written)."""
    spec = gymnasium.spec(env_id)
    entry = spec.vector_entry_point if vector else spec.entry_point
    if not isinstance(entry, str):
        return
    module, _, attr = entry.partition(":")
    try:
        loaded = importlib.import_module(module)
    except ModuleNotFoundError as err:
        # only the entry module itself (or its package) missing means "not landed"; a missing dependency is an error
        if err.name and (module == err.name or module.startswith(err.name + ".")):
            pytest.skip(f"env module not landed: {module}")
        raise
    if attr and not hasattr(loaded, attr):  # the module is being written and has no entry point yet
        pytest.skip(f"env module not landed: {module} has no {attr} yet")


def make(env_id: str, **kwargs: Any) -> gymnasium.Env:
    require_landed(env_id)
    return gymnasium.make(env_id, **{**SMALL_KWARGS.get(env_id, {}), **kwargs})


def make_vec(env_id: str, num_envs: int, **kwargs: Any) -> gymnasium.vector.VectorEnv:
    require_landed(env_id, vector=True)
    return gymnasium.make_vec(
        env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **{**SMALL_KWARGS.get(env_id, {}), **kwargs}
    )


VECTOR_IDS = [i for i in srnn_envs.ENV_IDS if gymnasium.spec(i).vector_entry_point is not None]


def assert_same(a: Any, b: Any, where: str = "") -> None:
    """Exact equality of nested dicts / sequences / arrays / scalars."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), f"{where}: keys {sorted(a)} != {sorted(b)}"
        for k in a:
            assert_same(a[k], b[k], f"{where}[{k!r}]")
    elif isinstance(a, (np.ndarray, np.generic)) or isinstance(b, (np.ndarray, np.generic)):
        assert np.array_equal(np.asarray(a), np.asarray(b)), f"{where}: arrays differ"
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), f"{where}: lengths differ"
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same(x, y, f"{where}[{i}]")
    else:
        assert a == b, f"{where}: {a!r} != {b!r}"


def play(env: gymnasium.Env, seed: int, steps: int, action_seed: int = 0, max_steps: int = 300) -> list[tuple]:
    """A trace from ``reset(seed=seed)``: at least ``steps`` steps and at least one unseeded reset after an episode
    end (at most ``max_steps`` steps)."""
    env.action_space.seed(action_seed)
    obs, info = env.reset(seed=seed)
    trace: list[tuple] = [("reset", obs, info)]
    n = resets = 0
    while n < steps or (resets == 0 and n < max_steps):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        trace.append(("step", obs, reward, terminated, truncated, info))
        n += 1
        if terminated or truncated:
            obs, info = env.reset()
            trace.append(("reset", obs, info))
            resets += 1
    assert resets, f"no episode ended within {max_steps} steps"
    return trace


# ------------------------------------------------------------------------------------------- the checkers
@pytest.mark.parametrize("env_id", srnn_envs.ENV_IDS)
def test_env_checkers_pass_with_no_unexplained_warning(env_id):
    sb3_check_env = pytest.importorskip("stable_baselines3.common.env_checker", reason="needs the sb3 extra").check_env

    with warnings.catch_warnings(record=True) as records:
        warnings.simplefilter("always")
        env = make(env_id)
        gym_check_env(env.unwrapped)
        sb3_check_env(env.unwrapped)
        # the passive checker that gymnasium.make wraps around the env sees a reset and a step too
        env.reset(seed=0)
        env.step(env.action_space.sample())
        env.close()
    bad = unexplained(records)
    assert not bad, f"{env_id}: warnings outside the allow-list of tests/test_envs.py:\n" + "\n".join(bad)


def test_allow_list_does_not_hide_other_warnings():
    with warnings.catch_warnings(record=True) as records:
        warnings.simplefilter("always")
        warnings.warn("A Box observation space minimum value is -infinity. This is probably too low.")
        warnings.warn("The obs returned by the `step()` method is not within the observation space.")
    assert unexplained(records) == ["UserWarning: The obs returned by the `step()` method is not within the observation space."]


# ------------------------------------------------------------------------------------------- determinism
@pytest.mark.parametrize("env_id", srnn_envs.ENV_IDS)
def test_seeded_determinism(env_id):
    steps = 5  # play() goes on to the first episode end and an unseeded reset
    first = play(make(env_id), seed=3, steps=steps)
    again = play(make(env_id), seed=3, steps=steps)
    assert_same(first, again, f"{env_id} seed 3")
    other = play(make(env_id), seed=4, steps=steps)
    with pytest.raises(AssertionError):
        assert_same(first, other, f"{env_id} seed 3 vs 4")


# ------------------------------------------------------------------------------------------- graph and spaces
@pytest.mark.parametrize("env_id", srnn_envs.ENV_IDS)
def test_stgraph_and_observations_match_the_space(env_id):
    env = make(env_id)
    graph = env.unwrapped.stgraph
    assert isinstance(graph, STGraph)
    space = env.observation_space
    assert isinstance(space, spaces.Dict)
    # the graph's features are in the observation with the graph's shapes
    for t in graph.node_types:
        n = len(graph.nodes_of_type(t.name))
        assert space[obs_key("node", t.name)].shape == (n, t.features), t.name
        assert space[obs_key("node_mask", t.name)].shape == (n,), t.name
    for e in graph.edge_types:
        m = len(graph.edges_of_type(e.name))
        assert space[obs_key("edge", e.name)].shape == (m, e.features), e.name
        assert space[obs_key("edge_mask", e.name)].shape == (m,), e.name
    assert all(isinstance(s, (spaces.Box, spaces.MultiBinary, spaces.Discrete, spaces.MultiDiscrete))
               for s in space.spaces.values()), "fixed-shape spaces only (vector envs and SB3 accept them)"

    def check(obs, when):
        assert obs.keys() == space.spaces.keys(), when
        for k, v in obs.items():
            assert isinstance(v, np.ndarray), f"{when}: {k} is a {type(v).__name__}"
            assert v.shape == space[k].shape and v.dtype == space[k].dtype, f"{when}: {k} {v.shape} {v.dtype}"
        assert space.contains(obs), when

    env.action_space.seed(0)
    obs, _ = env.reset(seed=0)
    check(obs, "reset")
    for i in range(10):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        check(obs, f"step {i}")
        assert np.isfinite(reward)
        if terminated or truncated:
            break


# ------------------------------------------------------------------------------------------- vector env
@pytest.mark.parametrize("env_id", VECTOR_IDS)
def test_vector_env_batches_and_autoresets(env_id):
    B = 4
    venv = make_vec(env_id, B)
    assert isinstance(venv, gymnasium.vector.VectorEnv) and venv.num_envs == B
    assert isinstance(venv.unwrapped.stgraph, STGraph)
    single = venv.single_observation_space
    venv.action_space.seed(0)
    obs, _ = venv.reset(seed=0)

    def check(obs, when):
        assert obs.keys() == single.spaces.keys(), when
        for k, v in obs.items():
            assert v.shape == (B,) + single[k].shape, f"{when}: {k} {v.shape}"
            for b in range(B):
                assert single[k].contains(v[b].astype(single[k].dtype)), f"{when}: slot {b} of {k}"

    check(obs, "reset")
    pending = np.zeros(B, dtype=bool)  # slots whose episode ended on the previous step
    resets_seen = 0
    for i in range(400):
        obs, reward, terminated, truncated, info = venv.step(venv.action_space.sample())
        check(obs, f"step {i}")
        assert reward.shape == terminated.shape == truncated.shape == (B,)
        assert terminated.dtype == truncated.dtype == np.bool_
        reset = np.asarray(info["_reset"])
        assert reset.shape == (B,) and reset.dtype == np.bool_
        # NEXT_STEP autoreset: exactly the slots that ended last step reset now, with reward 0 and not done
        assert np.array_equal(reset, pending), f"step {i}: _reset {reset} after ends {pending}"
        assert np.all(reward[reset] == 0) and not np.any(terminated[reset] | truncated[reset])
        # Gymnasium's vector-info masks: a resetting slot took no step, so its step entries are masked out
        for k in [k for k in info if not k.startswith("_") and k not in ("sequence", "start")]:
            assert np.array_equal(info[f"_{k}"], ~reset), f"step {i}: mask of info[{k!r}]"
        assert np.array_equal(info["_sequence"], reset) and np.array_equal(info["_start"], reset)
        resets_seen += int(reset.sum())
        pending = terminated | truncated
        if resets_seen >= 2:
            break
    assert resets_seen >= 2, f"{env_id}: no autoreset within 400 steps"
    venv.close()


@pytest.mark.parametrize("env_id", VECTOR_IDS)
def test_one_slot_vector_env_replays_the_single_env(env_id):
    """Same seed, same actions: a one-slot vector env equals the single env, across an autoreset."""
    env = make(env_id)
    venv = make_vec(env_id, 1)
    limit = env.spec.max_episode_steps  # gymnasium.make's TimeLimit; the native vector env never truncates
    env.action_space.seed(0)
    obs, _ = env.reset(seed=5)
    vobs, _ = venv.reset(seed=5)
    ended, resets, after, t = False, 0, 0, 0
    for i in range(400):
        action = env.action_space.sample()
        batched = concatenate(env.action_space, [action], create_empty_array(env.action_space, 1))
        vobs, vreward, vterm, vtrunc, vinfo = venv.step(batched)
        if ended:  # the single env resets where the vector env autoresets (that step's action is ignored)
            assert vinfo["_reset"][0] and vinfo["_sequence"][0]
            obs, reset_info = env.reset()
            if "sequence" in reset_info:  # the autoreset step reports the new episode as reset() does
                assert vinfo["sequence"][0] == reset_info["sequence"]
            resets += 1
            ended, t = False, 0
        else:
            assert not vinfo["_reset"][0]
            obs, reward, terminated, truncated, _ = env.step(action)
            t += 1
            assert vreward[0] == pytest.approx(reward, rel=1e-6, abs=1e-9)
            assert bool(vterm[0]) == terminated and not vtrunc[0], f"step {i}"
            # the TimeLimit of a fixed-length id marks the last step (where the env terminates) truncated too
            assert truncated == (limit is not None and t >= limit), f"step {i}"
            ended = terminated or truncated
        for k in obs:
            np.testing.assert_array_equal(vobs[k][0], obs[k], err_msg=f"step {i}: {k}")
        after += resets > 0
        if after > 3:  # a few steps into the second episode
            break
    assert resets >= 1, f"{env_id}: no episode ended within 400 steps"


def test_vector_slot_zero_matches_the_single_env_on_the_synthetic_task():
    # each slot draws its episode in order from one generator, so with B slots slot 0's first episode is the single
    # env's (a task that draws more per slot in on_reset would not keep this; the synthetic one draws nothing)
    env_id = "srnn/SyntheticCoupled-v0"
    env, venv = make(env_id), make_vec(env_id, 4)
    obs, info = env.reset(seed=11)
    vobs, vinfo = venv.reset(seed=11)
    assert vinfo["sequence"][0] == info["sequence"]
    for _ in range(info["length"]):
        for k in obs:
            np.testing.assert_array_equal(vobs[k][0], obs[k])
        action = {k: np.zeros(s.shape, s.dtype) for k, s in env.action_space.spaces.items()}
        obs, reward, *_ = env.step(action)
        vobs, vreward, *_ = venv.step({k: np.stack([v] * 4) for k, v in action.items()})
        assert vreward[0] == pytest.approx(reward)


# ------------------------------------------------------------------------------------------- per-slot episodes
class ObservationPolicy:
    """A deterministic predictor that answers a batch row by row exactly as it answers one observation
    (elementwise numpy only: no reduction whose order could depend on the batch): regression Boxes from the
    observed features of the same key, labels from a node's first feature, maneuver probabilities from the
    inside features."""

    def __init__(self, action_space: spaces.Space) -> None:
        self.action_space = action_space

    def reset(self, num_envs: int = 1) -> None:
        pass

    def act(self, obs: dict[str, np.ndarray]) -> Any:
        if isinstance(self.action_space, spaces.MultiDiscrete):  # flat labels: from the human node's first feature
            x = np.abs(obs["node:human"][..., 0, :1] * 1000).astype(np.int64)
            return (x + np.arange(self.action_space.nvec.size)) % self.action_space.nvec
        if not isinstance(self.action_space, spaces.Dict):
            # probabilities in [0.01, 0.99]: the maneuver envs reject a value outside [0, 1]
            return (0.98 * np.tanh(np.abs(obs["node:inside"][..., 0, :5])) + 0.01).astype(np.float32)
        action = {}
        for key, sp in self.action_space.spaces.items():
            x = obs[key] if key in obs else obs[key.rsplit(":", 1)[0]]  # a ":next" label reads its node's features
            if isinstance(sp, spaces.MultiDiscrete):
                action[key] = np.abs(x[..., 0] * 1000).astype(np.int64) % int(sp.nvec.flat[0])
            else:
                action[key] = (0.5 * x + 0.25).astype(np.float32)
        return action


def assert_same_tree(a: Any, b: Any, where: str) -> None:
    if isinstance(a, dict):
        assert a.keys() == b.keys(), f"{where}: keys {sorted(a)} != {sorted(b)}"
        for k in a:
            assert_same_tree(a[k], b[k], f"{where}/{k}")
        return
    assert type(a) is type(b), f"{where}: {type(a).__name__} != {type(b).__name__}"
    if isinstance(a, (np.ndarray, np.generic)):
        assert a.dtype == b.dtype, f"{where}: {a.dtype} != {b.dtype}"
    np.testing.assert_array_equal(a, b, err_msg=where)


@pytest.mark.parametrize("env_id, kwargs, batch", [
    ("srnn/ActivityAnticipation-v0", {"mode": "multitask"}, 7),  # videos of different lengths, 3 waves
    ("srnn/ActivityAnticipation-v0", {"mode": "anticipation", "action_format": "flat"}, None),
    ("srnn/ManeuverAnticipation-v0", {"split": "test"}, None),
    ("srnn/GraphSequence-v0", {"seed_frames": 4, "horizon": 3}, 5),  # closed loop
])
def test_vector_play_of_the_sequences_equals_single_play(env_id, kwargs, batch):
    """rollout_sequences_vector (the native vector env, reset(options={"sequences": [...]})) gives episode by
    episode what the single env gives for the same episode: reset info, actions, rewards, infos (types too)."""
    from srnn_models.predictor import rollout, rollout_sequences, rollout_sequences_vector

    env = make(env_id, **kwargs)
    policy = ObservationPolicy(env.action_space)
    played = rollout_sequences_vector(env, policy, batch=batch)
    task = env.unwrapped.task
    assert [ep.reset_info["sequence"] for ep in played] == list(range(len(task.bank)))
    if "start" in task.slot_option_lists.values():  # a window task draws the start: replay the vector env's
        single = [rollout(env, policy, 1, options={"sequence": ep.reset_info["sequence"],
                                                   "start": ep.reset_info["start"]})[0] for ep in played]
    else:
        single = rollout_sequences(env, policy)
    for i, (a, b) in enumerate(zip(single, played)):
        assert_same_tree(a.reset_info, b.reset_info, f"episode {i} reset info")
        assert len(a.infos) == len(b.infos) == a.reset_info["length"]
        assert a.rewards == b.rewards, f"episode {i}"
        for t, (x, y) in enumerate(zip(a.infos, b.infos)):
            assert_same_tree(x, y, f"episode {i} step {t} info")
        for t, (x, y) in enumerate(zip(a.actions, b.actions)):
            assert_same_tree({"a": x}, {"a": y}, f"episode {i} step {t} action")


def test_per_slot_reset_options():
    venv = make_vec("srnn/SyntheticCoupled-v0", 3)
    obs, info = venv.reset(seed=0, options={"sequences": [5, 2, 5]})
    assert info["sequence"].tolist() == [5, 2, 5]
    assert venv.unwrapped.episode_info(1)["sequence"] == 2
    env = make("srnn/SyntheticCoupled-v0")
    single, _ = env.reset(options={"sequence": 2})
    for k in single:
        np.testing.assert_array_equal(obs[k][1], single[k])
    with pytest.raises(ValueError, match="one entry per slot"):
        venv.reset(options={"sequences": [1, 2]})
    with pytest.raises(ValueError, match="not both"):
        venv.reset(options={"sequences": [1, 2, 3], "sequence": 1})
    with pytest.raises(ValueError, match="out of range"):
        venv.reset(options={"sequences": [1, 2, 99]})
    gvenv = make_vec("srnn/GraphSequence-v0", 2, seed_frames=3, horizon=2)
    _, ginfo = gvenv.reset(options={"sequences": [1, 0], "starts": [2, 0]})
    assert ginfo["sequence"].tolist() == [1, 0] and ginfo["start"].tolist() == [2, 0]


# ------------------------------------------------------------------------------------------- action_format="flat"
#: highway-env scenes small enough for a few PPO rollouts (each reset simulates an episode)
PPO_KWARGS: dict[str, dict[str, Any]] = {
    "srnn/HighwayManeuver-v0": dict(vehicles=2, horizon=4.0, traffic=3, warmup_steps=1, lookahead=3.0),
}
#: the ids whose action is a probability per class (Box [0, 1], a positive sum)
PROBABILITY_ACTION_IDS = ("srnn/ManeuverAnticipation-v0", "srnn/HighwayManeuver-v0")
DICT_ACTION_IDS = ["srnn/SyntheticCoupled-v0", "srnn/MocapForecast-v0", "srnn/ActivityAnticipation-v0",
                   "srnn/GraphSequence-v0"]


def unflatten_action(task, flat: np.ndarray) -> dict:
    """The flat layout -> a dict action; in a Box that also carries labels, a label is the argmax of its scores."""
    mixed = isinstance(task.action_space, spaces.Box) and any(
        isinstance(sp, spaces.MultiDiscrete) for _, sp in task.action_parts())
    out, i = {}, 0
    for k, sp in task.action_parts():
        n = int(np.prod(sp.shape))
        if mixed and isinstance(sp, spaces.MultiDiscrete):
            C = int(sp.nvec.flat[0])
            out[k] = flat[..., i : i + n * C].reshape(flat.shape[:-1] + sp.shape + (C,)).argmax(axis=-1)
            i += n * C
        else:
            out[k] = flat[..., i : i + n].reshape(flat.shape[:-1] + sp.shape)
            i += n
    assert i == flat.shape[-1]
    return out


def test_every_registered_id_is_covered_by_the_flat_action_tests():
    native_flat = {i for i in srnn_envs.ENV_IDS if not isinstance(make(i).action_space, spaces.Dict)}
    assert set(DICT_ACTION_IDS) | native_flat == set(srnn_envs.ENV_IDS)


@pytest.mark.parametrize("env_id", DICT_ACTION_IDS)
def test_flat_actions_score_like_dict_actions(env_id):
    """Same seed, the same values as a dict and as the flat array: identical traces, single and vector."""
    kwargs = SMALL_KWARGS.get(env_id, {})
    require_landed(env_id)
    dict_env = gymnasium.make(env_id, **kwargs)
    flat_env = gymnasium.make(env_id, action_format="flat", **kwargs)
    assert isinstance(dict_env.action_space, spaces.Dict)
    assert isinstance(flat_env.action_space, (spaces.Box, spaces.MultiDiscrete)) and len(flat_env.action_space.shape) == 1
    task = flat_env.unwrapped.task
    flat_env.action_space.seed(0)
    first, second = dict_env.reset(seed=2), flat_env.reset(seed=2)
    assert_same(first, second, "reset")
    for i in range(25):
        flat = flat_env.action_space.sample()
        action = unflatten_action(task, flat)
        assert dict_env.action_space.contains(action)
        a, b = dict_env.step(action), flat_env.step(flat)
        assert_same(a, b, f"step {i}")
        if a[2] or a[3]:
            assert_same(dict_env.reset(), flat_env.reset(), f"reset after step {i}")
    with pytest.raises(ValueError, match="flat action: expected"):
        flat_env.step(flat[:-1])
    with pytest.raises(ValueError, match="expected one flat array"):
        flat_env.step(action)
    venv = make_vec(env_id, 3)
    fvenv = gymnasium.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point", action_format="flat", **kwargs)
    assert_same(venv.reset(seed=1), fvenv.reset(seed=1), "vector reset")
    fvenv.action_space.seed(0)
    for i in range(10):
        flat = fvenv.action_space.sample()  # (3, K)
        assert_same(venv.step(unflatten_action(task, flat)), fvenv.step(flat), f"vector step {i}")


@pytest.mark.parametrize("env_id", srnn_envs.ENV_IDS)
def test_ppo_multi_input_policy_trains_on_the_flat_action_format(env_id):
    """stable-baselines3's PPO with MultiInputPolicy on every registered id: two rollouts, two updates. No adapter,
    except on the maneuver envs: their action is a probability vector, and PPO's Gaussian actions clipped to the
    Box [0, 1] can be all zero, which the env rejects (it predicts nothing); there PPO chooses one maneuver
    (``ManeuverChoice``: Discrete(5), the env receives its one-hot), as the ``ppo`` predictor does."""
    sb3 = pytest.importorskip("stable_baselines3", reason="needs the sb3 extra")
    torch = pytest.importorskip("torch")
    require_landed(env_id)
    env = gymnasium.make(env_id, action_format="flat", **PPO_KWARGS.get(env_id, SMALL_KWARGS.get(env_id, {})))
    if env_id in PROBABILITY_ACTION_IDS:
        from srnn_models.sb3_predictor import ManeuverChoice

        env = ManeuverChoice(env)
    torch.manual_seed(0)
    model = sb3.PPO("MultiInputPolicy", env, n_steps=16, batch_size=16, n_epochs=1, seed=0, device="cpu",
                    policy_kwargs={"net_arch": [16]})
    before = [p.detach().clone() for p in model.policy.parameters()]
    model.learn(total_timesteps=32)
    assert model.num_timesteps == 32 and model._n_updates == 2
    assert any(not torch.equal(a, b) for a, b in zip(before, model.policy.parameters())), "PPO changed no parameter"
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert env.action_space.contains(np.asarray(action, dtype=env.action_space.dtype))


# ------------------------------------------------------------------------------------------- Gymnasium conventions
def valid_action(env: gymnasium.Env) -> Any:
    """A sample of the action space (every sample is a valid action: labels in range, finite values, and for the
    maneuver envs probabilities in [0, 1] whose sum is positive unless all five uniform draws are 0)."""
    return env.action_space.sample()


@pytest.mark.parametrize("env_id", srnn_envs.ENV_IDS)
def test_render_rgb_array_shows_the_step(env_id):
    """Every id renders ``rgb_array``: (H, W, 3) uint8, not blank, one size all episode, a new picture each step."""
    require_landed(env_id)
    env = gymnasium.make(env_id, render_mode="rgb_array", **SMALL_KWARGS.get(env_id, {}))
    assert "rgb_array" in env.metadata["render_modes"] and env.render_mode == "rgb_array"
    env.action_space.seed(0)
    env.reset(seed=0)
    frames = [env.render()]
    for _ in range(2):
        env.step(valid_action(env))
        frames.append(env.render())
    for i, f in enumerate(frames):
        assert isinstance(f, np.ndarray) and f.dtype == np.uint8 and f.ndim == 3 and f.shape[2] == 3, (i, type(f))
        assert f.shape == frames[0].shape, f"picture {i}: {f.shape} != {frames[0].shape}"
        _, counts = np.unique(f.reshape(-1, 3), axis=0, return_counts=True)
        assert len(counts) >= 3 and counts.max() < 0.99 * counts.sum(), f"picture {i} is (nearly) blank"
    for i in range(2):
        assert not np.array_equal(frames[i], frames[i + 1]), f"{env_id}: the picture did not change at step {i + 1}"
    # without a render mode nothing is drawn, as Gymnasium's API says
    plain = make(env_id)
    plain.reset(seed=0)
    assert plain.render() is None


@pytest.mark.parametrize("env_id", VECTOR_IDS)
def test_native_vector_env_refuses_a_render_mode(env_id):
    require_landed(env_id, vector=True)
    with pytest.raises(ValueError, match="native vector env does not render"):
        gymnasium.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point", render_mode="rgb_array",
                           **SMALL_KWARGS.get(env_id, {}))


@pytest.mark.parametrize("env_id", srnn_envs.ENV_IDS)
def test_max_episode_steps_is_set_exactly_where_the_episode_length_is_fixed(env_id):
    """``spec.max_episode_steps`` is the episode length of the registered defaults where every episode has that
    length; None where the data decide (videos of different lengths, a maneuver data set's sequences)."""
    require_landed(env_id)
    limit = gymnasium.spec(env_id).max_episode_steps
    assert limit == srnn_envs.EPISODE_STEPS.get(env_id)
    env = gymnasium.make(env_id)  # the registered defaults
    env.action_space.seed(0)
    lengths = []
    for episode in range(2 if limit is not None else 4):
        env.reset(seed=episode)
        n, done = 0, False
        while not done:
            _, _, terminated, truncated, _ = env.step(valid_action(env))
            n += 1
            done = terminated or truncated
            if limit is not None:  # the env terminates at the limit; TimeLimit marks that same step truncated
                assert terminated == truncated == (n == limit), (n, terminated, truncated)
        lengths.append(n)
    if limit is not None:
        assert lengths == [limit] * len(lengths)
    elif env_id == "srnn/ActivityAnticipation-v0":
        assert len(set(lengths)) > 1, lengths  # videos differ in length: no fixed limit to give
    with pytest.raises(ValueError, match="max_episode_steps=3: .* episodes have"):
        if limit is None or gymnasium.spec(env_id).vector_entry_point is None:
            raise ValueError("max_episode_steps=3: (no native vector env) episodes have")
        gymnasium.make_vec(env_id, num_envs=1, vectorization_mode="vector_entry_point", max_episode_steps=3)


def test_sync_and_native_vector_envs_seed_their_slots_differently_as_documented():
    """Same seed, different streams, by design (README, Environments): ``SyncVectorEnv`` resets sub-env i with
    seed + i (each its own generator, Gymnasium's rule); the native vector env draws every slot's episode, in slot
    order, from one generator seeded with the seed. Slot 0 is the single env with that seed in both."""
    from gymnasium.utils import seeding

    env_id, B, seed = "srnn/SyntheticCoupled-v0", 3, 7
    kwargs = SMALL_KWARGS[env_id]
    sync = gymnasium.make_vec(env_id, num_envs=B, vectorization_mode="sync", **kwargs)
    native = make_vec(env_id, B)
    _, sync_info = sync.reset(seed=seed)
    _, native_info = native.reset(seed=seed)
    singles = [make(env_id).reset(seed=seed + i)[1]["sequence"] for i in range(B)]
    assert list(sync_info["sequence"]) == singles
    rng, _ = seeding.np_random(seed)
    n = len(native.unwrapped.task.bank)
    assert list(native_info["sequence"]) == [int(rng.integers(n)) for _ in range(B)]
    assert native_info["sequence"][0] == singles[0]
    assert list(native_info["sequence"]) != singles  # the documented difference, for this seed


def test_module_qualified_id_makes_an_env_without_importing_the_package(tmp_path):
    """Gymnasium 1.x does not load the distribution's ``gymnasium.envs`` entry point: a bare ``srnn/`` id needs
    ``import srnn_envs`` first; ``"srnn_envs:srnn/..."`` (README, env docstrings) imports it itself."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    code = (
        "import gymnasium\n"
        "try:\n"
        "    gymnasium.make('srnn/SyntheticCoupled-v0')\n"
        "except gymnasium.error.NamespaceNotFound as err:\n"
        "    print('bare id:', err)\n"
        "env = gymnasium.make('srnn_envs:srnn/SyntheticCoupled-v0')\n"
        "venv = gymnasium.make_vec('srnn_envs:srnn/SyntheticCoupled-v0', num_envs=2, vectorization_mode='vector_entry_point')\n"
        "print('qualified:', env.spec.id, env.spec.max_episode_steps, venv.num_envs)\n"
    )
    repo = str(Path(__file__).resolve().parents[1])
    run = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120,
                         env={**os.environ, "PYTHONPATH": repo})
    assert run.returncode == 0, run.stderr
    assert "bare id: Namespace srnn not found" in run.stdout
    assert "qualified: srnn/SyntheticCoupled-v0 40 2" in run.stdout


# ------------------------------------------------------------------------------------------- recurrent state matters
def test_recurrent_state_carries_information_on_the_synthetic_task():
    """A briefly trained tiny S-RNN with its state beats the same model with its state cleared at every step."""
    torch = pytest.importorskip("torch")
    from srnn_envs.batches import stack_sequences
    from srnn_envs.synthetic import generate_coupled_sequences, synthetic_graph
    from srnn_models.predictor import MemorylessPredictor, ModelPredictor, rollout
    from srnn_models.sizes import srnn_config
    from srnn_models.srnn import StructuralRNN
    from srnn_models.train import TrainConfig, Trainer

    graph = synthetic_graph(3)
    pool = generate_coupled_sequences(graph, 48, 24, seed=101)  # training data: not the env's sequences (seed 0)

    def sample(rng: np.random.Generator, noise: float):
        return stack_sequences([pool[i] for i in rng.choice(len(pool), size=16, replace=False)])

    torch.manual_seed(0)
    model = StructuralRNN.from_stgraph(graph, srnn_config("graph", "tiny"))
    Trainer(model, TrainConfig(iterations=40, optimizer="adam", lr=1e-2, bptt=0, progress=False), sample).fit()

    env = gymnasium.make("srnn/SyntheticCoupled-v0", sequences=12, length=24)
    assert env.unwrapped.stgraph.to_dict() == graph.to_dict()
    with_state = ModelPredictor(model, graph, env.action_space)
    scores = {}
    for name, predictor in (("state", with_state), ("memoryless", MemorylessPredictor(with_state))):
        episodes = rollout(env, predictor, episodes=6, seed=0)
        scores[name] = float(np.mean([np.mean(ep.rewards) for ep in episodes]))  # mean negative MSE per step
    # deterministic (seeded data, parameters and episodes); measured: -0.035 with state, -0.140 memoryless (an
    # untrained model scores -1.33 both ways, so the gap is what training the recurrent state bought)
    assert scores["state"] > scores["memoryless"] + 0.05, scores
    assert scores["memoryless"] < 2.0 * scores["state"], scores  # at least twice the per-step MSE


@pytest.mark.parametrize("env_id", srnn_envs.ENV_IDS)
def test_returned_observations_are_the_users(env_id):
    """Observations (and step infos) kept over two episodes of the same sequence never change, share no memory
    with each other, and writing into one changes nothing the env shows later (the single env hands out row views
    of an episode copy, so this is what the copy must guarantee)."""
    from gymnasium.utils.passive_env_checker import data_shares_objects

    def episode(env: gymnasium.Env) -> list[tuple[dict, dict]]:
        env.action_space.seed(3)
        out = [env.reset(seed=11)]
        for _ in range(300):
            obs, _, terminated, truncated, info = env.step(env.action_space.sample())
            out.append((obs, info))
            if terminated or truncated:
                return out
        raise AssertionError("no episode end within 300 steps")

    env = make(env_id)
    first = episode(env)
    snapshot = copy.deepcopy(first)
    for obs, _ in first:  # scribble over everything the user holds
        for v in obs.values():
            if v.dtype.kind in "fiu" and v.flags.writeable:
                v[...] = 7
    second = episode(env)  # the same seed: the same sequence and actions
    assert_same([o for o, _ in second], [o for o, _ in snapshot[: len(second)]], "replayed observations")
    kept = [o for o, _ in first] + [o for o, _ in second]
    for i in range(len(kept)):
        for j in range(i + 1, min(len(kept), i + 4)):
            assert not data_shares_objects(kept[i], kept[j]), f"observations {i} and {j} share memory"
    assert not data_shares_objects(second[-1][0], second[-2][0]), "the final observation shares the previous one's"
