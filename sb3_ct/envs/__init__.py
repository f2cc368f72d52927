"""
Continuous-time environments; importing this module registers their Gymnasium IDs:

- ``sb3_ct/LQ-v0``: the general 1-D LQ problem (every coefficient, ``T``, ``h``, the ``X_0`` range
  and ``beta`` as kwargs);
- ``sb3_ct/ModelAwareLQ-v0`` and ``sb3_ct/ModelAgnosticLQ-v0``: the paper's two LQ settings;
- ``sb3_ct/Pendulum-v1``, ``sb3_ct/HalfCheetah-v5``, ``sb3_ct/Hopper-v5``, ``sb3_ct/Walker2d-v5``:
  the robotic tasks with kwargs ``h``, ``sigma``, ``noise_scaling``, ``horizon``, ``time_features``.
"""

import multiprocessing
from collections.abc import Callable
from functools import partial

import gymnasium as gym

from sb3_ct.envs.lq import LQEnv, LQProblem, make_model_agnostic_lq, make_model_aware_lq
from sb3_ct.envs.lq_vec import LQVecEnv
from sb3_ct.envs.pendulum import StochasticPendulumEnv
from sb3_ct.envs.robotics import make_ct_env
from sb3_ct.envs.wrappers import (
    MujocoForceNoise,
    MujocoStepSize,
    TerminalPayoff,
    TimeFeatures,
    TimeLimitSeconds,
    time_features,
)

ROBOTIC_TASKS = ("Pendulum-v1", "HalfCheetah-v5", "Hopper-v5", "Walker2d-v5")
NAMESPACE = "sb3_ct"
LQ_IDS = (f"{NAMESPACE}/LQ-v0", f"{NAMESPACE}/ModelAwareLQ-v0", f"{NAMESPACE}/ModelAgnosticLQ-v0")
ENV_IDS = (*LQ_IDS, *(f"{NAMESPACE}/{task}" for task in ROBOTIC_TASKS))


def register_envs() -> None:
    """Register the package's Gymnasium IDs (idempotent)."""
    ids: dict[str, Callable[..., gym.Env]] = dict(
        zip(LQ_IDS, (LQEnv, make_model_aware_lq, make_model_agnostic_lq), strict=True)
    )
    ids.update({f"{NAMESPACE}/{task}": partial(make_ct_env, task) for task in ROBOTIC_TASKS})
    for env_id, entry_point in ids.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point, disable_env_checker=True)


def preload_in_forkserver() -> None:
    """
    Have multiprocessing's forkserver import this package before it starts workers, so that the ``sb3_ct/...``
    IDs are registered in the processes of a ``SubprocVecEnv`` with SB3's default start method (``forkserver``
    on Linux) whatever the main module imports. Under ``spawn`` a worker imports only the main module: there
    the IDs exist where it imports ``sb3_ct``, and the ``sb3_ct:`` prefix works everywhere
    (``make_vec_env("sb3_ct:sb3_ct/Pendulum-v1", ...)``; docs/environments.md).
    """
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return
    from multiprocessing import forkserver

    # the modules already asked for (by default the main module): public API sets the list, none reads it
    preload = list(getattr(getattr(forkserver, "_forkserver", None), "_preload_modules", None) or ["__main__"])
    if NAMESPACE not in preload:
        multiprocessing.set_forkserver_preload([*preload, NAMESPACE])


register_envs()
preload_in_forkserver()

__all__ = [
    "ENV_IDS",
    "ROBOTIC_TASKS",
    "LQEnv",
    "LQProblem",
    "LQVecEnv",
    "MujocoForceNoise",
    "MujocoStepSize",
    "StochasticPendulumEnv",
    "TerminalPayoff",
    "TimeFeatures",
    "TimeLimitSeconds",
    "make_ct_env",
    "preload_in_forkserver",
    "register_envs",
    "time_features",
]
