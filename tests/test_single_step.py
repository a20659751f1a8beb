"""The single env's step shortcuts (issue 12) give what the batched path gives, and keep a returned observation as
the user's: recycled episode tables (also across copy.deepcopy and pickle), the one-slot maneuver probabilities,
the small-label range check, the regression finiteness checked by the reward."""

from __future__ import annotations

import copy

import numpy as np
import pytest

import gymnasium

import srnn_envs  # noqa: F401  (registers the ids)
from srnn_envs.actions import check_labels, check_probabilities
from srnn_envs.driving.env import one_slot_probabilities
from srnn_envs.driving.metrics import normalize_probabilities
from srnn_envs.sources import DATA_ROOT_VARIABLES

SYNTHETIC = "srnn/SyntheticCoupled-v0"
MOCAP = "srnn/MocapForecast-v0"
MOCAP_SHORT = {"seed_frames": 5, "horizon": 10}  # 14 steps: episodes end within a test, seed and closed loop both


def mocap_action(value=0.0, **parts):
    """A mocap action of the synthetic Human3.6M st-graph (torso (1, 18), arms (2, 10), legs (2, 8)), float32
    ``value`` everywhere, with ``parts`` replacing or adding entries."""
    action = {"node:torso": np.full((1, 18), value, np.float32), "node:arm": np.full((2, 10), value, np.float32),
              "node:leg": np.full((2, 8), value, np.float32)}
    action.update(parts)
    return action


@pytest.fixture(autouse=True)
def _synthetic_sources(monkeypatch):
    for name in DATA_ROOT_VARIABLES.values():
        monkeypatch.delenv(name, raising=False)


def play_episode(env, action):
    obs, info = env.reset()
    out = [(obs, info)]
    while True:
        obs, _, terminated, truncated, info = env.step(action)
        out.append((obs, info))
        if terminated or truncated:
            return out


def test_episode_tables_are_recycled_only_when_nothing_outside_holds_them():
    env = gymnasium.make(SYNTHETIC, sequences=3, length=5)
    action = {k: np.zeros(s.shape, s.dtype) for k, s in env.action_space.spaces.items()}
    env.reset(seed=0)
    state = env.unwrapped._state
    play_episode(env, action)
    tables = state.episode
    play_episode(env, action)  # nothing kept: the same arrays, refilled
    assert state.episode is tables
    # a view of a view of an observation (its base is the episode copy), a whole observation, a step's info
    for keep in (lambda ep: ep[2][0]["node:leaf"][1:], lambda ep: ep[1][0], lambda ep: ep[2][1]["target:leaf"]):
        episode = play_episode(env, action)
        kept, snapshot = keep(episode), None
        snapshot = {k: v.copy() for k, v in kept.items()} if isinstance(kept, dict) else kept.copy()
        del episode
        held = state.episode
        for _ in range(4):  # other sequences, other rows: none written into what is kept
            play_episode(env, action)
        assert state.episode is not held
        if isinstance(kept, dict):
            for k in kept:
                np.testing.assert_array_equal(kept[k], snapshot[k])
        else:
            np.testing.assert_array_equal(kept, snapshot)


def test_episodes_of_varying_length_settle_on_one_copy_and_keep_what_is_held():
    env = gymnasium.make("srnn/ActivityAnticipation-v0")
    action = {k: np.zeros(s.shape, s.dtype) for k, s in env.action_space.spaces.items()}
    state, task = env.unwrapped._state, env.unwrapped.task
    task.borrow_rows = False  # the episode copies (the activity task borrows its rows by default)
    env.reset(seed=0)
    lengths, copies = set(), []
    for _ in range(40):  # nothing held: an outgrown copy grows (at most the longest sequence), then is refilled
        lengths.add(len(play_episode(env, action)) - 1)
        copies.append(state.episode)
    assert len(lengths) > 1
    assert len({id(c) for c in copies[-20:]}) == 1
    assert max(lengths) <= copies[-1].capacity <= task._steps_per_row
    # a short episode's observations and targets, held: the longer episodes after it write none of them
    while True:
        episode = play_episode(env, action)
        if len(episode) - 1 < copies[-1].capacity:
            break
    kept = [episode[1][0], episode[-2][0], episode[1][1]["target:object"]]
    snapshot = [{k: v.copy() for k, v in kept[0].items()}, {k: v.copy() for k, v in kept[1].items()}, kept[2].copy()]
    del episode
    for _ in range(20):
        play_episode(env, action)
    for held, was in zip(kept, snapshot):
        for k in (held if isinstance(held, dict) else [None]):
            np.testing.assert_array_equal(held[k] if k else held, was[k] if k else was)


@pytest.mark.parametrize("dtype", [np.float32, np.float64, np.float16, np.int64])
def test_one_slot_probabilities_are_the_numpy_path_bit_for_bit(dtype):
    rng = np.random.default_rng(0)
    for i in range(3000):
        p = rng.random((1, 5))
        p[0, rng.random(5) < 0.3] = 0.0  # zeros
        if i % 7 == 0:
            p[0, :] = p[0, 0]  # ties
        if dtype is np.int64:
            p = (p > 0.5).astype(np.int64)
        a = p.astype(dtype)
        one = one_slot_probabilities(a, 5)
        if not a.any():
            assert one is None  # the numpy path words the error
            continue
        expected = normalize_probabilities(check_probabilities("action", a, 5), positive=True)
        assert one is not None and np.array([one]).tobytes() == expected.tobytes()
        assert one.index(max(one)) == int(expected.argmax())
    for bad in (np.full((1, 5), np.nan), np.full((1, 5), 1.5), np.zeros((1, 5)), np.full((2, 5), 0.2),
                np.full((1, 9), 0.1), np.full((1, 5), True)):
        assert one_slot_probabilities(bad, bad.shape[1]) is None


def test_the_small_label_check_rejects_as_the_reduction_does():
    for a in (np.array([[0, 3, 9]]), np.arange(40).reshape(1, 40) % 10):
        check_labels("action", a, a.shape[1:], 10)
    for a, label in ((np.array([[0, -1, 9]]), -1), (np.array([[0, 10]]), 10), (np.array([[-3] * 40]), -3)):
        with pytest.raises(ValueError, match=f"holds label {label} at"):
            check_labels("action", a, a.shape[1:], 10)


@pytest.mark.filterwarnings("ignore:overflow encountered", "ignore:.*The reward is an inf value")
def test_the_reward_checks_regression_finiteness_single_and_vector():
    env = gymnasium.make(SYNTHETIC, sequences=4, length=6)
    env.reset(seed=0)
    huge = {"node:hub": np.full((1, 2), 3e38, np.float32), "node:leaf": np.zeros((3, 2), np.float32)}
    _, reward, *_ = env.step(huge)  # finite entries whose squares overflow: scored, not rejected
    assert reward == -np.inf
    venv = gymnasium.make_vec(SYNTHETIC, num_envs=2, vectorization_mode="vector_entry_point", sequences=4, length=6)
    venv.reset(seed=0)
    action = {"node:hub": np.zeros((2, 1, 2), np.float32), "node:leaf": np.zeros((2, 3, 2), np.float32)}
    action["node:hub"][1, 0, 1] = np.nan
    with pytest.raises(ValueError, match=r"action\['node:hub'\] holds a non-finite value \(NaN or inf\) at \(1, 0, 1\)"):
        venv.step(action)


@pytest.mark.parametrize("env_id, kwargs", [(SYNTHETIC, {"sequences": 3, "length": 5}),
                                            ("srnn/GraphSequence-v0", {"seed_frames": 3, "horizon": 3})])
def test_a_copied_env_steps_as_the_original(env_id, kwargs):
    """copy.deepcopy and pickle make arrays of views: the episode tables are rebuilt over their copies, so a copy
    taken mid-episode shows what the original shows, this episode and the next ones."""
    import copy
    import pickle

    env = gymnasium.make(env_id, **kwargs)
    env.action_space.seed(0)
    env.reset(seed=4)
    for _ in range(2):
        env.step(env.action_space.sample())
    copies = [copy.deepcopy(env), pickle.loads(pickle.dumps(env))]
    actions = [env.action_space.sample() for _ in range(20)]
    played = play_actions(env, actions)
    for twin in copies:
        other = play_actions(twin, actions)
        assert len(other) == len(played) > len(actions)  # an episode ended on the way
        for original, copied in zip(played, other):
            for k in original:
                np.testing.assert_array_equal(original[k], copied[k], err_msg=k)


def play_actions(env, actions):
    """The observations of ``actions`` played from the env's current state (reset when an episode ends)."""
    out = []
    for a in actions:
        obs, _, terminated, truncated, _ = env.step(a)
        out.append({k: v.copy() for k, v in obs.items()})
        if terminated or truncated:
            out.append({k: v.copy() for k, v in env.reset()[0].items()})
    return out


def same_step_data(a, b, where):
    """``a`` and ``b`` hold the same keys in the same order, the same types, and the same values bit for bit
    (arrays: dtype, shape, bytes)."""
    assert type(a) is type(b), f"{where}: {type(a).__name__} against {type(b).__name__}"
    if isinstance(a, dict):
        assert list(a) == list(b), f"{where}: keys {list(a)} against {list(b)}"
        for k in a:
            same_step_data(a[k], b[k], f"{where}[{k!r}]")
    elif isinstance(a, tuple):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            same_step_data(x, y, f"{where}[{i}]")
    elif isinstance(a, (np.ndarray, np.generic)):
        assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes(), f"{where}: {a!r} against {b!r}"
    else:
        assert a == b or (a != a and b != b), f"{where}: {a!r} against {b!r}"


@pytest.mark.parametrize("env_id, kwargs", [
    ("srnn/ManeuverAnticipation-v0", {}), ("srnn/ManeuverAnticipation-v0", {"reward": "log_probability"}),
    ("srnn/ActivityAnticipation-v0", {}), ("srnn/ActivityAnticipation-v0", {"mode": "multitask"}),
    (SYNTHETIC, {"sequences": 4, "length": 6}), (SYNTHETIC, {"sequences": 4, "length": 6, "leaves": 70}),
    (MOCAP, MOCAP_SHORT), (MOCAP, {**MOCAP_SHORT, "protocol": True}),
    ("srnn/GraphSequence-v0", {}), ("srnn/GraphSequence-v0", {"seed_frames": 3, "horizon": 4, "split": "all"}),
])
def test_the_fused_single_step_gives_what_the_batched_path_gives(env_id, kwargs):
    """A task's fused ``step_one`` (one frame, the action as given) against the same task's batched path (the
    core's ``step_one``: ``step_batch`` of the batched action): the same observations, rewards (bit for bit),
    ends and infos (keys in order, types, dtypes, shapes, values), over several episodes."""
    assert play_fused_and_batched(env_id, kwargs, steps=200, seed=2, action_seed=1) >= 3


def play_fused_and_batched(env_id, kwargs, steps, seed, action_seed, form=None, copy_at=None):
    """Two envs of ``env_id``, one with the task's fused single step and one with the batched path, played with the
    same sampled actions (reset with ``seed``, actions drawn with ``action_seed``; ``form(i, action)``: the action of
    step i as handed in; ``copy_at``: the step before which the fused env is replaced by its deep copy), every
    step's and reset's results the same bit for bit; returns the number of episodes that ended."""
    fused, batched = gymnasium.make(env_id, **kwargs), gymnasium.make(env_id, **kwargs)
    assert fused.unwrapped.task._fused
    batched.unwrapped.task._fused = False
    fused.action_space.seed(action_seed)
    for env in (fused, batched):
        env.reset(seed=seed)
    episodes = 0
    for i in range(steps):
        action = fused.action_space.sample()
        if form is not None:
            action = form(i, action)
        if i == copy_at:
            fused = copy.deepcopy(fused)
        a, b = fused.step(action), batched.step(action)
        same_step_data(a[:4], b[:4], f"step {i}")
        same_step_data(a[4], b[4], f"step {i} info")
        if a[2] or a[3]:
            episodes += 1
            same_step_data(fused.reset(), batched.reset(), f"reset after step {i}")
    return episodes


@pytest.mark.parametrize("env_id, bad, message", [
    ("srnn/ManeuverAnticipation-v0", np.array([0.5, -0.1, 0.2, 0.2, 0.2], np.float32), r"holds -0\.1"),
    ("srnn/ManeuverAnticipation-v0", np.zeros(5, np.float32), "sums to 0"),
    ("srnn/ActivityAnticipation-v0", {"node:human": np.array([10]), "node:object": np.zeros(5, np.int64)},
     r"action\['node:human'\] holds label 10"),
    ("srnn/ActivityAnticipation-v0", {"node:human": np.array([0.0]), "node:object": np.zeros(5, np.int64)},
     "has dtype float64"),
    (SYNTHETIC, {"node:hub": np.array([[0.0, np.nan]], np.float32), "node:leaf": np.zeros((3, 2), np.float32)},
     r"action\['node:hub'\] holds a non-finite value"),
    (SYNTHETIC, {"node:hub": np.zeros((2, 2), np.float32), "node:leaf": np.zeros((3, 2), np.float32)},
     r"action\['node:hub'\] has shape"),
    (SYNTHETIC, {"node:hub": np.zeros((1, 2), np.float32), "node:leave": np.zeros((3, 2), np.float32)},
     r"unknown key\(s\) \['node:leave'\]; missing key\(s\) \['node:leaf'\]"),
    ("srnn/ActivityAnticipation-v0", {"node:human": np.array([1]), "node:object": np.zeros(5, np.int64), "x": 1},
     r"unknown key\(s\) \['x'\]"),
    (MOCAP, mocap_action(**{"node:arm": np.array([[0.0] * 9 + [np.nan]] * 2, np.float32)}),
     r"action\['node:arm'\] holds a non-finite value \(NaN or inf\)"),
    (MOCAP, mocap_action(**{"node:leg": np.full((2, 8), -np.inf)}), r"action\['node:leg'\] holds a non-finite value"),
    (MOCAP, mocap_action(**{"node:torso": np.zeros((2, 18), np.float32)}),
     r"action\['node:torso'\] has shape \(2, 18\), expected \(1, 18\) \(per slot\)"),
    (MOCAP, mocap_action(**{"node:legs": np.zeros((2, 8), np.float32)}), r"action keys \[.*\] do not match the action space"),
    (MOCAP, {"node:torso": np.zeros((1, 18), np.float32)}, r"action keys \['node:torso'\] do not match the action space"),
    ("srnn/GraphSequence-v0", {"node:mass": np.full((4, 2), np.nan, np.float32), "node:driver": np.zeros((1, 2), np.float32),
                               "node:monitor": np.array([0])}, r"action\['node:mass'\] holds a non-finite value"),
    ("srnn/GraphSequence-v0", {"node:mass": np.zeros((4, 2), np.float32), "node:driver": np.zeros((1, 2), np.float32),
                               "node:monitor": np.array([3])}, r"action\['node:monitor'\] holds label 3"),
    ("srnn/GraphSequence-v0", {"node:mass": np.zeros((4, 2), np.float32), "node:driver": np.zeros((2, 2), np.float32),
                               "node:monitor": np.array([1])}, r"action\['node:driver'\] has shape"),
    ("srnn/GraphSequence-v0", {"node:mass": np.zeros((4, 2), np.float32), "node:monitor": np.array([1])},
     r"action keys \[.*\] do not match the action space"),
])
def test_the_fused_single_step_rejects_what_the_batched_path_rejects(env_id, bad, message):
    """An action the fused path does not take goes the batched way, which words the error; the step is not
    taken (the next valid step is the episode's first)."""
    env = gymnasium.make(env_id)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        env.step(bad)
    assert env.unwrapped._state.t.item() == 0
    env.step(env.action_space.sample())
    assert env.unwrapped._state.t.item() == 1


def test_borrowed_episodes_copy_nothing_but_the_first_observation_and_cannot_be_written():
    """The activity env's single episodes are read-only views of the task's tables (no copy at reset): what a
    user keeps stays as it was over later episodes of the same video, only the reset's observation is a fresh
    writable copy, and the final observation is memory of its own."""
    env = gymnasium.make("srnn/ActivityAnticipation-v0")
    action = {k: np.zeros(s.shape, s.dtype) for k, s in env.action_space.spaces.items()}
    task, state = env.unwrapped.task, env.unwrapped._state
    first = play_episode(env, action)
    (obs0, _), (obs1, info1) = first[0], first[1]
    assert all(v.flags.writeable for v in obs0.values())
    assert not any(np.shares_memory(v, task._feature_rows) for v in obs0.values())
    assert np.shares_memory(obs1["node:human"], task._feature_rows)  # a view, not a copy
    for v in (*obs1.values(), info1["target:human"]):
        assert not v.flags.writeable
        with pytest.raises(ValueError, match="read-only"):
            v[...] = 7
    snapshot = copy.deepcopy(first)
    seq = state.seq.item()
    for _ in range(3):  # the same video again: the same read-only memory, unchanged
        env.reset(options={"sequence": seq})
        while not env.step(action)[2]:
            pass
    for (o, i), (o2, i2) in zip(first, snapshot):
        for k in o:
            np.testing.assert_array_equal(o[k], o2[k])
    final, before = first[-1][0], first[-2][0]
    assert not any(np.shares_memory(final[k], before[k]) for k in final)


def test_the_fused_mocap_step_hands_other_action_forms_and_rejections_to_the_batched_path_mid_episode():
    """The mocap env's fused step takes C-ordered float32 parts; other forms (float64, a strided view, nested
    lists) go the batched way, which converts them, and a rejected action (a NaN, seed frames and closed loop
    alike) changes nothing, the loop's buffer included: mixed over episodes, the steps are a batched env's."""
    fused, batched = gymnasium.make(MOCAP, **MOCAP_SHORT), gymnasium.make(MOCAP, **MOCAP_SHORT)
    assert fused.unwrapped.task._fused
    batched.unwrapped.task._fused = False
    rng = np.random.default_rng(3)
    for env in (fused, batched):
        env.reset(seed=5)
    forms = [
        lambda a: a,
        lambda a: {k: v.astype(np.float64) for k, v in a.items()},
        lambda a: {k: np.repeat(v, 2, axis=-1)[..., ::2] for k, v in a.items()},  # not C-ordered
        lambda a: {k: v.tolist() for k, v in a.items()},
        lambda a: dict(reversed(list(a.items()))),  # another key order: still the fused path's
    ]
    episodes = 0
    for i in range(60):
        action = {k: rng.normal(size=v.shape).astype(np.float32) for k, v in mocap_action().items()}
        if i % 4 == 1:
            broken = {k: v.copy() for k, v in action.items()}
            broken["node:leg"][1, 3] = np.nan
            for env in (fused, batched):
                with pytest.raises(ValueError, match=r"action\['node:leg'\] holds a non-finite value"):
                    env.step(broken)
        a, b = fused.step(forms[i % len(forms)](action)), batched.step(action)
        same_step_data(a[:4], b[:4], f"step {i}")
        same_step_data(a[4], b[4], f"step {i} info")
        if a[2]:
            episodes += 1
            same_step_data(fused.reset(), batched.reset(), f"reset after step {i}")
    assert episodes >= 3


def test_the_one_slot_mocap_kernel_is_the_batched_kernel_bit_for_bit():
    """``EulerStepError.step_one`` (the fused step's three compiled calls) against ``env_step`` of one slot: the
    prediction, the ground truth, the error (bit for bit, gimbal locks and rotations near pi included), the
    closed loop's buffer and the gather; a non-finite value names its part and leaves the loop as it was."""
    from srnn_envs.mocap.fast import EulerStepError, kernel_matches_numpy
    from srnn_envs.mocap.metrics import joint_columns, scored_euler

    if not kernel_matches_numpy():
        pytest.skip("this machine scores with the numpy metric (no compiled step)")
    rng = np.random.default_rng(11)
    C, D = 99, 96
    lock = 1256637088.1394548  # an exp-map (0, +-lock, 0) has R[0, 2] == +-1 exactly (tests/test_mocap_kernel.py)
    frames = rng.normal(scale=1.5, size=(12, C))
    axis = rng.normal(size=(4, 32, 3))
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    frames[4:8, 3:] = (axis * (np.pi - rng.uniform(-1e-6, 1e-6, (4, 32, 1)))).reshape(4, D)
    frames[8:, 6:9] = [(0.0, lock, 0.0), (0.0, -lock, 0.0), (1e-9, lock, 0.0), (0.0, -lock, 1e-9)]
    gt = rng.normal(scale=1.5, size=(12, C))
    joints = joint_columns(np.arange(C))
    kernel = EulerStepError(scored_euler(gt), joints, compiled=True)
    z = np.zeros(1, dtype=np.int64)
    ones = tuple(np.ones((1, n, 3), np.float32) for n in (10, 11, 11))  # three node types, as the env's st-graph
    rows = rng.normal(size=(5, D)).astype(np.float32)
    gather = rng.permutation(2 * D)[:150]
    for b, frame in enumerate(frames):
        # the frame exactly: every part 1, scaled by its column's value (the other columns: the frame's)
        unnormalize = (np.concatenate([np.arange(3, C), joints]), np.concatenate([frame[3:], np.zeros(D), frame]))
        columns = np.ones((1, C), bool) if b % 2 else rng.random((1, C)) < 0.7
        _, (pred, truth, _, _, err) = kernel.env_step(ones, np.empty((1, D), np.float32), z, z + b - 1, z, z + 1, 12,
                                                      1, unnormalize, gt, columns)
        loop = rng.normal(size=(1, 2 * D)).astype(np.float32)
        nxt = -1 if b % 3 else b % 5
        want_loop = np.concatenate([loop[0, D:], np.ones(D, np.float32) if nxt < 0 else rows[nxt]])[None]
        flat, shown = np.empty((1, D), np.float32), np.empty(150, np.float32)
        bad, out, got = kernel.step_one(tuple(p[0] for p in ones), flat, b, unnormalize, gt, columns[0],
                                        (loop, rows, nxt, gather, shown))
        assert bad == -1 and type(got) is float
        same_step_data((out[0], out[1], np.float64(got)), (pred[0], truth[0], err[0]), f"frame {b}")
        same_step_data((loop, shown), (want_loop, want_loop[0, gather]), f"loop of frame {b}")
        broken = [p[0].copy() for p in ones]
        broken[1 + b % 2][b % 10, 1] = (np.nan, np.inf)[b % 2]
        kept = loop.copy()
        bad, out, _ = kernel.step_one(tuple(broken), flat, b, unnormalize, gt, columns[0], (loop, rows, nxt, gather, shown))
        assert (bad, out) == (1 + b % 2, None) and loop.tobytes() == kept.tobytes()


@pytest.mark.parametrize("leaves", [1, 2, 3, 70])
def test_the_synthetic_step_sums_its_squared_errors_in_one_block_with_the_per_type_bits(leaves):
    """The synthetic fused step's float32 squared errors of both types in one (2, K) block, summed row-wise,
    against the same fused step summing per type and the batched path, bit for bit: actions of any magnitude,
    other forms mixed in mid-episode (float64, int, a strided view: the per-type pass), and a deep copy of the
    env mid-episode (its block's views are rebuilt over the copied block)."""
    kwargs = {"sequences": 4, "length": 6, "leaves": leaves}
    block, per_type, batched = (gymnasium.make(SYNTHETIC, **kwargs) for _ in range(3))
    assert block.unwrapped.task._block_sizes == (2, 2 * leaves)
    per_type.unwrapped.task._block_sizes = None
    batched.unwrapped.task._fused = False
    envs = [block, per_type, batched]
    for env in envs:
        env.reset(seed=4)
    rng = np.random.default_rng(5)
    forms = [lambda a: a, lambda a: {k: v.astype(np.float64) for k, v in a.items()},
             lambda a: {k: np.rint(v).astype(np.int64) for k, v in a.items()},
             lambda a: {k: np.repeat(v, 2, axis=-1)[..., ::2] for k, v in a.items()}]
    episodes = 0
    for i in range(80):
        scale = 10.0 ** rng.integers(-20, 19)
        action = {"node:hub": (rng.normal(size=(1, 2)) * scale).astype(np.float32),
                  "node:leaf": (rng.normal(size=(leaves, 2)) * scale).astype(np.float32)}
        action = forms[i % len(forms)](action) if i % 3 == 2 else action
        if i == 17:
            envs[0] = copy.deepcopy(envs[0])
        steps = [env.step(action) for env in envs]
        for other in steps[1:]:
            same_step_data(steps[0][:4], other[:4], f"step {i}")
            same_step_data(steps[0][4], other[4], f"step {i} info")
        if steps[0][2]:
            episodes += 1
            for env in envs:
                env.reset()
    assert episodes >= 3


def test_the_graph_kernel_sums_float32_as_numpy():
    """The graph step's compiled float32 sum is numpy's pairwise reduction bit for bit, across the sizes where
    numpy's order changes (below 8, up to 128, halves beyond), and the per-process probe says so."""
    from srnn_envs.graph.kernel import kernel_matches_numpy, pairwise_sum

    rng = np.random.default_rng(3)
    for n in [*range(1, 300), 511, 1000, 1031, 4097]:
        a = np.square((rng.normal(size=n) * 10.0 ** rng.integers(-8, 9)).astype(np.float32))
        assert np.float32(pairwise_sum(a, 0, n)).tobytes() == np.add.reduce(a, None).tobytes(), n
    from srnn_envs.compiled import compiled_enabled

    assert kernel_matches_numpy() == compiled_enabled()


def _wide_graph_folder(root, nodes=70, T=14, count=3):
    """A graph folder of one regression type of ``nodes`` nodes (2 * nodes > 128 scored entries: the pairwise
    sum's halves) and a label type, temporal self edges and a chain of spatial edges."""
    from graph_folders import write_folder

    names = [f"p{i}" for i in range(nodes)]
    graph = {"node_types": {"p": {"features": 2, "output": 2}, "q": {"features": 1, "output": {"classes": 4}}},
             "nodes": {**{n: "p" for n in names}, "q0": "q", "q1": "q"},
             "spatial_edges": [[a, b] for a, b in zip(names, names[1:])] + [["p0", "q0"], ["p1", "q1"]],
             "temporal_edges": [[n, n] for n in names] + [["q0", "q0"]]}
    rng = np.random.default_rng(1)
    seqs = {f"s{k}": {**{f"node:{n}": rng.normal(size=(T, 2)).astype(np.float32) * 1e3 for n in names},
                      "node:q0": rng.normal(size=(T, 1)).astype(np.float32), "node:q1": rng.normal(size=(T, 1)).astype(np.float32),
                      "label:q0": rng.integers(0, 4, size=T), "label:q1": rng.integers(0, 4, size=T)}
            for k in range(count)}
    return write_folder(root, seqs, graph)


@pytest.mark.parametrize("folder", ["tests", "wide"])
def test_the_graph_kernel_step_gives_the_batched_path_on_other_graphs(tmp_path, folder):
    """The graph task's compiled single step against its batched path on graphs unlike the shipped example: one
    regression type with given edge features and a context type (the tests' folder), and a wide regression type
    with two label nodes (sums past 128 entries), bit for bit over several episodes, with other action forms
    mixed in (float64, a strided view, read-only parts: the batched path) and a deep copy mid-way."""
    from graph_folders import good_folder

    root = good_folder(tmp_path / "g") if folder == "tests" else _wide_graph_folder(tmp_path / "g")

    def form(i, action):
        if i % 5 == 2:  # read-only parts (not what the compiled entry takes unchecked): the batched path
            action = {k: v.copy() for k, v in action.items()}
            for v in action.values():
                v.flags.writeable = False
            return action
        if i % 5 == 3:
            return {k: v.astype(np.float64) if v.dtype == np.float32 else v for k, v in action.items()}
        if i % 5 == 4:
            return {k: np.repeat(v, 2, axis=-1)[..., ::2] if v.dtype == np.float32 else v for k, v in action.items()}
        return action

    kw = {"data": str(root), "split": "all", "seed_frames": 4, "horizon": 5}
    assert play_fused_and_batched("srnn/GraphSequence-v0", kw, steps=60, seed=6, action_seed=5, form=form,
                                  copy_at=23) >= 5


def test_a_vector_reset_draws_its_whole_sequences_in_one_call_as_the_loop_does():
    """A vector reset without options whose task keeps the default ``sample_episode`` draws every slot's sequence
    in one ``rng.integers(n, size=k)``: the same episodes, autoresets included, as the per-slot loop that a task
    overriding ``sample_episode`` gets."""
    from srnn_envs.core import STGraphTask

    def sequences(force_loop):
        venv = gymnasium.make_vec("srnn/ActivityAnticipation-v0", num_envs=16, vectorization_mode="vector_entry_point")
        task = venv.unwrapped.task
        if force_loop:  # a subclass with its own (here: the same) sample_episode takes the per-slot loop
            task.__class__ = type("Looped", (type(task),), {
                "sample_episode": lambda self, rng, opts: STGraphTask.sample_episode(self, rng, opts)})
        venv.reset(seed=3)
        venv.action_space.seed(0)
        seen = [venv.unwrapped._state.seq.copy()]
        for _ in range(40):
            venv.step(venv.action_space.sample())
            seen.append(venv.unwrapped._state.seq.copy())
        return np.stack(seen)

    one_call, loop = sequences(False), sequences(True)
    assert len(np.unique(one_call)) > 5 and np.array_equal(one_call, loop)


def test_the_graph_kernel_entry_is_the_compiled_step_of_its_argument_types():
    """The fused graph step calls the compiled function's own entry (no dispatcher type resolution), kept per
    argument-type key; it computes what the dispatcher computes on the same arguments."""
    from srnn_envs.graph import kernel

    if not kernel.kernel_matches_numpy():
        pytest.skip("the graph env does not use its compiled step here (the probe, or SRNN_COMPILED=0)")

    env = gymnasium.make("srnn/GraphSequence-v0")
    env.reset(seed=0)
    env.step(env.action_space.sample())
    task, state = env.unwrapped.task, env.unwrapped._state
    entry = kernel.ENTRIES[task._kernel_key]
    assert entry is not kernel.step_one  # this numba keeps the entry
    ep = state.episode
    action = env.action_space.sample()
    rows = ep.target_rows[1]
    parts = [action[k] for k, _, _ in task._value_parts], [action[k] for k, _, _ in task._label_parts]
    ys, zs = [rows[n] for _, _, n in task._value_parts], [rows[n] for _, _, n in task._label_parts]

    def run(fn):
        ints, floats, loop, block = task._ints.copy(), task._floats.copy(), state.loop.copy(), ep.loop_block.copy()
        out = fn(tuple(parts[0] + ys), tuple(parts[1] + zs), ints, floats, loop, task._loop.rows, block, 2,
                 ep.first_row + 2, False)
        return out, ints, floats, loop, block

    for a, b in zip(run(entry), run(kernel.step_one)):
        if isinstance(a, tuple):
            assert a == b
        else:
            assert a.tobytes() == b.tobytes()


def test_the_graph_episode_copy_hands_out_its_final_row_and_keeps_what_is_held():
    """The graph env's final observation is the episode copy's last row (memory no other step's observation
    shares); held observations and info targets (the final step's too) stay as they were over later episodes,
    and an episode copy nobody holds is refilled."""
    env = gymnasium.make("srnn/GraphSequence-v0", split="all")
    action = env.action_space.sample()
    state = env.unwrapped._state
    env.reset(seed=4)
    episode = play_episode(env, action)
    final, before = episode[-1][0], episode[-2][0]
    for k in final:
        assert not np.shares_memory(final[k], before[k]), k
    del episode, final, before
    tables = state.episode
    play_episode(env, action)
    assert state.episode is tables  # nothing held: refilled
    # each alone: the final observation, a step's info target, a step's observation entry (the copy is not
    # refilled), the final step's target (a copy of its own: the copy is refilled)
    for keep, recycled in ((lambda ep: ep[-1][0], False), (lambda ep: ep[3][1]["target:mass"], False),
                           (lambda ep: ep[5][0]["node:mass"], False), (lambda ep: ep[-1][1]["target:driver"], True)):
        episode = play_episode(env, action)
        kept = keep(episode)
        snapshot = {k: v.copy() for k, v in kept.items()} if isinstance(kept, dict) else kept.copy()
        del episode
        held = state.episode
        for _ in range(5):
            play_episode(env, action)
        assert (state.episode is held) == recycled
        for k in (kept if isinstance(kept, dict) else [None]):
            np.testing.assert_array_equal(kept[k] if k else kept, snapshot[k] if k else snapshot)
