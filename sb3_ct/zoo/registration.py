"""
What this package brings to rl_zoo3: its algorithms (:data:`ALGORITHMS`), hyperparameter files
(``zoo_configs/``) and the rules that read them (unknown keys, budgets in seconds, SB3's ``gamma`` at a
chosen ``h``). :func:`sb3_ct.zoo.experiment_manager.register` plugs them into rl_zoo3.
"""

from __future__ import annotations

import functools
import inspect
import math
from pathlib import Path
from typing import Any

from stable_baselines3.common.base_class import BaseAlgorithm

import sb3_ct.envs  # noqa: F401  (registers the sb3_ct/... envs)
from sb3_ct.common.timing import DISCOUNT_RATE_ATTRIBUTE, gamma_hint, steps_of_duration
from sb3_ct.ctddpg import CTDDPG
from sb3_ct.ctspg import CTSPG
from sb3_ct.dau import DAU
from sb3_ct.envs.robotics import native_step_size, quiet_gymnasium_asset_warnings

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


def stated_discount_rate(env_id: str, env_kwargs: dict[str, Any] | None = None) -> float | None:
    """
    The discount rate per second that ``env_id`` made with ``env_kwargs`` states (``unwrapped.discount_rate``), or
    ``None``. The env is made at its own step (a rate does not depend on ``h``, and a coarser ``h`` may need a flag),
    once per ID and kwargs (a sweep asks for every cell).
    """
    kwargs = tuple(sorted((key, value) for key, value in (env_kwargs or {}).items() if key != "h"))
    try:
        return _stated_discount_rate(env_id, kwargs)
    except TypeError:  # an unhashable kwarg: make the env anyway
        return _stated_discount_rate.__wrapped__(env_id, kwargs)


@functools.lru_cache(maxsize=256)
def _stated_discount_rate(env_id: str, kwargs: tuple[tuple[str, Any], ...]) -> float | None:
    import gymnasium as gym

    with quiet_gymnasium_asset_warnings():
        env = gym.make(env_id, **dict(kwargs))
    try:
        rate = getattr(env.unwrapped, DISCOUNT_RATE_ATTRIBUTE, None)
    finally:
        env.close()
    return None if rate is None else float(rate)


def sb3_gamma(env_id: str, entry_gamma: float, h: float, env_kwargs: dict[str, Any] | None = None) -> float:
    """
    SB3's per-step ``gamma`` at step size ``h`` on the package's env ``env_id``: ``exp(-beta h)`` with the env's
    own rate ``beta`` where it states one (the LQ envs' ``beta``), else :func:`per_step_gamma` of the entry's.
    """
    rate = stated_discount_rate(env_id, env_kwargs)
    return math.exp(-rate * h) if rate is not None else per_step_gamma(env_id, entry_gamma, h)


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
