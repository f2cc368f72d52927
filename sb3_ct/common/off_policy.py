"""Base class of the continuous-time off-policy algorithms (CT-DDPG, DAU, CT-SPG)."""

from __future__ import annotations

import io
import json
import math
import pathlib
import sys
import warnings
import zipfile
from collections import deque
from typing import Any, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.save_util import json_to_data
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule, TrainFreq, TrainFrequencyUnit
from stable_baselines3.common.utils import safe_mean
from stable_baselines3.common.vec_env import VecEnv

from sb3_ct.common.buffers import SequenceReplayBuffer, TerminalSamples, WindowSamples
from sb3_ct.common.integral_return import INTEGRAL_EPISODE_KEY, with_integral_return
from sb3_ct.common.martingale import (
    ADVANTAGE_GRADIENTS,
    first_step_martingale_targets,
    restrict_advantage_gradient,
    windowed_martingale_target,
)
from sb3_ct.common.noise import vectorize_action_noise

WindowLength = int | tuple[int, int]
SelfContinuousTimeAlgorithm = TypeVar("SelfContinuousTimeAlgorithm", bound="ContinuousTimeAlgorithm")


def env_attribute(env: VecEnv, name: str) -> Any:
    """
    The first env's attribute ``name`` (looked up through its wrappers), or ``None`` where it has none.

    It asks ``has_attr`` first: in a ``SubprocVecEnv`` a ``get_attr`` of a missing attribute raises in the
    worker process, which then dies and takes the vector env with it.
    """
    return env.get_attr(name, indices=0)[0] if env.has_attr(name) else None


def resolve_dt(env: VecEnv | None, dt: float | None, algorithm: str) -> float | None:
    """
    The step size ``h`` in seconds: ``dt`` if given, else the env's ``dt`` attribute.

    :param env: the (vectorized) training env, or ``None`` when loading without one
    :param dt: explicit step size, overrides the env's
    :param algorithm: name used in error messages
    :return: the step size, or ``None`` when neither is known yet (loading)
    """
    env_dt = env_attribute(env, "dt") if env is not None else None
    if dt is None and env is not None:
        dt = env_dt
        if dt is None:
            raise ValueError(
                f"{algorithm} needs the env's step size h in seconds, but the env has no `dt` attribute "
                f"(env.unwrapped.dt). Pass it explicitly, e.g. {algorithm}('MlpPolicy', env, dt=0.05), "
                "or use an env of sb3_ct.envs."
            )
    if dt is None:
        return None
    dt = float(dt)
    if not math.isfinite(dt) or dt <= 0:
        raise ValueError(f"{algorithm} needs a positive, finite step size dt (seconds per env step), got {dt}.")
    if isinstance(env_dt, (int, float)) and not math.isclose(float(env_dt), dt, rel_tol=1e-9):
        warnings.warn(
            f"{algorithm} was given dt={dt}, but the env's step size is dt={env_dt} s: the discount, the window "
            f"lengths in seconds and the integral returns use dt={dt}. Leave dt out to follow the env.",
            stacklevel=3,
        )
    return dt


# the attribute through which an env states its own discount rate beta (per second), as ``dt`` states its step
DISCOUNT_RATE_ATTRIBUTE = "discount_rate"
# the discount rate of an env that states none: the paper's
DEFAULT_DISCOUNT_RATE = 0.8


def check_discount_rate(discount_rate: Any) -> float:
    """``discount_rate`` as a float, or a clear error where it is not a rate >= 0 per second."""
    if not (isinstance(discount_rate, (int, float)) and math.isfinite(discount_rate) and discount_rate >= 0):
        raise ValueError(
            f"discount_rate is the discount rate beta per second and must be >= 0 (paper: 0.8), got {discount_rate}."
        )
    return float(discount_rate)


def resolve_discount_rate(env: VecEnv | None, discount_rate: float | None, algorithm: str) -> float:
    """
    The discount rate ``beta`` per second: the env's own (its ``discount_rate`` attribute, as the LQ envs'
    ``beta``) where it states one, else ``discount_rate``, else 0.8 (the paper's).

    :param env: the (vectorized) training env, or ``None``
    :param discount_rate: the rate given to the algorithm, or ``None`` to follow the env
    :param algorithm: name used in error messages
    :raises ValueError: if ``discount_rate`` is given and differs from the env's: the env's exact values and
        scores use its own rate, so training with another would optimize another objective
    """
    env_rate = env_attribute(env, DISCOUNT_RATE_ATTRIBUTE) if env is not None else None
    if env_rate is not None:
        env_rate = check_discount_rate(env_rate)
    if discount_rate is None:
        return DEFAULT_DISCOUNT_RATE if env_rate is None else env_rate
    discount_rate = check_discount_rate(discount_rate)
    if env_rate is not None and not math.isclose(discount_rate, env_rate, rel_tol=1e-9, abs_tol=1e-12):
        raise ValueError(
            f"{algorithm} was given discount_rate={discount_rate:g}, but the env states its own discount rate "
            f"{env_rate:g} per second (env.unwrapped.discount_rate), which its exact values and scores use. Leave "
            f"discount_rate out to follow the env, or make the env with the rate you want (for the LQ envs "
            f"beta={discount_rate:g})."
        )
    return discount_rate


def outside_package_stacklevel() -> int:
    """The ``stacklevel`` that makes a warning issued by this package's caller name the first line outside it."""
    package = str(pathlib.Path(__file__).resolve().parent.parent)
    frame, level = sys._getframe(1), 1
    while frame.f_back is not None and str(pathlib.Path(frame.f_code.co_filename).resolve()).startswith(package):
        frame, level = frame.f_back, level + 1
    return level


def is_duration(seconds: Any) -> bool:
    """Whether ``seconds`` is a finite number of seconds > 0 (the ``*_time`` arguments)."""
    return isinstance(seconds, (int, float)) and math.isfinite(seconds) and seconds > 0


def steps_of_duration(seconds: float, dt: float) -> int:
    """The number of steps of ``dt`` seconds closest to ``seconds``, at least one."""
    return max(1, round(seconds / dt))


def gamma_hint(algorithm: str, gamma: Any, dt: float | None = None) -> str:
    """The message for a per-step ``gamma`` given to a continuous-time algorithm: the discount here is a rate."""
    message = (
        f"{algorithm} takes no gamma: its discount is the rate discount_rate (beta, per second), and the per-step "
        "factor follows the env's step size h as gamma = exp(-discount_rate * h)."
    )
    if isinstance(gamma, (int, float)) and 0 < gamma <= 1:
        h, which = (dt, "") if dt else (0.05, " (with your env's h in place of 0.05)")
        message += f" gamma={gamma} at h={h:g} s is discount_rate={-math.log(gamma) / h:.4g}{which}; the paper uses 0.8."
    return message


class ContinuousTimeAlgorithm(OffPolicyAlgorithm):
    """
    Shared machinery of the continuous-time algorithms on top of SB3's ``OffPolicyAlgorithm``.

    It resolves the step size ``h`` (``dt``), turns the discount rate ``beta`` into SB3's per-step
    ``gamma = exp(-beta h)``, defaults to :class:`SequenceReplayBuffer`, draws window lengths,
    checks the spaces, and logs the integral return of each episode::

        sum_k exp(-beta t_k) r_k h + exp(-beta T) g(x_T)      (rollout/ep_integral_return_mean)
        sum_k r_k h + g(x_T)                                   (rollout/ep_undiscounted_return_mean)

    Subclasses implement ``train``. Parameters are documented on the subclasses.
    """

    replay_buffer: SequenceReplayBuffer  # type: ignore[assignment]
    value_target: th.nn.Module

    def __new__(cls, *args: Any, **kwargs: Any):
        # before Python's bare "unexpected keyword argument 'gamma'": say what the discount is here
        if "gamma" in kwargs:
            raise TypeError(gamma_hint(cls.__name__, kwargs["gamma"], kwargs.get("dt")))
        return super().__new__(cls)

    def __init__(
        self,
        policy: str | type[BasePolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule,
        buffer_size: int,
        learning_starts: int,
        batch_size: int,
        tau: float,
        train_freq: int | tuple[int, str],
        gradient_steps: int,
        action_noise: ActionNoise | None,
        replay_buffer_class: type[ReplayBuffer] | None,
        replay_buffer_kwargs: dict[str, Any] | None,
        window_length: WindowLength,
        window_time: float | tuple[float, float] | None,
        discount_rate: float | None,
        terminal_weight: float,
        advantage_gradient: str,
        dt: float | None,
        policy_kwargs: dict[str, Any] | None,
        stats_window_size: int,
        tensorboard_log: str | None,
        verbose: int,
        seed: int | None,
        device: th.device | str,
        sde_support: bool = False,
        critic_warmup_steps: int = 0,
        train_time: float | None = None,
        buffer_time: float | None = None,
    ):
        name = type(self).__name__
        if not isinstance(env, str) and env is not None:
            # before SB3's own checks, whose messages do not say what to do
            self.check_spaces(env.observation_space, env.action_space)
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
        super().__init__(
            policy,
            env,
            learning_rate,
            buffer_size,
            learning_starts,
            batch_size,
            tau,
            1.0,  # gamma, set from discount_rate and dt below
            train_freq,
            gradient_steps,
            action_noise=action_noise,
            replay_buffer_class=replay_buffer_class,
            replay_buffer_kwargs=replay_buffer_kwargs,
            optimize_memory_usage=False,
            policy_kwargs=policy_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            seed=seed,
            sde_support=sde_support,
            supported_action_spaces=None,  # checked below, with a message that says what to do
            support_multi_env=True,
        )
        self.check_spaces(getattr(self, "observation_space", None), getattr(self, "action_space", None))
        self.discount_rate = resolve_discount_rate(self.env, discount_rate, name)
        # an explicit rate stays when the env changes (set_env, load: refused if the new env states another);
        # otherwise the rate follows the env's, as dt does
        self.discount_rate_is_explicit = discount_rate is not None
        self.terminal_weight = float(terminal_weight)
        self.advantage_gradient = advantage_gradient
        self.critic_warmup_steps = critic_warmup_steps
        self.dt = resolve_dt(self.env, dt, name)
        # an explicit dt stays when the env changes (set_env, load); otherwise dt follows the env's
        self.dt_is_explicit = dt is not None
        self.saved_by = name  # read back by load(), which refuses models of other algorithms
        self.window_length = window_length
        self.window_time = window_time
        self.train_time = train_time
        self.buffer_time = buffer_time
        self._window_range: tuple[int, int] | None = None
        if self.dt is not None:
            self._window_range = self._resolve_window_range()
        # integral returns of the last finished episodes, and how many episodes finished in all
        self.ep_integral_buffer: deque[dict[str, float]] = deque(maxlen=stats_window_size)
        self.n_integral_episodes = 0

    @classmethod
    def check_spaces(cls, observation_space: spaces.Space | None, action_space: spaces.Space | None) -> None:
        """Fail with a message that says what to use instead where the algorithm cannot take these spaces."""
        name = cls.__name__
        if action_space is not None and not isinstance(action_space, spaces.Box):
            raise ValueError(
                f"{name} needs a continuous (Box) action space, got {action_space}. "
                "For discrete actions use an algorithm such as DQN or PPO."
            )
        if isinstance(action_space, spaces.Box) and not (
            np.all(np.isfinite(action_space.low)) and np.all(np.isfinite(action_space.high))
        ):
            raise ValueError(
                f"{name} needs a bounded action space (the actor is tanh-squashed into it), got {action_space}. "
                "Give the env finite action bounds that contain the actions you expect, e.g. [-5, 5] for LQ problems."
            )
        if observation_space is not None and not isinstance(observation_space, spaces.Box):
            raise ValueError(
                f"{name} supports Box observation spaces only, got {observation_space}. "
                "Wrap a Dict observation space in gymnasium.wrappers.FlattenObservation."
            )

    def _resolve_window_range(self) -> tuple[int, int]:
        """The inclusive range ``(low, high)`` from which each gradient step draws its window length."""
        assert self.dt is not None
        if self.window_time is not None:
            return self._window_range_in_time(self.window_time, self.dt)
        window = self.window_length
        if isinstance(window, (list, tuple)):
            if len(window) != 2:
                raise ValueError(f"window_length must be an int or a (low, high) pair, got {window!r}.")
            low, high = int(window[0]), int(window[1])
        else:
            low = high = int(window)
        if low < 1 or high < low:
            raise ValueError(
                f"window_length must be >= 1 (an int, or a (low, high) pair with 1 <= low <= high), got {window!r}."
            )
        return low, high

    @staticmethod
    def _window_range_in_time(window_time: float | tuple[float, float], dt: float) -> tuple[int, int]:
        """``L = round(delta / h)``, or the range of ``round(low / h) .. round(high / h)``, never below one step."""
        durations = tuple(window_time) if isinstance(window_time, (list, tuple)) else (window_time, window_time)
        if (
            len(durations) != 2
            or not all(isinstance(d, (int, float)) and d > 0 for d in durations)
            or durations[1] < durations[0]
        ):
            raise ValueError(
                "window_time must be a duration in seconds > 0, or a (low, high) pair with 0 < low <= high, "
                f"got {window_time!r}."
            )
        if durations[1] < dt / 2:
            raise ValueError(
                f"window_time={window_time} s is shorter than one step h={dt} s: "
                f"use window_time >= h, or set window_length instead."
            )
        low, high = (steps_of_duration(duration, dt) for duration in durations)
        return low, high

    def _setup_model(self) -> None:
        name = type(self).__name__
        if self.dt is None:
            raise ValueError(f"{name} has no step size: pass dt=... or an env with a `dt` attribute.")
        # re-derived on every set-up, so that overrides given to load() (window_length=...) take effect
        self._window_range = self._resolve_window_range()
        self.gamma = math.exp(-self.discount_rate * self.dt)
        if self.replay_buffer_class is None:
            self.replay_buffer_class = SequenceReplayBuffer
        elif not issubclass(self.replay_buffer_class, SequenceReplayBuffer):
            raise ValueError(
                f"{name} samples windows of transitions and needs replay_buffer_class=SequenceReplayBuffer "
                f"(or a subclass), got {self.replay_buffer_class.__name__}."
            )
        self._resolve_buffer_size()
        super()._setup_model()
        self._resolve_train_freq()
        # every policy of the package has an actor, a critic (advantage or q, and value) and a target value
        self.actor = self.policy.actor  # type: ignore[assignment]
        self.critic = self.policy.critic  # type: ignore[assignment]
        self.value_target = self.policy.value_target  # type: ignore[assignment]

    # --- the step size follows the env ----------------------------------------------------

    def set_env(self, env: GymEnv, force_reset: bool = True) -> None:
        """
        Set the env to learn on, as SB3's ``set_env``; the step size ``dt`` follows the new env's (unless ``dt``
        was given explicitly), and with it ``gamma = exp(-beta h)``, a ``window_time`` window length and a
        ``train_time`` update frequency; so does ``discount_rate`` where the new env states one.

        :raises ValueError: if the step size changes while the replay buffer holds transitions of the old one, or
            the new env states another discount rate than one given explicitly
        """
        super().set_env(env, force_reset)
        self._follow_env_step_size()

    @classmethod
    def load(  # type: ignore[override]
        cls: type[SelfContinuousTimeAlgorithm],
        path: str | pathlib.Path | io.BufferedIOBase,
        env: GymEnv | None = None,
        device: th.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs,
    ) -> SelfContinuousTimeAlgorithm:
        """
        Load a model, as SB3's ``load``. With ``env``, the step size follows that env's (see :meth:`set_env`);
        keyword arguments override saved attributes and take effect (``window_length=3`` draws ``L = 3``; an
        explicit ``buffer_size``, as ``buffer_size=1`` to predict only, wins over a saved ``buffer_time``).

        :raises ValueError: if ``path`` holds a model saved by another algorithm (or by SB3)
        """
        check_saved_algorithm(path, cls, custom_objects)
        if "buffer_size" in kwargs:
            kwargs.setdefault("buffer_time", None)
        model = super().load(path, env, device, custom_objects, print_system_info, force_reset, **kwargs)
        if "discount_rate" in kwargs:
            model.discount_rate = check_discount_rate(kwargs["discount_rate"])
            model.discount_rate_is_explicit = True
        if "dt" in kwargs:
            model.dt_is_explicit = True
        if env is not None:
            model._follow_env_step_size()
        return model

    def _follow_env_discount_rate(self) -> None:
        """Take the current env's discount rate where it states one and the model's rate was not given explicitly."""
        assert self.env is not None
        env_rate = env_attribute(self.env, DISCOUNT_RATE_ATTRIBUTE)
        if env_rate is None or math.isclose(float(env_rate), self.discount_rate, rel_tol=1e-9, abs_tol=1e-12):
            return
        name = type(self).__name__
        if self.discount_rate_is_explicit:
            resolve_discount_rate(self.env, self.discount_rate, name)  # raises, naming both rates
        if self.verbose >= 1:
            print(f"{name}: the env's discount rate is {float(env_rate):g} per second (was {self.discount_rate:g})")
        self.discount_rate = check_discount_rate(env_rate)

    def _follow_env_step_size(self) -> None:
        """
        Re-derive ``discount_rate``, ``dt``, ``gamma``, the window range and a ``train_time`` update frequency from
        the current env.
        """
        assert self.env is not None and self.dt is not None
        name = type(self).__name__
        self._follow_env_discount_rate()
        env_dt = env_attribute(self.env, "dt")
        if getattr(self, "dt_is_explicit", False) or not isinstance(env_dt, (int, float)):
            if isinstance(env_dt, (int, float)) and not math.isclose(float(env_dt), self.dt, rel_tol=1e-9):
                warnings.warn(f"{name} keeps its explicit dt={self.dt}, but the new env's step size is dt={env_dt} s.")
            self.gamma = math.exp(-self.discount_rate * self.dt)
            return
        env_dt = resolve_dt(None, env_dt, name)
        assert env_dt is not None and self.dt is not None
        if not math.isclose(env_dt, self.dt, rel_tol=1e-9):
            buffer = getattr(self, "replay_buffer", None)
            if buffer is not None and buffer.size() > 0:
                raise ValueError(
                    f"The new env's step size is h={env_dt} s, but {name}'s replay buffer holds {buffer.size()} "
                    f"transitions of h={self.dt} s, whose windows would mix two step sizes. Empty it first "
                    "(model.replay_buffer.reset()), or keep the env's step size."
                )
            if self.verbose >= 1:
                print(f"{name}: the env's step size is h={env_dt} s (was {self.dt} s)")
            self.dt = env_dt
            if self._resolve_buffer_size() and buffer is not None:
                # empty (checked above): the same seconds of experience at the new h
                self.replay_buffer = type(buffer)(
                    self.buffer_size,
                    self.observation_space,
                    self.action_space,
                    device=self.device,
                    n_envs=self.n_envs,
                    optimize_memory_usage=self.optimize_memory_usage,
                    **self.replay_buffer_kwargs,
                )
        self.gamma = math.exp(-self.discount_rate * self.dt)
        self._window_range = self._resolve_window_range()
        self._resolve_train_freq()

    def _resolve_buffer_size(self) -> bool:
        """With ``buffer_time``, hold ``round(buffer_time / h)`` transitions (over all envs); whether it applies."""
        if getattr(self, "buffer_time", None) is None:
            return False
        assert self.dt is not None and self.buffer_time is not None
        self.buffer_size = steps_of_duration(self.buffer_time, self.dt)
        return True

    def _resolve_train_freq(self) -> None:
        """With ``train_time``, update every ``round(train_time / h)`` steps (at least one): the same time at any ``h``."""
        if self.train_time is None:
            return
        assert self.dt is not None
        self.train_freq = TrainFreq(steps_of_duration(self.train_time, self.dt), TrainFrequencyUnit.STEP)  # type: ignore[assignment]

    def draw_window_length(self) -> int:
        """Window length ``L`` for one gradient step, uniform on the configured range."""
        assert self._window_range is not None
        low, high = self._window_range
        return low if low == high else int(np.random.randint(low, high + 1))

    # --- pieces of every train step ---------------------------------------------------------

    def _sample_windows_and_terminals(
        self, batch_size: int, window_length: int | None = None
    ) -> tuple[int, WindowSamples, TerminalSamples | None]:
        """Draw ``L`` (unless given) and sample ``batch_size`` windows of ``L`` steps and ``batch_size`` episode ends."""
        if window_length is None:
            window_length = self.draw_window_length()
        windows = self.replay_buffer.sample_windows(batch_size, window_length, env=self._vec_normalize_env)
        terminal = self.replay_buffer.sample_terminal(batch_size, env=self._vec_normalize_env)
        return window_length, windows, terminal

    def window_start_target(self, windows: WindowSamples) -> th.Tensor:
        """
        ``(B,)`` target of ``V(x_k)`` at the window starts in the martingale loss, with the current policy
        (used by the gradient noise-to-signal measurements). Implemented by each algorithm.
        """
        raise NotImplementedError

    def _actor_step_due(self) -> bool:
        """Whether this gradient step (``self._n_updates``, counted from 1) also updates the actor."""
        return self._n_updates > self.critic_warmup_steps

    @property
    def actor_updates(self) -> int:
        """The actor's gradient steps so far: one with each critic step after the first ``critic_warmup_steps``."""
        return max(0, self._n_updates - self.critic_warmup_steps)

    def _timesteps_for_updates(self, n_updates: int) -> int | None:
        """About how many timesteps from the start a run needs for ``n_updates`` gradient steps (``None``: per episode)."""
        if self.train_freq.unit != TrainFrequencyUnit.STEP or self.gradient_steps == 0:  # type: ignore[union-attr]
            return None
        steps_per_call = self.train_freq.frequency * self.n_envs  # type: ignore[union-attr]
        updates_per_call = self.gradient_steps if self.gradient_steps > 0 else steps_per_call
        return self.learning_starts + math.ceil(n_updates / updates_per_call) * steps_per_call

    def _warn_if_actor_untrained(self) -> None:
        """Say so where ``learn()`` ended before the actor's first update: the policy is still the initial one."""
        if self.actor_updates > 0:
            return
        name = type(self).__name__
        first_actor_step = self.critic_warmup_steps + 1
        if self._n_updates > 0:
            ran = f"ran {self._n_updates} gradient steps"
        else:
            ran = (
                f"ran no gradient step in {self.num_timesteps} timesteps (learning_starts={self.learning_starts}, "
                f"train_freq={self.train_freq.frequency} {self.train_freq.unit.value}s)"  # type: ignore[union-attr]
            )
        needed = self._timesteps_for_updates(first_actor_step)
        more = f" (its first step comes at about timestep {needed})" if needed is not None else ""
        if self.gradient_steps == 0:
            more = " with gradient_steps >= 1 (0 makes no update)"
        warnings.warn(
            f"{name}.learn() ended before the actor's first update, so the policy is still the initial one: it {ran}, "
            f"and the actor's first step is gradient step {first_actor_step} (critic_warmup_steps="
            f"{self.critic_warmup_steps}). Train for more timesteps{more}, or lower "
            "critic_warmup_steps or learning_starts.",
            stacklevel=outside_package_stacklevel(),
        )

    def learn(  # type: ignore[override]
        self: SelfContinuousTimeAlgorithm,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfContinuousTimeAlgorithm:
        """
        SB3's ``learn`` (``tb_log_name`` defaults to the algorithm's name); warns where it ends before the actor's
        first update (see :attr:`actor_updates`).
        """
        super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name or type(self).__name__,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )
        self._warn_if_actor_untrained()
        return self

    def _advantage_loss_key(self) -> str | None:
        """The log key (under ``train/``) of the advantage's loss beyond ``L_M`` (the first step's), if any."""
        return "first_step_loss" if self.advantage_gradient == "first_step" else None

    def _window_targets(self, windows: WindowSamples, advantage_rates: th.Tensor) -> th.Tensor:
        """
        The martingale targets of ``advantage_gradient``'s estimator from the windows' advantage rates of the taken
        actions (with their gradients): ``(B,)`` window targets (``"window_start"``, ``"window"``, and
        ``"first_step"`` on one-step windows) or ``(B, 2)`` window and first-step targets (``"first_step"``), for
        :meth:`_split_targets`. Every bootstrap is the target value network.

        :param windows: the sampled windows
        :param advantage_rates: ``(B, L)`` advantage rates ``q`` of the windows' steps
        """
        assert self.dt is not None
        estimator = self._window_estimator(windows.mask.shape[1])
        batch = len(windows.mask)
        states = [windows.next_observations]
        if estimator == "first_step":
            states.append(windows.observations[:, 1])
        with th.no_grad():  # one pass of the target network over every state it bootstraps from
            values = self.value_target(th.cat(states))
        bootstrap_values = values[:batch]
        data = (
            windows.rewards,
            restrict_advantage_gradient(advantage_rates, estimator),
            windows.mask,
            bootstrap_values,
        )
        ends = (windows.terminated, windows.terminal_rewards)
        if estimator == "first_step":
            return first_step_martingale_targets(
                *data, values[batch:], *ends, dt=self.dt, discount_rate=self.discount_rate
            )
        return windowed_martingale_target(*data, *ends, dt=self.dt, discount_rate=self.discount_rate)

    def _window_estimator(self, window_length: int) -> str:
        """``advantage_gradient`` for windows of ``window_length`` steps: ``"first_step"`` fits one-step windows as
        ``"window_start"`` does (to their whole residual)."""
        if self.advantage_gradient == "first_step" and window_length <= 1:
            return "window_start"
        return self.advantage_gradient

    def _split_targets(self, windows: WindowSamples, targets: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """
        The window-start target of ``L_M`` and the advantage's loss beyond it: for ``"first_step"``
        ``mean_batch (V'(x_k) - G_1)^2`` with ``G_1`` of
        :func:`~sb3_ct.common.martingale.first_step_martingale_targets` and ``V'`` the target value network (no
        gradient), the same network as the bootstraps; ``theta`` learns from the full window (in ``L_M``) alone.

        :param windows: the sampled windows
        :param targets: the targets of :meth:`_window_targets`
        :return: ``(B,)`` targets of ``V(x_k)`` and the advantage's extra loss (0 but for ``"first_step"`` on
            windows of more than one step)
        """
        if targets.ndim == 1:
            return targets, th.zeros((), device=self.device)
        with th.no_grad():
            start_values = self._tail_baseline(windows.observations[:, 0])
        return targets[:, 0], ((start_values - targets[:, 1]) ** 2).mean()

    def _tail_baseline(self, states: th.Tensor) -> th.Tensor:
        """The value the first step's target is compared with: the target value network (see ``_split_targets``)."""
        return self.value_target(states)

    def _value_losses(
        self,
        value_net: th.nn.Module,
        start_states: th.Tensor,
        target: th.Tensor,
        terminal: TerminalSamples | None,
        weights: th.Tensor | None = None,
    ) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        """
        Martingale loss ``L_M = mean (V(x_k) - target)^2`` (eq. 4.3) and terminal value constraint
        ``L_C = mean (V(x_T) - g(x_T))^2``, with one pass of the value network over both batches.

        :param weights: ``(B,)`` weights of the windows' squared residuals in ``L_M`` (a weighted
            least-squares fit), or ``None`` for the paper's equal weights
        :return: ``(L_M, L_C, residuals)``; ``L_C`` is 0 while no episode has ended; the ``(B,)`` residuals
            ``V(x_k) - target`` come without gradient
        """
        if terminal is None:
            start_values, terminal_loss = value_net(start_states), th.zeros((), device=self.device)
        else:
            values = value_net(th.cat([start_states, terminal.observations]))
            start_values, terminal_values = values.split([len(start_states), len(terminal.observations)])
            terminal_loss = ((terminal_values - terminal.terminal_rewards) ** 2).mean()
        residuals = start_values - target
        squared = residuals**2 if weights is None else weights * residuals**2
        return squared.mean(), terminal_loss, residuals.detach()

    @staticmethod
    def _polyak_update(average: th.nn.Module, source: th.nn.Module, weight: float) -> None:
        """
        ``average <- (1 - weight) average + weight source`` over all parameters: SB3's ``polyak_update`` as one
        fused ``lerp`` (an eighth of its cost for a ``[64, 64]`` network, which matters at one gradient step per
        few env steps).
        """
        with th.no_grad():
            th._foreach_lerp_(list(average.parameters()), list(source.parameters()), weight)

    def _update_value_target(self, value_net: th.nn.Module, value_target: th.nn.Module) -> None:
        """Polyak averaging of the target value network, ``theta' <- (1 - tau) theta' + tau theta``."""
        self._polyak_update(value_target, value_net, self.tau)

    def _check_finite(self, loss: th.Tensor, name: str) -> None:
        """Stop training on a non-finite loss, before it reaches the networks' weights."""
        if not th.isfinite(loss):
            raise FloatingPointError(
                f"{type(self).__name__}: the {name} is {loss.item()} at gradient step {self._n_updates} "
                f"(timestep {self.num_timesteps}); training stopped before the networks were corrupted. "
                "Lower the learning rate, check the env's rewards and observations, or normalize them with VecNormalize."
            )

    def _record_train_logs(self, logs: dict[str, list[float]]) -> None:
        """Log the mean of each per-step list under ``train/<key>``, plus SB3's ``train/n_updates``."""
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        for key, values in logs.items():
            if values:
                self.logger.record(f"train/{key}", float(np.mean(values)))

    # --- integral return of each episode -------------------------------------------------

    def _setup_learn(self, total_timesteps, callback=None, reset_num_timesteps=True, tb_log_name="run", progress_bar=False):
        self._check_window_fits_episode()
        assert self.env is not None and self.dt is not None
        # before SB3's set-up, which resets the env through the wrapper
        self.env = with_integral_return(self.env, self.dt, self.discount_rate)
        self.action_noise = vectorize_action_noise(self.action_noise, self.env.num_envs)
        return super()._setup_learn(total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar)

    def _episode_steps(self) -> int | None:
        """Steps in an episode of the training env, where it says (time limit or LQ horizon)."""
        assert self.env is not None and self.dt is not None
        horizon_steps = env_attribute(self.env, "horizon_steps")
        time_limit = env_attribute(self.env, "_max_episode_steps")  # the outermost TimeLimit's
        if isinstance(horizon_steps, int) and isinstance(time_limit, int) and time_limit != horizon_steps:
            raise ValueError(
                f"The env's episodes last {horizon_steps} steps of h={self.dt} s (its horizon T), but a TimeLimit "
                f"wrapped around it says max_episode_steps={time_limit}: the time features and the terminal payoff "
                f"follow T. Set the episode length in seconds with the env's horizon=... kwarg "
                f"(horizon={time_limit * self.dt:g} for {time_limit} steps) instead of max_episode_steps."
            )
        for steps in (horizon_steps, time_limit):
            if isinstance(steps, int) and steps > 0:
                return steps
        return None

    def _check_window_fits_episode(self) -> None:
        assert self._window_range is not None and self.dt is not None
        shortest_window = self._window_range[0]
        steps = self._episode_steps() if self.env is not None else None
        if steps is not None and shortest_window > steps:
            raise ValueError(
                f"window_length {shortest_window} is longer than the env's episodes ({steps} steps of h={self.dt} s): "
                f"every window would be cut at the episode end. Use window_length <= {steps} "
                f"(or window_time <= {steps * self.dt:g} s)."
            )

    def _check_finite_transition(self, new_obs: Any, reward: np.ndarray) -> None:
        """Reject NaN or infinite rewards and observations before they reach the buffer."""
        observations = new_obs.values() if isinstance(new_obs, dict) else [new_obs]
        if np.all(np.isfinite(reward)) and all(np.all(np.isfinite(obs)) for obs in observations):
            return
        assert self.env is not None
        spec = env_attribute(self.env, "spec")
        name = spec.id if spec is not None else type(self.env.unwrapped).__name__
        what = "reward" if not np.all(np.isfinite(reward)) else "observation"
        raise ValueError(
            f"The env {name} returned a non-finite {what} at timestep {self.num_timesteps} "
            f"(rewards {reward}); {type(self).__name__} stopped before storing it. "
            "Fix the env, or clip its outputs with a wrapper."
        )

    def _store_transition(self, replay_buffer, buffer_action, new_obs, reward, dones, infos) -> None:
        self._check_finite_transition(new_obs, reward)
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)

    def _update_info_buffer(self, infos: list[dict[str, Any]], dones: np.ndarray | None = None) -> None:
        super()._update_info_buffer(infos, dones)
        for info in infos:
            episode = info.get(INTEGRAL_EPISODE_KEY)
            if episode is not None:
                self.ep_integral_buffer.append({**episode, "timesteps": self.num_timesteps})
                self.n_integral_episodes += 1

    def dump_logs(self) -> None:
        if len(self.ep_integral_buffer) > 0:
            for key in ("integral_return", "undiscounted_return"):
                self.logger.record(f"rollout/ep_{key}_mean", safe_mean([ep[key] for ep in self.ep_integral_buffer]))
        super().dump_logs()

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "actor", "critic", "value_target"]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return ["policy", "actor.optimizer", "critic.optimizer"], []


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
