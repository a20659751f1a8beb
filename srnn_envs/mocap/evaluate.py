"""The standard protocol played in ``srnn/MocapForecast-v0``: every test window once, closed loop, scored by the
metric (:func:`evaluate_protocol` gives the published error table; :func:`protocol_errors_from_episodes` the same
from recorded episodes).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Iterable, Sequence

import numpy as np

from .env import MocapForecastTask, MocapForecastVectorEnv
from .metrics import MS_FRAMES, at_horizons, mean_over_windows
from .protocol import N_WINDOWS

__all__ = ["ProtocolResult", "play_protocol", "evaluate_protocol", "protocol_errors_from_episodes"]


# ---------------------------------------------------------------------------------------------------- evaluation
@dataclass
class ProtocolResult:
    """Per action the per-window forecast errors (8, H) float64, their mean (H,) and the table at the horizons."""

    subject: str
    errors: dict[str, np.ndarray]

    @property
    def mean(self) -> dict[str, np.ndarray]:
        return {a: mean_over_windows(e) for a, e in self.errors.items()}

    def table(self, ms: Iterable[int] = tuple(MS_FRAMES), rate: float = 25.0) -> dict[str, dict[int, float]]:
        """``{action: {ms: error}}`` (the paper's table); ``rate``: the forecast frames' rate (the skeleton's
        ``target_rate``, 25 Hz for Human3.6M)."""
        ms = tuple(ms)
        return {a: at_horizons(m, ms, rate) for a, m in self.mean.items()}


def _as_policy(predictor: Any) -> tuple[Callable[[int], None], Callable[[Any], Any]]:
    if hasattr(predictor, "act"):
        return getattr(predictor, "reset", lambda n: None), predictor.act
    if callable(predictor):
        return (lambda n: None), predictor
    raise TypeError("predictor must have act(observation) (the Predictor interface) or be a callable obs -> action")


def play_protocol(env: MocapForecastVectorEnv, predictor: Any) -> dict[str, Any]:
    """Play every window of a protocol vector env (one slot per window) once, all in one batch.

    ``predictor``: as for :func:`evaluate_protocol`. Returns ``errors`` (W, H) (the env's per-step Euler error),
    ``forecasts`` (W, H, 99) (the env's raw-scale ``info["prediction"]``), ``truth`` (W, H, 99) and ``seed``
    (W, S, 99) (ground truth as evaluated), and ``actions`` (per window its action), windows in protocol order
    (action by action, 8 each).
    """
    task: MocapForecastTask = env.task
    W, H, S = len(task.windows), task.horizon, task.seed_frames
    if env.num_envs != W:
        raise ValueError(f"play_protocol: the vector env has {env.num_envs} slots; it needs one per window ({W})")
    reset, act = _as_policy(predictor)
    obs, _ = env.reset(seed=0, options={"protocol": True})
    reset(W)
    errors = np.full((W, H), np.nan)
    forecasts = np.zeros((W, H, task.skeleton.columns))
    truth = np.zeros((W, H, task.skeleton.columns))
    for _ in range(task.episode_length):
        obs, _, _, _, info = env.step(act(obs))
        k = np.asarray(info["forecast_step"])
        rows = np.flatnonzero(k >= 0)
        w = np.asarray(info["window"])[rows]
        errors[w, k[rows]] = info["euler_error"][rows]
        forecasts[w, k[rows]] = info["prediction"][rows]
        truth[w, k[rows]] = info["frame"][rows]
    if np.isnan(errors).any():
        raise RuntimeError("play_protocol: some forecast frames were never scored")  # an env bug, not user input
    seed = np.stack([task.ground_truth[ep.seq, ep.start : ep.start + S] for ep in task.windows])
    return {"errors": errors, "forecasts": forecasts, "truth": truth, "seed": seed,
            "actions": [ep.action for ep in task.windows]}


def evaluate_protocol(predictor: Any, env: MocapForecastVectorEnv | None = None, **env_kwargs: Any) -> ProtocolResult:
    """Play every standard test window once, all in one batch, and collect the forecast errors.

    ``predictor``: anything with ``reset(num_envs)`` and ``act(obs) -> action`` (e.g.
    :class:`srnn_models.predictor.ModelPredictor`) or a callable obs -> action, applied to batched observations.
    ``env``: a vector env built with ``make_vector_env(num_envs=len(windows), ...)``; else one is built from
    ``env_kwargs`` (``protocol`` is forced on).
    """
    if env is None:
        env_kwargs = {**env_kwargs, "protocol": True}
        probe = MocapForecastTask(**env_kwargs)
        env = MocapForecastVectorEnv(probe, len(probe.windows))
    elif env_kwargs:
        raise ValueError("give either env= or env kwargs, not both")
    task: MocapForecastTask = env.task
    errors = play_protocol(env, predictor)["errors"]
    out = {}
    for i, a in enumerate(task.actions):
        out[a] = errors[i * N_WINDOWS : (i + 1) * N_WINDOWS]
    return ProtocolResult(task.subject, out)


def protocol_errors_from_episodes(episodes: Sequence[Any], actions: Sequence[str] | None = None) -> dict[str, np.ndarray]:
    """Forecast errors ``{action: (windows, H)}`` from played single-env episodes (objects with ``reset_info`` and
    ``infos``, as :func:`srnn_models.predictor.rollout` returns), in the order played; windows of an action in
    protocol order when the episodes replayed the protocol."""
    per: dict[str, list[np.ndarray]] = {}
    for ep in episodes:
        info0 = ep.reset_info
        steps = [(int(i["forecast_step"]), float(i["euler_error"])) for i in ep.infos if int(i["forecast_step"]) >= 0]
        e = np.full(int(info0["horizon"]), np.nan)
        for k, v in steps:
            e[k] = v
        if np.isnan(e).any():
            raise ValueError(f"episode of {info0.get('action')} window {info0.get('window')} was not played to its end")
        per.setdefault(str(info0["action"]), []).append(e)
    order = list(actions) if actions is not None else list(per)
    return {a: np.stack(per[a]) for a in order}
