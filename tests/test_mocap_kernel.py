"""The compiled per-step Euler error (srnn_envs.mocap.kernel) against the numpy metric, bit for bit."""

import os
import platform

import numpy as np
import pytest

from srnn_envs.mocap.fast import EulerStepError, kernel_matches_numpy
from srnn_envs.mocap.metrics import (
    DEFAULT_IGNORE,
    euler_columns,
    expmap_to_euler,
    expmap_to_rotmat,
    joint_columns,
    scored_euler,
    step_euler_error,
)

ALL_JOINTS = joint_columns(np.arange(99))
#: exp-maps (0, +-THETA, 0) whose numpy rotation has R[0, 2] exactly +-1 (a gimbal lock): u = r / (theta + eps)
#: rounds to the unit vector only for theta > ~1e9, and sin(THETA) rounds to 1
LOCK_THETA = 1256637088.1394548




def _kernel_should_match() -> bool:
    """Where the kernels are built to give numpy's bits: x86-64 with FMA, numpy on OpenBLAS (its wheels)."""
    blas = str(np.show_config(mode="dicts").get("Build Dependencies", {}).get("blas", {}).get("name", ""))
    flags = open("/proc/cpuinfo").read().split() if os.path.exists("/proc/cpuinfo") else []
    return platform.machine().lower() in ("x86_64", "amd64") and "openblas" in blas.lower() and "fma" in flags


#: the equivalence tests run wherever the env uses the kernels (the probe's answer; SRNN_COMPILED=0 turns them off)
SHOULD_MATCH = kernel_matches_numpy()
compiled_only = pytest.mark.skipif(not SHOULD_MATCH, reason="the env does not use the compiled step here (the probe, or "
                                                            "SRNN_COMPILED=0): it scores with numpy")


def test_the_kernels_are_used_where_they_match_numpy():
    from srnn_envs.compiled import compiled_enabled

    if _kernel_should_match() and compiled_enabled():
        assert kernel_matches_numpy()  # on these machines a mismatch is a kernel bug, not numpy's other bits
    assert EulerStepError(np.zeros((1, 99)), ALL_JOINTS).compiled == kernel_matches_numpy()


def kernel_error(pred, gt, columns, joints=ALL_JOINTS, ignore=DEFAULT_IGNORE, compiled=True):
    """The kernel on frames: gt rows converted once (as the env does), each slot scoring its own row."""
    k = EulerStepError(scored_euler(gt, ignore), joints, ignore, compiled=compiled)
    return k(pred, np.arange(len(pred)), columns)


def assert_same(pred, gt, columns, **kw):
    want = step_euler_error(pred, gt, columns, kw.get("ignore", DEFAULT_IGNORE))
    for compiled in (True, False) if SHOULD_MATCH else (False,):  # the kernels, and the numpy fallback
        got = kernel_error(pred, gt, columns, compiled=compiled, **kw)
        assert got.dtype == np.float64 and got.shape == want.shape
        np.testing.assert_array_equal(got, want)  # bit for bit: equal, not close


@pytest.mark.parametrize("B", [1, 2, 7, 128])
@pytest.mark.parametrize("scale", [0.3, 1.5, 4.0])
def test_kernel_equals_the_numpy_metric_bit_for_bit(B, scale):
    rng = np.random.default_rng(B * 10 + int(scale * 10))
    gt = rng.normal(scale=scale, size=(B, 99))
    pred = gt + rng.normal(scale=0.3, size=gt.shape)
    shared = np.repeat(rng.random((1, 99)) < 0.7, B, axis=0)
    assert_same(pred, gt, shared)  # one column set: numpy reduces every slot in one block
    assert_same(pred, gt, rng.random((B, 99)) < 0.7)  # a set per slot: one block each
    # the window columns the env scores
    cols = np.zeros((B, 99), bool)
    cols[:, euler_columns(expmap_to_euler(gt))] = True
    assert_same(pred, gt, cols)


def test_kernel_near_pi():
    # rotation angles near and at pi about each axis and a mixed one, and Euler angles near +-pi: arctan2 on both
    # sides of its branch cut (a y that is +-0 or tiny, an x that is negative)
    rows = []
    for axis in np.eye(3).tolist() + [[1.0, 1.0, 0.0], [1.0, -2.0, 3.0]]:
        axis = np.asarray(axis) / np.linalg.norm(axis)
        for theta in (np.pi, np.nextafter(np.pi, 0), np.nextafter(np.pi, 4), np.pi - 1e-8, np.pi + 1e-8, 3.0, 2 * np.pi):
            rows.append(theta * axis)
            rows.append(-theta * axis)
    r = np.asarray(rows)  # (n, 3)
    pred = np.zeros((len(r), 99))
    pred[:, 3:] = np.tile(r, 32)
    gt = np.roll(pred, 1, axis=0)
    e = expmap_to_euler(pred)[:, 3:]
    assert (np.abs(np.abs(e) - np.pi) < 1e-6).any()  # the cases reach the branch cut
    cols = np.ones((len(r), 99), bool)
    assert_same(pred, gt, cols)
    assert_same(pred[:1], gt[:1], cols[:1])


def test_kernel_gimbal_lock():
    pred = np.zeros((4, 99))
    pred[0, 6:9] = (0.0, LOCK_THETA, 0.0)  # R[0, 2] == 1
    pred[1, 6:9] = (0.0, -LOCK_THETA, 0.0)  # R[0, 2] == -1
    pred[2, 6:9] = (1e-9, LOCK_THETA, 0.0)
    pred[3, 9:12] = (0.0, -LOCK_THETA, 1e-9)
    pred[:, 12:15] = (0.1, 0.2, 0.3)  # an ordinary joint beside them
    R = expmap_to_rotmat(pred[:, 3:].reshape(4, 32, 3))
    assert (np.abs(R[..., 0, 2]) == 1.0).sum() == 4 and (R[..., 0, 2] == -1.0).sum() == 2
    e = expmap_to_euler(pred)
    assert e[0, 8] == 0.0 and e[0, 7] == -np.pi / 2 and e[1, 7] == np.pi / 2  # numpy took its lock branch
    gt = np.random.default_rng(0).normal(size=(4, 99))
    assert_same(pred, gt, np.ones((4, 99), bool))
    for b in range(4):  # one slot: the lock among one slot's joints
        assert_same(pred[b : b + 1], gt[b : b + 1], np.ones((1, 99), bool))


def test_kernel_ignored_columns():
    rng = np.random.default_rng(3)
    gt = rng.normal(size=(5, 99))
    pred = gt + rng.normal(scale=0.2, size=gt.shape)
    cols = np.ones((5, 99), bool)  # the ignored columns too: scored as 0 - 0, in their place of the sum
    assert_same(pred, gt, cols)
    assert_same(pred, gt, cols, ignore=(0, 1, 2, 3, 4, 5, 30, 31, 40))
    # columns 0-2 not ignored: scored as given (expmap_to_euler keeps them), as the numpy metric does
    assert_same(pred, gt, cols, ignore=(3, 4, 5))
    assert_same(pred, gt, cols, ignore=())
    # the ignored columns do count: the error differs from the one without them in the sum
    assert not np.array_equal(kernel_error(pred, gt, cols, ignore=(3, 4, 5), compiled=SHOULD_MATCH),
                              kernel_error(pred, gt, cols, compiled=SHOULD_MATCH))


def test_kernel_converts_only_the_given_joints():
    rng = np.random.default_rng(4)
    gt = rng.normal(size=(6, 99))
    pred = gt + rng.normal(scale=0.2, size=gt.shape)
    cols = np.zeros((6, 99), bool)
    cols[:, [7, 8, 20, 21, 22, 60]] = True
    joints = joint_columns(np.flatnonzero(cols.any(axis=0)))
    assert_same(pred, gt, cols, joints=joints)
    cols[2, 90] = True  # a joint the error does not convert
    with pytest.raises(ValueError, match=r"columns \[90\] are scored but their joints are not converted"):
        kernel_error(pred, gt, cols, joints=joints)
    # the env's step has no such check per step: its joints are every joint whose columns vary anywhere; a
    # column it did not convert would score NaN, not a wrong number
    k = EulerStepError(scored_euler(gt), joints, compiled=True)
    k._buffers(6)
    err = np.empty(6)
    from srnn_envs.mocap import kernel as mkernel

    mkernel._rotation_parts(pred, np.arange(6), k.joints, k._F, k._I)
    k._finish(pred, cols, err)
    assert np.isnan(err[2]) and np.isfinite(np.delete(err, 2)).all()
    with pytest.raises(ValueError, match="whole triplets"):
        EulerStepError(scored_euler(gt), np.array([3, 4]))


def test_kernel_scratch_follows_the_batch_size():
    rng = np.random.default_rng(5)
    gt = rng.normal(size=(8, 99))
    pred = gt + rng.normal(scale=0.2, size=gt.shape)
    cols = np.ones((8, 99), bool)
    k = EulerStepError(scored_euler(gt), ALL_JOINTS, compiled=SHOULD_MATCH)
    for B in (8, 1, 3, 8):
        np.testing.assert_array_equal(k(pred[:B], np.arange(B), cols[:B]), step_euler_error(pred[:B], gt[:B], cols[:B]))


def test_env_step_checks_every_part_and_changes_nothing_on_a_non_finite_value():
    # the compiled pass lays the action out and checks it; a NaN or an inf anywhere raises, naming the part (the
    # first one holding it), before the step changes anything: the steps after it are those of an env without it
    from srnn_envs.mocap.env import make_vector_env

    kw = dict(actions=["walking"], seed_frames=5, horizon=10)
    env, ref = make_vector_env(3, **kw), make_vector_env(3, **kw)
    env.reset(seed=1), ref.reset(seed=1)
    rng = np.random.default_rng(7)
    keys = [f"node:{t}" for t in env.task.graph.node_type_names]  # the node layout's order
    for t in range(12):
        a = {k: rng.normal(size=(3,) + sp.shape).astype(np.float32) for k, sp in env.single_action_space.spaces.items()}
        p, value = keys[t % len(keys)], (np.nan, np.inf, -np.inf)[t % 3]
        broken = {k: v.copy() for k, v in a.items()}
        broken[p][2, -1, -1] = value
        if t % 2 and p != keys[-1]:
            broken[keys[-1]][0, 0, 0] = np.nan  # a later part of the layout too: the first one is named
        with pytest.raises(ValueError, match=rf"action\['{p}'\] holds a non-finite value \(NaN or inf\)"):
            env.step(broken)
        got, want = env.step(a), ref.step(a)
        for x, y in zip(got[:4], want[:4]):
            if isinstance(x, dict):
                assert x.keys() == y.keys() and all(np.array_equal(x[k], y[k]) for k in x)
            else:
                np.testing.assert_array_equal(x, y)
        for k in ("euler_error", "prediction", "frame", "forecast_step"):
            np.testing.assert_array_equal(got[4][k], want[4][k])


def test_env_step_with_the_numpy_fallback_gives_the_same_steps():
    from srnn_envs.mocap.env import make_vector_env

    kw = dict(actions=["walking", "eating"], seed_frames=5, horizon=10)
    fast, slow = make_vector_env(4, **kw), make_vector_env(4, **kw)
    assert not slow.task.use_compiled(False)  # the one switch of the step path
    fast.reset(seed=3), slow.reset(seed=3)
    rng = np.random.default_rng(8)
    for _ in range(40):  # past the ends of the episodes: the autoreset steps score 0 in both
        a = {k: rng.normal(size=(4,) + sp.shape).astype(np.float32) for k, sp in fast.single_action_space.spaces.items()}
        got, want = fast.step(a), slow.step(a)
        np.testing.assert_array_equal(got[1], want[1])
        for k in want[4]:
            np.testing.assert_array_equal(got[4][k], want[4][k])


def test_window_columns_are_euler_columns():
    """The compiled scored columns of a window (the env's reset) are ``euler_columns``' (its std bits): on random
    frames with columns whose std sits at the threshold, on constant and ignored columns, and on every window the
    synthetic env's bank holds; a window outside the frames is an error."""
    import gymnasium

    import srnn_envs  # noqa: F401
    from srnn_envs.mocap.kernel import window_columns

    rng = np.random.default_rng(7)
    scored = np.ones(99, dtype=bool)
    scored[list(DEFAULT_IGNORE)] = False
    for trial in range(200):
        H = int(rng.integers(1, 120))
        g = rng.normal(size=(H + 30, 99)) * 10.0 ** rng.integers(-6, 1, size=99)
        g[:, rng.integers(0, 99, 8)] = rng.normal()  # constant columns
        for c in rng.integers(0, 99, 6):  # a std of about the threshold, either side
            g[:, c] = rng.normal() + 1e-4 * (1 + rng.normal() * 1e-9) * rng.choice([-1.0, 1.0], size=H + 30)
        first = int(rng.integers(0, 31))
        want = np.zeros(99, dtype=bool)
        want[euler_columns(g[first : first + H])] = True
        np.testing.assert_array_equal(window_columns(g, first, H, scored), want, err_msg=f"trial {trial}")
    task = gymnasium.make("srnn/MocapForecast-v0", seed_frames=5, horizon=10).unwrapped.task
    for s, frames in enumerate(task._frames25):
        for start in range(0, frames - 15 + 1, 7):
            want = np.zeros(99, dtype=bool)
            want[euler_columns(task._gt_euler[s, start + 5 : start + 15], ignore=task.skeleton.metric_ignore)] = True
            np.testing.assert_array_equal(task._window_columns(s, start), want)
    with pytest.raises(ValueError, match="window_columns: frames"):
        window_columns(np.zeros((10, 99)), 5, 6, scored)


def _generic_vector_env(B, **kw):
    """The vector env on the generic step (core's step_batch, targets and observe: no compiled pass, no recycled
    observations), the reference of the fused one."""
    from srnn_envs.core import STGraphTask
    from srnn_envs.mocap.env import MocapForecastTask, MocapForecastVectorEnv

    class Generic(MocapForecastTask):
        step_batch, targets, observe = STGraphTask.step_batch, STGraphTask.targets, STGraphTask.observe

    task = Generic(**kw)
    assert not task._fused
    return MocapForecastVectorEnv(task, B)


def _assert_same_step(got, want):
    for x, y in zip(got, want):
        if isinstance(x, dict):
            assert list(x) == list(y)  # the same keys in the same order
            for k in x:
                assert type(x[k]) is type(y[k]), k
                np.testing.assert_array_equal(x[k], y[k], err_msg=k)
                if isinstance(x[k], np.ndarray):
                    assert x[k].dtype == y[k].dtype and x[k].shape == y[k].shape, k
        else:
            assert type(x) is type(y) and x.dtype == y.dtype
            np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize("protocol", [False, True])
def test_vector_step_is_the_generic_step_bit_for_bit(protocol):
    # the fused vector step (one compiled pass: the action's layout, the error's first pass, the targets, the closed
    # loop's advance, the clock; the observation gathered into recycled blocks) against core's generic step:
    # observations, rewards, flags and every info entry, over autoresets, the seed frames and the closed loop
    from srnn_envs.mocap.env import make_vector_env

    kw = dict(actions=["walking", "eating"], seed_frames=5, horizon=10, protocol=protocol)
    fused, ref = make_vector_env(5, **kw), _generic_vector_env(5, **kw)
    assert fused.task._fused
    _assert_same_step(fused.reset(seed=4), ref.reset(seed=4))
    rng = np.random.default_rng(9)
    for t in range(40):  # past the ends: the autoreset steps (the action ignored, reward 0)
        a = {k: rng.normal(size=(5,) + sp.shape).astype(np.float32) for k, sp in fused.single_action_space.spaces.items()}
        if t % 7 == 3:  # a part not C-ordered float32: converted, the same step
            k0 = next(iter(a))
            a[k0] = np.asfortranarray(a[k0].astype(np.float64))
        _assert_same_step(fused.step(a), ref.step(a))
        if t == 20:  # slots reset at different steps from here on
            fused.task.reset_slots(fused._state, np.array([1, 3]), np.random.default_rng(t), None)
            ref.task.reset_slots(ref._state, np.array([1, 3]), np.random.default_rng(t), None)


def test_vector_observations_held_stay_as_they_were():
    # the vector step writes its observation into a recycled block only when nothing outside holds any of its
    # arrays or its dict: every observation (or one of its arrays, or a view of one) kept stays as it was
    from srnn_envs.mocap.env import make_vector_env

    env = make_vector_env(3, actions=["walking"], seed_frames=5, horizon=10)
    obs, _ = env.reset(seed=2)
    rng = np.random.default_rng(3)
    kept, copies = [], []
    for t in range(30):
        a = {k: rng.normal(size=(3,) + sp.shape).astype(np.float32) for k, sp in env.single_action_space.spaces.items()}
        held = obs if t % 5 == 0 else (obs["edge:arm-torso"] if t % 5 == 1 else obs["node:torso"][:, 0])
        if t % 5 < 3:
            kept.append(held)
            copies.append({k: v.copy() for k, v in held.items()} if isinstance(held, dict) else held.copy())
        obs = env.step(a)[0]
    for held, want in zip(kept, copies):
        if isinstance(held, dict):
            assert held.keys() == want.keys() and all(np.array_equal(held[k], want[k]) for k in held)
        else:
            np.testing.assert_array_equal(held, want)
    pool = env.task._obs_pool
    assert pool is not None and len(pool.sets) <= pool.LIMIT
    # a loop that keeps only the last observation cycles over two sets
    env2 = make_vector_env(3, actions=["walking"], seed_frames=5, horizon=10)
    obs, _ = env2.reset(seed=2)
    seen = set()
    for _ in range(12):
        obs = env2.step(a)[0]
        seen.add(id(obs))
    assert len(seen) == 2 and len(env2.task._obs_pool.sets) == 2


def test_index_runs_gather_the_columns():
    from srnn_envs.mocap.kernel import gather_columns, index_runs

    rng = np.random.default_rng(1)
    src = rng.normal(size=(6, 40)).astype(np.float32)
    for index in (np.arange(40), np.array([3]), np.array([5, 6, 7, 2, 3, 9, 9, 10, 0]), rng.integers(0, 40, 60),
                  np.zeros(0, np.int64)):
        runs = index_runs(index)
        assert runs.shape == (runs.shape[0], 3) and runs[:, 2].sum() == index.size
        np.testing.assert_array_equal(gather_columns(src, runs, np.empty((6, index.size), np.float32)), src[:, index])


def test_scratch_planes_start_on_distinct_cache_sets():
    # the scratch block's rows past the slots set its planes apart in the cache (B * J * 8 bytes a multiple of
    # 4096 put every plane on the same sets); the pad rows are zeros and stay zeros over steps
    from srnn_envs.mocap.fast import _pad_rows
    from srnn_envs.mocap.kernel import _PLANES

    for B, J in ((128, 20), (64, 32), (1, 20), (7, 13), (256, 16)):
        k = _pad_rows(B, J)
        stride = (B + k) * J * 8
        assert k >= 1 and len({(p * stride % 4096) // 64 for p in range(_PLANES)}) == _PLANES, (B, J, k)
    from srnn_envs.mocap.env import make_vector_env

    env = make_vector_env(4, actions=["walking"], seed_frames=5, horizon=10)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(12):
        env.step({k: rng.normal(size=(4,) + sp.shape).astype(np.float32) for k, sp in env.single_action_space.spaces.items()})
    F = env.task._euler_step._F
    assert F.shape[1] > 4 and not F[:, 4:].any()


def test_the_switch_turns_the_compiled_steps_off(monkeypatch):
    # SRNN_COMPILED=0: both envs' probes say no, the mocap task takes its numpy path, and nothing is said (asked for)
    import warnings

    from srnn_envs.graph.kernel import kernel_matches_numpy as graph_matches
    from srnn_envs.mocap.env import make_vector_env

    monkeypatch.setenv("SRNN_COMPILED", "0")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert not kernel_matches_numpy() and not graph_matches()
        venv = make_vector_env(2, actions=["walking"], seed_frames=3, horizon=4)
    assert not venv.task._compiled and not venv.task._fast


def test_a_probe_that_finds_other_bits_says_so_once(monkeypatch):
    from srnn_envs import compiled
    from srnn_envs.mocap import fast

    monkeypatch.setenv("SRNN_COMPILED", "1")  # the probe runs (this test also runs in the suite's numpy-path pass)
    monkeypatch.setattr(fast, "_MATCHES", [])
    monkeypatch.setattr(compiled, "_NOTED", set())
    monkeypatch.setattr(fast, "step_euler_error", lambda pred, gt, cols: np.full(len(pred), -1.0))  # "other bits"
    with pytest.warns(compiled.CompiledPathWarning, match="srnn/MocapForecast-v0: the compiled step is not used"):
        assert not fast.kernel_matches_numpy()
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # said once: a second note for the same env is silent
        compiled.numpy_path_note("srnn/MocapForecast-v0", "again")
