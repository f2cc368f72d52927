"""
Plug this package into rl_zoo3: its algorithms, Optuna samplers, envs and hyperparameter files.

:func:`register` adds ``ctddpg``, ``dau`` and ``ctspg`` to rl_zoo3's ``ALGOS``, their samplers and
converters to ``HYPERPARAMS_SAMPLER`` / ``HYPERPARAMS_CONVERTER``, and replaces rl_zoo3's
``ExperimentManager`` in its train module with :class:`ContinuousTimeExperimentManager`, which
fixes the pitfalls rl_zoo3 has for new algorithms (``--trial-id 0`` ignored, unknown YAML keys
failing deep inside the algorithm).
"""

from __future__ import annotations

import inspect
import math
from pathlib import Path
from typing import Any

from stable_baselines3.common.base_class import BaseAlgorithm

import sb3_ct.envs  # noqa: F401  (registers the sb3_ct/... envs)
from sb3_ct.common.off_policy import gamma_hint, steps_of_duration
from sb3_ct.ctddpg import CTDDPG
from sb3_ct.ctspg import CTSPG
from sb3_ct.dau import DAU
from sb3_ct.envs.robotics import native_step_size
from sb3_ct.zoo.hyperparams_opt import HYPERPARAMS_CONVERTER, HYPERPARAMS_SAMPLER

ALGORITHMS: dict[str, type[BaseAlgorithm]] = {"ctddpg": CTDDPG, "dau": DAU, "ctspg": CTSPG}
ZOO_CONFIGS = Path(__file__).resolve().parent.parent / "zoo_configs"

# Keys of an rl_zoo3 YAML entry that rl_zoo3's ExperimentManager consumes (for the env, the callbacks, the
# noise, ...), not the algorithm
ZOO_KEYS = frozenset(
    {
        "normalize",
        "normalize_kwargs",
        "env_wrapper",
        "vec_env_wrapper",
        "frame_stack",
        "callback",
        "eval_env_kwargs",
        "monitor_kwargs",
        "n_eval_envs",
        "n_timesteps",
        "n_seconds",
        "policy",
        "n_envs",
        "noise_type",
        "noise_std",
        "env_kwargs",
        "policy_kwargs",
        "replay_buffer_class",
        "replay_buffer_kwargs",
    }
)


def per_step_gamma(env_id: str, gamma: float, h: float) -> float:
    """
    SB3's per-step ``gamma`` at step size ``h`` for an entry's ``gamma``, which is per step at the task's own
    ``h``: both mean the same discount rate ``beta = -ln(gamma) / h_native``, and ``exp(-beta h)`` is returned.
    """
    beta = -math.log(gamma) / native_step_size(env_id)
    return math.exp(-beta * h)


def budget_in_steps(hyperparams: dict[str, Any], h: float, source: str) -> dict[str, Any]:
    """
    An entry's training budget in env steps: its ``n_timesteps``, or ``round(n_seconds / h)`` where it gives the
    budget as ``n_seconds``, seconds of physical experience over all its envs (the same experience at any ``h``).
    The entry is returned with ``n_timesteps`` in place of ``n_seconds``.
    """
    if "n_seconds" not in hyperparams:
        return hyperparams
    if "n_timesteps" in hyperparams:
        raise ValueError(
            f"{source} gives both n_timesteps (env steps) and n_seconds (physical seconds): keep the one the budget is in."
        )
    n_seconds = hyperparams["n_seconds"]
    if not (isinstance(n_seconds, (int, float)) and n_seconds > 0):
        raise ValueError(f"{source}: n_seconds is the budget in physical seconds and must be > 0, got {n_seconds!r}.")
    converted = {key: value for key, value in hyperparams.items() if key != "n_seconds"}
    converted["n_timesteps"] = steps_of_duration(float(n_seconds), h)
    return converted


def default_config(algo: str) -> Path:
    """The package's hyperparameter file for ``algo`` (``zoo_configs/<algo>.yml``)."""
    return ZOO_CONFIGS / f"{algo}.yml"


def parse_policy_kwargs(policy_kwargs: str | dict[str, Any]) -> dict[str, Any]:
    """
    An entry's ``policy_kwargs`` as rl_zoo3 reads it: a string such as
    ``"dict(net_arch=[32, 32], activation_fn=nn.SiLU)"`` is evaluated with ``nn`` (``torch.nn``) in scope.
    """
    if not isinstance(policy_kwargs, str):
        return dict(policy_kwargs)
    from torch import nn

    return eval(policy_kwargs, {"nn": nn, "dict": dict})  # rl_zoo3's convention


def allowed_keys(algo: str) -> set[str]:
    """Keys an rl_zoo3 YAML entry may hold for ``algo``: rl_zoo3's own and the algorithm's arguments."""
    from rl_zoo3.utils import ALGOS

    parameters = inspect.signature(ALGOS[algo].__init__).parameters
    return set(ZOO_KEYS) | {name for name in parameters if name not in ("self", "env", "_init_setup_model")}


def check_hyperparameters(algo: str, hyperparams: dict[str, Any], source: str) -> None:
    """Fail early, naming the key, when an entry holds a key that neither rl_zoo3 nor the algorithm knows."""
    import difflib

    known = allowed_keys(algo)
    unknown = sorted(set(hyperparams) - known)
    if "gamma" in unknown and algo in ALGORITHMS:
        raise ValueError(f"{source}: {gamma_hint(ALGORITHMS[algo].__name__, hyperparams['gamma'])}")
    if unknown:
        hints = []
        for key in unknown:
            match = difflib.get_close_matches(key, known, n=1)
            hints.append(f"{key!r}" + (f" (did you mean {match[0]!r}?)" if match else ""))
        raise ValueError(
            f"Unknown hyperparameter {', '.join(hints)} for {algo} in {source}. "
            f"Fix the key, or see {ALGORITHMS[algo].__name__ if algo in ALGORITHMS else algo}'s arguments."
        )


def register() -> None:
    """Register this package's algorithms, samplers and experiment manager with rl_zoo3 (idempotent)."""
    import rl_zoo3.train
    from rl_zoo3 import hyperparams_opt, utils

    utils.ALGOS.update(ALGORITHMS)
    hyperparams_opt.HYPERPARAMS_SAMPLER.update(HYPERPARAMS_SAMPLER)
    hyperparams_opt.HYPERPARAMS_CONVERTER.update(HYPERPARAMS_CONVERTER)
    from sb3_ct.zoo.experiment_manager import ContinuousTimeExperimentManager

    rl_zoo3.train.ExperimentManager = ContinuousTimeExperimentManager  # type: ignore[misc]
