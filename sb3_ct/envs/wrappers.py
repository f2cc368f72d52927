"""
Wrappers that turn a Gymnasium task into a continuous-time task of this package.

Each piece of the conventions (docs/environments.md) lives in one wrapper:

- :class:`MujocoStepSize`: the step size ``h`` through ``model.opt.timestep = h / frame_skip``;
- :class:`MujocoForceNoise`: Gaussian generalized forces written to ``data.qfrc_applied``;
- :class:`TimeLimitSeconds`: the horizon ``T`` in seconds (``round(T / h)`` steps, then truncation);
- :class:`TerminalPayoff`: the terminal payoff ``g(x_T)`` in ``info["terminal_reward"]``;
- :class:`TimeFeatures`: the time input ``t`` appended to the observation.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Literal

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_ct.common.buffers import TERMINAL_REWARD_KEY

TimeFeatureKind = Literal["sinusoid", "sinusoid+fraction", "fraction"]
NoiseScaling = Literal["per_step", "brownian"]
TIME_FEATURE_KINDS: tuple[str, ...] = ("sinusoid", "sinusoid+fraction", "fraction")
NOISE_SCALINGS: tuple[str, ...] = ("per_step", "brownian")
DEFAULT_TIME_FEATURES: TimeFeatureKind = "sinusoid+fraction"
DEFAULT_NOISE_SCALING: NoiseScaling = "per_step"


def check_time_feature_kind(kind: str | None) -> None:
    if kind is not None and kind not in TIME_FEATURE_KINDS:
        raise ValueError(f"time_features must be one of {TIME_FEATURE_KINDS} or None, got {kind!r}.")


def time_feature_size(kind: str | None) -> int:
    """Number of features :func:`time_features` appends for ``kind``."""
    check_time_feature_kind(kind)
    return {None: 0, "sinusoid": 2, "sinusoid+fraction": 3, "fraction": 1}[kind]


def time_features(time: float | np.ndarray, horizon: float, kind: str | None) -> np.ndarray:
    """
    Features of the time ``t`` in ``[0, T]``, stacked on the last axis.

    - ``"sinusoid"``: the paper's ``(cos 2 pi t/T, sin 2 pi t/T)``. It maps ``t = 0`` and ``t = T`` to the
      same features, so ``V(0, x)`` and ``V(T, x) = g(x)`` cannot be told apart.
    - ``"sinusoid+fraction"`` (default): the paper's sinusoid plus the remaining-time fraction
      ``1 - t/T``, which is injective.
    - ``"fraction"``: the remaining-time fraction alone.

    :param time: ``t`` in seconds (a scalar or an array)
    :param horizon: ``T`` in seconds
    :param kind: one of the kinds above, or ``None`` for no features
    :return: array of shape ``(*np.shape(time), time_feature_size(kind))``
    """
    check_time_feature_kind(kind)
    phase = 2 * np.pi * np.asarray(time, dtype=np.float64) / horizon
    remaining = 1.0 - np.asarray(time, dtype=np.float64) / horizon
    columns: list[np.ndarray] = []
    if kind in ("sinusoid", "sinusoid+fraction"):
        columns += [np.cos(phase), np.sin(phase)]
    if kind in ("sinusoid+fraction", "fraction"):
        columns.append(remaining)
    if not columns:
        return np.zeros((*np.shape(time), 0))
    return np.stack(columns, axis=-1)


def _mujoco_env(env: gym.Env) -> Any:
    base = env.unwrapped
    if not (hasattr(base, "model") and hasattr(base, "data") and hasattr(base, "frame_skip")):
        raise TypeError(
            f"{type(base).__name__} is not a Gymnasium MuJoCo env (no model/data/frame_skip): "
            "this wrapper only applies to MuJoCo tasks."
        )
    return base


class MujocoStepSize(gym.Wrapper):
    """
    Set a MuJoCo task's step size to ``h`` seconds by ``model.opt.timestep = h / frame_skip``.

    The frame skip is kept, so the env's ``dt`` (``timestep * frame_skip``) becomes ``h``.

    :param env: a Gymnasium MuJoCo env
    :param h: step size in seconds
    """

    def __init__(self, env: gym.Env, h: float):
        super().__init__(env)
        if not h > 0:
            raise ValueError(f"The step size h must be positive (seconds per env step), got {h}.")
        base = _mujoco_env(env)
        base.model.opt.timestep = h / base.frame_skip


class MujocoForceNoise(gym.Wrapper):
    """
    Perturb the equations of motion with Gaussian generalized forces in ``data.qfrc_applied``.

    Before every step, ``xi ~ N(0, I)`` is drawn and written to ``qfrc_applied`` (held for the
    frame-skip substeps); it is zeroed on reset. The force is

    - ``"per_step"`` (the paper, taken literally, default): ``sigma * xi``; its diffusion effect
      vanishes as ``h -> 0``;
    - ``"brownian"``: ``sigma * xi / sqrt(h)``, a true SDE noise whose effect does not depend on ``h``.

    The noise is drawn from the env's own ``np_random``, so seeding ``reset`` makes it reproducible.

    :param env: a Gymnasium MuJoCo env
    :param sigma: noise level
    :param noise_scaling: ``"per_step"`` or ``"brownian"``
    """

    def __init__(self, env: gym.Env, sigma: float, noise_scaling: NoiseScaling = DEFAULT_NOISE_SCALING):
        super().__init__(env)
        check_noise(sigma, noise_scaling)
        self.sigma = float(sigma)
        self.noise_scaling = noise_scaling
        self._base = _mujoco_env(env)

    def force_scale(self) -> float:
        """Standard deviation of each component of the applied force."""
        if self.noise_scaling == "brownian":
            return self.sigma / np.sqrt(self._base.dt)
        return self.sigma

    def reset(self, **kwargs):
        result = self.env.reset(**kwargs)
        self._base.data.qfrc_applied[:] = 0.0
        return result

    def step(self, action):
        if self.sigma > 0:
            xi = self._base.np_random.standard_normal(self._base.model.nv)
            self._base.data.qfrc_applied[:] = self.force_scale() * xi
        return self.env.step(action)


def check_noise(sigma: float, noise_scaling: str) -> None:
    if not (isinstance(sigma, (int, float)) and np.isfinite(sigma) and sigma >= 0):
        raise ValueError(f"sigma is the noise level and must be a number >= 0, got {sigma!r}.")
    if noise_scaling not in NOISE_SCALINGS:
        raise ValueError(f"noise_scaling must be one of {NOISE_SCALINGS}, got {noise_scaling!r}.")


class TimeLimitSeconds(gym.wrappers.TimeLimit):
    """
    Truncate episodes after ``T`` seconds of physical time: ``round(T / h)`` steps of the env's ``dt``.

    :param env: an env with a ``dt`` attribute
    :param horizon: ``T`` in seconds
    """

    def __init__(self, env: gym.Env, horizon: float):
        dt = float(env.get_wrapper_attr("dt"))
        if not horizon > 0:
            raise ValueError(f"The horizon T must be positive (seconds), got {horizon}.")
        steps = round(horizon / dt)
        if steps < 1:
            raise ValueError(f"The horizon T={horizon} s is shorter than one step h={dt} s.")
        super().__init__(env, max_episode_steps=steps)
        self.horizon = float(horizon)

    @property
    def horizon_steps(self) -> int:
        """Steps in an episode, ``round(T / h)``; a Gymnasium ``TimeLimit`` around this wrapper must agree."""
        return self._max_episode_steps


class TerminalPayoff(gym.Wrapper):
    """
    Put the terminal payoff ``g(x_T)`` in ``info["terminal_reward"]`` on the last step of an episode.

    :param env: the env
    :param payoff: function of the final observation (before time features) returning ``g``
    """

    def __init__(self, env: gym.Env, payoff: Callable[[np.ndarray], float]):
        super().__init__(env)
        self.payoff = payoff

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        if terminated or truncated:
            info = {**info, TERMINAL_REWARD_KEY: float(self.payoff(obs))}
        return obs, reward, terminated, truncated, info


class TimeFeatures(gym.ObservationWrapper):
    """
    Append features of the elapsed time ``t = k h`` to the observation (see :func:`time_features`).

    :param env: an env with a ``dt`` attribute
    :param horizon: ``T`` in seconds
    :param kind: ``"sinusoid"`` (paper), ``"sinusoid+fraction"`` (default, injective) or ``"fraction"``
    """

    def __init__(self, env: gym.Env, horizon: float, kind: TimeFeatureKind = DEFAULT_TIME_FEATURES):
        super().__init__(env)
        check_time_feature_kind(kind)
        if not isinstance(env.observation_space, spaces.Box) or len(env.observation_space.shape) != 1:
            raise ValueError(f"TimeFeatures needs a flat Box observation space, got {env.observation_space}.")
        self.horizon = float(horizon)
        self.kind = kind
        self.dt = float(env.get_wrapper_attr("dt"))
        n_features = time_feature_size(kind)
        low = np.concatenate([env.observation_space.low, -np.ones(n_features)]).astype(env.observation_space.dtype)
        high = np.concatenate([env.observation_space.high, np.ones(n_features)]).astype(env.observation_space.dtype)
        self.observation_space = spaces.Box(low=low, high=high, dtype=env.observation_space.dtype)  # type: ignore[arg-type]
        self._steps = 0

    @property
    def time(self) -> float:
        """Elapsed time ``t`` of the current episode, in seconds."""
        return self._steps * self.dt

    def reset(self, **kwargs):
        self._steps = 0
        return super().reset(**kwargs)

    def step(self, action):
        self._steps += 1
        return super().step(action)

    def observation(self, observation):
        features = time_features(min(self.time, self.horizon), self.horizon, self.kind)
        return np.concatenate([observation, features]).astype(self.observation_space.dtype)
