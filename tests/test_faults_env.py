"""Issue 11, the env half: every bad action is a ValueError naming the entry and what was expected, exact messages.

One test per fault class: labels that are not labels (NaN, inf, -1, past the class count, floats), unknown or
missing keys, probabilities outside [0, 1] or summing to 0 (no silent renormalisation, no uniform stand-in), a
regression value that is not finite, and the keyword arguments a native vector env cannot honour (a render mode, a
time limit shorter than its episodes). The cases are those of the issue, on the registered ids.
"""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

import srnn_envs  # noqa: F401  (registers the ids)

ACTIVITY = "srnn/ActivityAnticipation-v0"
MANEUVER = "srnn/ManeuverAnticipation-v0"
HIGHWAY = "srnn/HighwayManeuver-v0"
SYNTHETIC = "srnn/SyntheticCoupled-v0"
#: a highway scene that simulates in well under a second
HIGHWAY_KWARGS = dict(vehicles=2, horizon=1.6, traffic=3, warmup_steps=1, lookahead=3.0)
PROBABILITIES = "expected 5 maneuver probabilities (end_action, lchange, rchange, lturn, rturn) in [0, 1] with a positive sum"


@pytest.fixture(autouse=True)
def _synthetic_sources(monkeypatch):
    for name in ("SRNN_H36M_ROOT", "SRNN_CAD120_ROOT", "SRNN_BRAIN4CARS_ROOT"):
        monkeypatch.delenv(name, raising=False)


def rejects(env: gymnasium.Env, action, message: str) -> None:
    """``env.step(action)`` raises ValueError(message) exactly, before anything is scored: the clock stays put."""
    clock = lambda: int(env.unwrapped._state.t[0]) if hasattr(env.unwrapped, "_state") else env.unwrapped._t  # noqa: E731
    before = clock()
    with pytest.raises(ValueError) as err:
        env.step(action)
    assert str(err.value) == message
    assert clock() == before


def activity(**kwargs) -> gymnasium.Env:
    env = gymnasium.make(ACTIVITY, **kwargs)
    env.reset(seed=0)
    return env


def labels(human, objects=(0, 0, 0, 0, 0)) -> dict[str, np.ndarray]:
    return {"node:human": np.asarray(human), "node:object": np.asarray(objects)}


# ------------------------------------------------------------------------------------------ labels (activity)
@pytest.mark.parametrize("value", [np.nan, np.inf])
def test_a_non_finite_label_is_an_error(value):
    rejects(activity(), labels([value]),
            "action['node:human'] holds a non-finite value (NaN or inf) at (0,); expected integer labels in [0, 10)")


def test_a_negative_label_is_an_error():
    rejects(activity(), labels([-1]), "action['node:human'] holds label -1 at (0,); expected integer labels in [0, 10)")


def test_a_label_past_the_class_count_is_an_error():
    rejects(activity(), labels([3], [0, 0, 12, 0, 0]),
            "action['node:object'] holds label 12 at (2,); expected integer labels in [0, 12)")


def test_a_float_label_is_an_error_even_when_whole():
    rejects(activity(), labels(np.array([3.0])), "action['node:human'] has dtype float64, expected integer labels in [0, 10)")


def test_an_unknown_or_missing_key_is_an_error():
    env = activity()
    rejects(env, {**labels([3]), "node:human:next": np.array([1])},
            "action: unknown key(s) ['node:human:next']; the action space has keys ['node:human', 'node:object'] "
            "(per output one label per node)")
    rejects(env, {"node:human": np.array([1])},
            "action: missing key(s) ['node:object']; the action space has keys ['node:human', 'node:object'] "
            "(per output one label per node)")


def test_a_flat_action_names_its_entries():
    env = activity(action_format="flat")
    rejects(env, np.array([3, 0, 0, 0, 0, 99]), "action[1:6] (node:object) holds label 99 at (4,); expected integer "
            "labels in [0, 12)")


def test_a_wrong_shape_is_an_error():
    rejects(activity(), labels([3, 3]), "action['node:human'] has shape (2,), expected (1,) (integer labels in [0, 10))")


# ------------------------------------------------------------------------------------------ probabilities (maneuver)
@pytest.fixture(params=[MANEUVER, HIGHWAY])
def maneuver_env(request):
    if request.param == HIGHWAY:
        pytest.importorskip("highway_env", reason="needs the highway extra")
    env = gymnasium.make(request.param, **(HIGHWAY_KWARGS if request.param == HIGHWAY else {}))
    env.reset(seed=0)
    return env


def test_a_probability_above_one_is_an_error(maneuver_env):
    rejects(maneuver_env, np.array([2.0, 0, 0, 0, 1], np.float32), f"action holds 2.0 at (0,); {PROBABILITIES}")


def test_an_all_zero_action_is_an_error_not_uniform(maneuver_env):
    rejects(maneuver_env, np.zeros(5, np.float32),
            f"action sums to 0; {PROBABILITIES} (an all-zero vector predicts nothing)")


def test_a_negative_or_non_finite_probability_is_an_error(maneuver_env):
    rejects(maneuver_env, np.array([-0.5, 0, 0, 0, 1], np.float32), f"action holds -0.5 at (0,); {PROBABILITIES}")
    rejects(maneuver_env, np.array([0, 0, np.nan, 0, 1], np.float32),
            f"action holds a non-finite value (NaN or inf) at (2,); {PROBABILITIES}")


def test_a_dict_or_a_wrong_shape_is_an_error(maneuver_env):
    rejects(maneuver_env, {"probabilities": np.full(5, 0.2)},
            "action: expected one array of 5 maneuver probabilities, got a dict with keys ['probabilities']")
    rejects(maneuver_env, np.full(4, 0.25), f"action has shape (4,), expected (5,) ({PROBABILITIES[len('expected '):]})")


def test_a_valid_action_is_normalised_to_sum_one(maneuver_env):
    # [0.2, 0.6, 0, 0, 0.2] is the normalised [0.1, 0.3, 0, 0, 0.1]: the same prediction, so the same step
    _, _, _, _, info = maneuver_env.step(np.array([0.1, 0.3, 0.0, 0.0, 0.1], np.float32))
    if "probabilities" in info:  # the highway env reports the whole vector
        np.testing.assert_allclose(info["probabilities"], [0.2, 0.6, 0.0, 0.0, 0.2], rtol=1e-6)
    else:
        assert info["probability"] == pytest.approx([0.2, 0.6, 0.0, 0.0, 0.2][info["label"]])


def test_the_vector_env_names_the_slot_of_an_all_zero_row():
    venv = gymnasium.make_vec(MANEUVER, num_envs=3, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    actions = np.full((3, 5), 0.2, np.float32)
    actions[1] = 0.0
    with pytest.raises(ValueError) as err:
        venv.step(actions)
    assert str(err.value) == f"action sums to 0 in slot(s) [1]; {PROBABILITIES} (an all-zero vector predicts nothing)"


# ------------------------------------------------------------------------------------------ regression values
def test_a_non_finite_prediction_is_an_error():
    env = gymnasium.make(SYNTHETIC, sequences=4, length=6)
    env.reset(seed=0)
    action = {"node:hub": np.zeros((1, 2), np.float32), "node:leaf": np.zeros((3, 2), np.float32)}
    action["node:leaf"][2, 1] = np.inf
    rejects(env, action, "action['node:leaf'] holds a non-finite value (NaN or inf) at (2, 1); expected real values")
    rejects(env, {**action, "node:extra": np.zeros(2)},
            "action: unknown key(s) ['node:extra']; the action space has keys ['node:hub', 'node:leaf'] "
            "(the next step's features per node type)")


# ------------------------------------------------------------------------------------------ native vector env kwargs
def test_the_native_vector_env_refuses_what_it_cannot_do():
    with pytest.raises(ValueError) as err:
        gymnasium.make_vec(SYNTHETIC, num_envs=2, vectorization_mode="vector_entry_point", render_mode="rgb_array")
    assert str(err.value) == ("render_mode='rgb_array': the native vector env does not render; render a single env "
                              "(gymnasium.make(..., render_mode='rgb_array'))")
    with pytest.raises(ValueError) as err:
        gymnasium.make_vec(SYNTHETIC, num_envs=2, vectorization_mode="vector_entry_point", max_episode_steps=10)
    assert str(err.value) == ("max_episode_steps=10: srnn/SyntheticCoupled-v0 episodes have 40 steps and the native "
                              "vector env does not truncate; use vectorization_mode='sync' for a shorter time limit, "
                              "or the default limit")


@pytest.mark.parametrize("env_id, kwargs", [
    ("srnn/SyntheticCoupled-v0", {}),
    ("srnn/ActivityAnticipation-v0", {}),
    ("srnn/ManeuverAnticipation-v0", {}),
    ("srnn/MocapForecast-v0", {"actions": ["walking"], "seed_frames": 5, "horizon": 5}),
    ("srnn/GraphSequence-v0", {}),
])
def test_every_env_rejects_unknown_and_malformed_reset_options(env_id, kwargs):
    env = gymnasium.make(f"srnn_envs:{env_id}", **kwargs)
    with pytest.raises(ValueError, match=r"unknown reset option\(s\) \['bogus'\]"):
        env.reset(seed=0, options={"bogus": 1})
    with pytest.raises(ValueError, match="reset options: expected a dict of option names, got str 'x'"):
        env.reset(seed=0, options="x")
    env.reset(seed=0, options=None)  # nothing asked: fine
    env.close()


@pytest.mark.parametrize("env_id", ["srnn/SyntheticCoupled-v0", "srnn/ActivityAnticipation-v0",
                                    "srnn/ManeuverAnticipation-v0"])
def test_a_sequence_index_must_be_an_integer(env_id):
    env = gymnasium.make(f"srnn_envs:{env_id}")
    with pytest.raises(ValueError, match=r"reset option 'sequence'=2\.5: expected an integer index"):
        env.reset(seed=0, options={"sequence": 2.5})
    with pytest.raises(ValueError, match=r"reset option 'sequence'=True: expected an integer index"):
        env.reset(seed=0, options={"sequence": True})
    env.reset(seed=0, options={"sequence": 1})
    env.close()


def test_a_vector_env_too_large_for_this_machine_is_refused_before_anything_is_allocated():
    with pytest.raises(ValueError, match=r"num_envs=100000000: the vector env needs about [0-9.]+ GiB .* use fewer slots"):
        gymnasium.make_vec("srnn_envs:srnn/SyntheticCoupled-v0", num_envs=10**8, vectorization_mode="vector_entry_point")
    with pytest.raises(ValueError, match="num_envs must be an integer >= 1, got 2.5"):
        gymnasium.make_vec("srnn_envs:srnn/SyntheticCoupled-v0", num_envs=2.5, vectorization_mode="vector_entry_point")


def test_a_graph_window_start_that_is_not_an_integer_is_named_as_such():
    env = gymnasium.make("srnn_envs:srnn/GraphSequence-v0")
    with pytest.raises(ValueError, match=r"reset option 'start'=2\.7: expected an integer frame index in \[0, "):
        env.reset(seed=0, options={"sequence": 0, "start": 2.7})
