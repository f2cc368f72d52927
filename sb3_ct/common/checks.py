"""The clear errors of the continuous-time algorithms: their arguments, spaces and saved models."""

from __future__ import annotations

import io
import json
import math
import pathlib
import sys
import warnings
import zipfile
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.save_util import json_to_data
from stable_baselines3.common.type_aliases import TrainFrequencyUnit

from sb3_ct.common.martingale import ADVANTAGE_GRADIENTS
from sb3_ct.common.timing import check_discount_rate, is_duration


def outside_package_stacklevel() -> int:
    """The ``stacklevel`` that makes a warning issued by this package's caller name the first line outside it."""
    package = str(pathlib.Path(__file__).resolve().parent.parent)
    frame, level = sys._getframe(1), 1
    while frame.f_back is not None and str(pathlib.Path(frame.f_code.co_filename).resolve()).startswith(package):
        frame, level = frame.f_back, level + 1
    return level


def check_arguments(
    discount_rate: float | None,
    advantage_gradient: str,
    terminal_weight: float,
    critic_warmup_steps: int,
    train_time: float | None,
    buffer_time: float | None,
) -> None:
    """Refuse, saying what each is, arguments of :class:`~sb3_ct.common.off_policy.ContinuousTimeAlgorithm` out of range."""
    if discount_rate is not None:
        check_discount_rate(discount_rate)  # before SB3 builds anything
    if advantage_gradient not in ADVANTAGE_GRADIENTS:
        raise ValueError(f"advantage_gradient must be one of {ADVANTAGE_GRADIENTS}, got {advantage_gradient!r}.")
    if terminal_weight < 0:
        raise ValueError(f"terminal_weight (alpha) must be >= 0 (paper: 0.002), got {terminal_weight}.")
    if not (isinstance(critic_warmup_steps, int) and critic_warmup_steps >= 0):
        raise ValueError(
            f"critic_warmup_steps is a number of gradient steps (an int >= 0, 0 for none), got {critic_warmup_steps!r}."
        )
    if train_time is not None and not is_duration(train_time):
        raise ValueError(
            f"train_time is the physical time in seconds between updates and must be > 0 (or None to use "
            f"train_freq in steps), got {train_time!r}."
        )
    if buffer_time is not None and not is_duration(buffer_time):
        raise ValueError(
            f"buffer_time is the replay buffer's capacity in seconds of experience (over all envs) and must be > 0 "
            f"(or None to use buffer_size in transitions), got {buffer_time!r}."
        )


def timesteps_for_updates(model: OffPolicyAlgorithm, n_updates: int) -> int | None:
    """About how many timesteps from the start a run needs for ``n_updates`` gradient steps (``None``: per episode)."""
    if model.train_freq.unit != TrainFrequencyUnit.STEP or model.gradient_steps == 0:  # type: ignore[union-attr]
        return None
    steps_per_call = model.train_freq.frequency * model.n_envs  # type: ignore[union-attr]
    updates_per_call = model.gradient_steps if model.gradient_steps > 0 else steps_per_call
    return model.learning_starts + math.ceil(n_updates / updates_per_call) * steps_per_call


def warn_if_actor_untrained(model: Any) -> None:
    """Say so where ``learn()`` ended before the actor's first update: the policy is still the initial one."""
    if model.actor_updates > 0:
        return
    name = type(model).__name__
    first_actor_step = model.critic_warmup_steps + 1
    if model._n_updates > 0:
        ran = f"ran {model._n_updates} gradient steps"
    else:
        ran = (
            f"ran no gradient step in {model.num_timesteps} timesteps (learning_starts={model.learning_starts}, "
            f"train_freq={model.train_freq.frequency} {model.train_freq.unit.value}s)"
        )
    needed = timesteps_for_updates(model, first_actor_step)
    more = f" (its first step comes at about timestep {needed})" if needed is not None else ""
    if model.gradient_steps == 0:
        more = " with gradient_steps >= 1 (0 makes no update)"
    warnings.warn(
        f"{name}.learn() ended before the actor's first update, so the policy is still the initial one: it {ran}, "
        f"and the actor's first step is gradient step {first_actor_step} (critic_warmup_steps="
        f"{model.critic_warmup_steps}). Train for more timesteps{more}, or lower "
        "critic_warmup_steps or learning_starts.",
        stacklevel=outside_package_stacklevel(),
    )


def check_spaces(algorithm: str, observation_space: spaces.Space | None, action_space: spaces.Space | None) -> None:
    """Fail with a message that says what to use instead where ``algorithm`` cannot take these spaces."""
    if action_space is not None and not isinstance(action_space, spaces.Box):
        raise ValueError(
            f"{algorithm} needs a continuous (Box) action space, got {action_space}. "
            "For discrete actions use an algorithm such as DQN or PPO."
        )
    if isinstance(action_space, spaces.Box) and not (
        np.all(np.isfinite(action_space.low)) and np.all(np.isfinite(action_space.high))
    ):
        raise ValueError(
            f"{algorithm} needs a bounded action space (the actor is tanh-squashed into it), got {action_space}. "
            "Give the env finite action bounds that contain the actions you expect, e.g. [-5, 5] for LQ problems."
        )
    if observation_space is not None and not isinstance(observation_space, spaces.Box):
        raise ValueError(
            f"{algorithm} supports Box observation spaces only, got {observation_space}. "
            "Wrap a Dict observation space in gymnasium.wrappers.FlattenObservation."
        )


def check_saved_algorithm(
    path: str | pathlib.Path | io.BufferedIOBase, algorithm: type[BaseAlgorithm], custom_objects: dict[str, Any] | None
) -> None:
    """
    Refuse, naming both, a saved model of another algorithm than ``algorithm`` (which SB3's ``load`` would
    accept and break on later, or fail on with an unrelated message).

    :param path: the saved model (a ``.zip`` path or file object)
    :param algorithm: the class whose ``load`` was called
    :param custom_objects: as for ``load``
    """
    if isinstance(path, (str, pathlib.Path)):
        path = pathlib.Path(path)
        if not path.exists() and pathlib.Path(f"{path}.zip").exists():  # as SB3's load, which adds .zip
            path = pathlib.Path(f"{path}.zip")
        if not path.is_file():
            return  # SB3's load says what is missing
    position = path.tell() if isinstance(path, io.IOBase) else None
    try:
        with zipfile.ZipFile(path) as archive:
            data = json_to_data(archive.read("data").decode(), custom_objects)
    except (zipfile.BadZipFile, KeyError, json.JSONDecodeError):
        return  # not a model archive: SB3's load says so
    finally:
        if position is not None:
            path.seek(position)  # type: ignore[union-attr]
    saved_by = data.get("saved_by")
    policy_class = data.get("policy_class")
    if saved_by is None and isinstance(policy_class, type):
        if any(issubclass(policy_class, known) for known in algorithm.policy_aliases.values()):
            return  # saved by an older version of this package
        module = policy_class.__module__
        sb3_names = {"td3": "TD3 or DDPG"}  # DDPG uses TD3's policy
        if module.startswith("stable_baselines3."):
            package = module.split(".")[1]
            saved_by = f"SB3's {sb3_names.get(package, package.upper())}"
        else:
            saved_by = "another algorithm"
        saved_by += f" (its policy is {policy_class.__name__})"
    if saved_by is not None and saved_by != algorithm.__name__:
        raise ValueError(
            f"{path} holds a model saved by {saved_by}, not by {algorithm.__name__}: load it with that algorithm's "
            f"load(), or train a {algorithm.__name__} model."
        )
