"""Stochastic robotic-control tasks (SPEC Section 6): Gymnasium tasks with a chosen ``h``, noise and horizon."""

from __future__ import annotations

import gymnasium as gym

from sb3_ct.envs.pendulum import StochasticPendulumEnv
from sb3_ct.envs.wrappers import (
    DEFAULT_NOISE_SCALING,
    DEFAULT_TIME_FEATURES,
    MujocoForceNoise,
    MujocoStepSize,
    NoiseScaling,
    TimeFeatureKind,
    TimeFeatures,
    TimeLimitSeconds,
    check_noise,
    check_time_feature_kind,
)

PENDULUM_ID = "Pendulum-v1"
# Healthy-termination tasks run to the horizon, as in the paper
UNHEALTHY_TERMINATION_TASKS = ("Hopper", "Walker2d", "Ant", "Humanoid", "HumanoidStandup", "InvertedPendulum")


def _check_positive(name: str, value: float | None) -> None:
    if value is not None and not (isinstance(value, (int, float)) and not isinstance(value, bool) and value > 0):
        raise ValueError(f"{name} must be a positive number of seconds, got {value!r}.")


def make_ct_env(
    env_id: str,
    h: float | None = None,
    sigma: float = 0.0,
    noise_scaling: NoiseScaling = DEFAULT_NOISE_SCALING,
    horizon: float | None = None,
    time_features: TimeFeatureKind | None = DEFAULT_TIME_FEATURES,
    **env_kwargs,
) -> gym.Env:
    """
    A Gymnasium MuJoCo task (or Pendulum-v1) as a continuous-time task of this package.

    - the step size is ``h`` (default: the task's own ``dt``), through ``model.opt.timestep = h / frame_skip``;
    - Gaussian noise of level ``sigma`` perturbs the dynamics (``qfrc_applied``; Pendulum: its angular
      acceleration), scaled ``"per_step"`` (paper, default) or ``"brownian"``;
    - episodes last ``horizon`` seconds (default: Gymnasium's episode length times its ``dt``), i.e.
      ``round(horizon / h)`` steps, then truncate;
    - time features are appended to the observation (``None`` for Gymnasium's observation).

    Tasks with unhealthy termination (Hopper, Walker2d, ...) get ``terminate_when_unhealthy=False``
    unless ``env_kwargs`` says otherwise.

    :param env_id: a Gymnasium ID such as ``"HalfCheetah-v5"`` or ``"Pendulum-v1"``
    :param h: step size in seconds
    :param sigma: noise level (0: deterministic, Gymnasium's task)
    :param noise_scaling: ``"per_step"`` or ``"brownian"``
    :param horizon: episode length ``T`` in seconds
    :param time_features: ``"sinusoid+fraction"`` (default), ``"sinusoid"`` (paper), ``"fraction"`` or ``None``
    :param env_kwargs: passed to ``gym.make``
    :return: the wrapped env; ``env.unwrapped.dt == h``
    """
    _check_positive("h", h)
    _check_positive("horizon", horizon)
    check_noise(sigma, noise_scaling)
    check_time_feature_kind(time_features)
    spec = gym.spec(env_id)
    native_steps = spec.max_episode_steps
    if env_id == PENDULUM_ID:
        env: gym.Env = StochasticPendulumEnv(sigma=sigma, noise_scaling=noise_scaling, **env_kwargs)
        native_dt = env.unwrapped.dt  # type: ignore[attr-defined]
        if h is not None:
            env.unwrapped.dt = float(h)  # type: ignore[attr-defined]
    else:
        if spec.name in UNHEALTHY_TERMINATION_TASKS:
            env_kwargs.setdefault("terminate_when_unhealthy", False)
        env = gym.make(env_id, **env_kwargs).unwrapped
        if not hasattr(env, "model"):
            raise ValueError(f"{env_id} is not a MuJoCo task; make_ct_env supports Gymnasium MuJoCo tasks and Pendulum-v1.")
        native_dt = env.dt  # type: ignore[attr-defined]
        if h is not None:
            env = MujocoStepSize(env, h)
        env = MujocoForceNoise(env, sigma, noise_scaling)
    if horizon is None:
        if native_steps is None:
            raise ValueError(f"{env_id} has no default episode length: pass horizon=... (seconds).")
        horizon = native_steps * native_dt
    env = TimeLimitSeconds(env, horizon)
    if time_features is not None:
        env = TimeFeatures(env, horizon, time_features)
    return env
