"""
Stochastic robotic-control tasks (paper Section 5.2, docs/environments.md): Gymnasium tasks with a chosen
``h``, noise and horizon.
"""

from __future__ import annotations

import contextlib
import difflib
import functools
import inspect
import sys
from collections.abc import Callable, Iterator
from typing import Any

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


def takes_keyword(env_id: str, keyword: str) -> bool:
    """Whether the env class (or creator) registered as ``env_id`` takes the keyword argument ``keyword``."""
    entry_point = gym.spec(env_id).entry_point
    creator = gym.envs.registration.load_env_creator(entry_point) if isinstance(entry_point, str) else entry_point
    try:
        parameters = inspect.signature(creator).parameters  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return False
    return keyword in parameters


def env_keywords(creator: Callable[..., gym.Env]) -> set[str] | None:
    """
    The keyword arguments an env class takes, following ``**kwargs`` up its base classes (MuJoCo tasks hand
    theirs to ``MujocoEnv``); ``None`` when that cannot be told (a function, or ``**kwargs`` to the end).
    """
    if not inspect.isclass(creator):
        return None
    names: set[str] = set()
    for cls in creator.__mro__:
        if "__init__" not in vars(cls):
            continue
        parameters = inspect.signature(vars(cls)["__init__"]).parameters.values()
        names |= {p.name for p in parameters if p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL) and p.name != "self"}
        if not any(p.kind == p.VAR_KEYWORD for p in parameters):
            return names
    return None


def check_env_kwargs(env_id: str, creator: Callable[..., gym.Env], env_kwargs: dict[str, Any]) -> None:
    """Refuse, listing the valid ones, keyword arguments that neither make_ct_env nor the task takes."""
    known = env_keywords(creator)
    if known is None:
        return
    unknown = sorted(set(env_kwargs) - known)
    if not unknown:
        return
    own = [name for name in inspect.signature(make_ct_env).parameters if name not in ("env_id", "env_kwargs")]
    others = sorted(known - set(own))
    hints = []
    for key in unknown:
        match = difflib.get_close_matches(key, [*own, *known], n=1)
        hints.append(f"{key!r}" + (f" (did you mean {match[0]!r}?)" if match else ""))
    raise ValueError(
        f"Unknown keyword argument {', '.join(hints)} for {env_id}. The continuous-time task takes "
        f"{', '.join(own)}; {env_id} also takes {', '.join(others) or 'nothing else'}."
    )


@functools.cache
def native_step_size(env_id: str) -> float:
    """The step size ``dt`` of ``env_id`` made with its defaults (made once per ID and process)."""
    with quiet_gymnasium_asset_warnings():
        env = gym.make(env_id)
    try:
        return float(env.unwrapped.dt)  # type: ignore[attr-defined]
    finally:
        env.close()


# Gymnasium's own half_cheetah.xml uses it; MuJoCo >= 3.3 warns on every model compile, i.e. once per env
GYMNASIUM_ASSET_WARNINGS = ("compiler attribute 'settotalmass' is deprecated",)


@contextlib.contextmanager
def quiet_gymnasium_asset_warnings() -> Iterator[None]:
    """Drop MuJoCo's warnings about Gymnasium's bundled models (not the user's to fix); print the others."""
    import mujoco

    previous = mujoco.get_mju_user_warning()

    def on_warning(message: str) -> None:
        if not message.startswith(GYMNASIUM_ASSET_WARNINGS):
            if previous is not None:
                previous(message)
            else:
                print(f"WARNING: {message}", file=sys.stderr)

    mujoco.set_mju_user_warning(on_warning)
    try:
        yield
    finally:
        mujoco.set_mju_user_warning(previous)


def _check_step_size(env_id: str, h: float, native_dt: float, allow_larger_step: bool) -> None:
    if h > native_dt * (1 + 1e-9) and not allow_larger_step:
        raise ValueError(
            f"h={h} s is larger than {env_id}'s own step {native_dt:g} s; its integrator may become unstable "
            f"(MuJoCo tasks diverge). Use h <= {native_dt:g}, or pass allow_larger_step=True "
            "to take coarser steps anyway."
        )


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
    allow_larger_step: bool = False,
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

    Tasks whose class takes ``terminate_when_unhealthy`` (Hopper, Walker2d, Ant, Humanoid) get
    ``terminate_when_unhealthy=False`` unless ``env_kwargs`` says otherwise, so that they run to the
    horizon as in the paper; tasks that end otherwise (InvertedPendulum when the pole falls) keep their
    termination. Every Gymnasium MuJoCo task works.

    :param env_id: a Gymnasium ID such as ``"HalfCheetah-v5"`` or ``"Pendulum-v1"``
    :param h: step size in seconds
    :param sigma: noise level (0: deterministic, Gymnasium's task)
    :param noise_scaling: ``"per_step"`` or ``"brownian"``
    :param horizon: episode length ``T`` in seconds
    :param time_features: ``"sinusoid+fraction"`` (default), ``"sinusoid"`` (paper), ``"fraction"`` or ``None``
    :param allow_larger_step: accept ``h`` above the task's own step (refused by default: the simulation
        may become unstable)
    :param env_kwargs: passed to ``gym.make``; the episode length is ``horizon`` (seconds), not ``max_episode_steps``
    :return: the wrapped env; ``env.unwrapped.dt == h``
    """
    _check_positive("h", h)
    _check_positive("horizon", horizon)
    check_noise(sigma, noise_scaling)
    check_time_feature_kind(time_features)
    if "max_episode_steps" in env_kwargs:
        raise ValueError(
            "The episodes of a continuous-time task last horizon seconds (round(horizon / h) steps): pass horizon=... "
            "instead of max_episode_steps."
        )
    spec = gym.spec(env_id)
    native_steps = spec.max_episode_steps
    if env_id == PENDULUM_ID:
        check_env_kwargs(env_id, StochasticPendulumEnv, {"sigma": sigma, **env_kwargs})
        env: gym.Env = StochasticPendulumEnv(sigma=sigma, noise_scaling=noise_scaling, **env_kwargs)
        native_dt = env.unwrapped.dt  # type: ignore[attr-defined]
        if h is not None:
            _check_step_size(env_id, h, native_dt, allow_larger_step)
            env.unwrapped.dt = float(h)  # type: ignore[attr-defined]
    else:
        if isinstance(spec.entry_point, str):
            creator = gym.envs.registration.load_env_creator(spec.entry_point)
            check_env_kwargs(env_id, creator, env_kwargs)  # type: ignore[arg-type]
        if takes_keyword(env_id, "terminate_when_unhealthy"):
            env_kwargs.setdefault("terminate_when_unhealthy", False)
        with quiet_gymnasium_asset_warnings():
            env = gym.make(env_id, **env_kwargs).unwrapped
        if not hasattr(env, "model"):
            raise ValueError(f"{env_id} is not a MuJoCo task; make_ct_env supports Gymnasium MuJoCo tasks and Pendulum-v1.")
        native_dt = env.dt  # type: ignore[attr-defined]
        if h is not None:
            _check_step_size(env_id, h, native_dt, allow_larger_step)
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
