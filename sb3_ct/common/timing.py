"""
The step size, durations and discount of the continuous-time algorithms: ``h`` from the env (its ``dt``), the discount
rate ``beta`` per second and SB3's per-step ``gamma = exp(-beta h)``, arguments in seconds turned into steps, and
the mixin that re-derives them when the algorithm gets a new env (``set_env``, ``load``).
"""

from __future__ import annotations

import math
import warnings
from typing import Any

from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.type_aliases import GymEnv, TrainFreq, TrainFrequencyUnit
from stable_baselines3.common.vec_env import VecEnv

WindowLength = int | tuple[int, int]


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


def window_range(
    window_length: WindowLength, window_time: float | tuple[float, float] | None, dt: float
) -> tuple[int, int]:
    """
    The inclusive range ``(low, high)`` from which each gradient step draws its window length: ``window_length``
    steps, or with ``window_time`` (seconds, or a ``(low, high)`` range) ``L = round(delta / h)``, never below one step.
    """
    if window_time is not None:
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
    if isinstance(window_length, (list, tuple)):
        if len(window_length) != 2:
            raise ValueError(f"window_length must be an int or a (low, high) pair, got {window_length!r}.")
        low, high = int(window_length[0]), int(window_length[1])
    else:
        low = high = int(window_length)
    if low < 1 or high < low:
        raise ValueError(
            f"window_length must be >= 1 (an int, or a (low, high) pair with 1 <= low <= high), got {window_length!r}."
        )
    return low, high


class FollowsEnvTiming:
    """
    Mixin of :class:`~sb3_ct.common.off_policy.ContinuousTimeAlgorithm`: when the algorithm gets a new env
    (``set_env``, ``load(path, env=...)``), its step size ``dt`` follows the env's (unless given explicitly), and
    with it ``gamma``, a ``window_time`` window range, a ``train_time`` update frequency and a ``buffer_time``
    capacity; so does ``discount_rate`` where the new env states one.
    """

    env: VecEnv | None
    dt: float | None
    dt_is_explicit: bool
    discount_rate: float
    discount_rate_is_explicit: bool
    gamma: float
    verbose: int
    window_length: WindowLength
    window_time: float | tuple[float, float] | None
    _window_range: tuple[int, int] | None
    train_time: float | None
    buffer_time: float | None
    buffer_size: int
    train_freq: Any  # SB3's TrainFreq once the model is set up
    replay_buffer: ReplayBuffer | None
    observation_space: Any
    action_space: Any
    device: Any
    n_envs: int
    optimize_memory_usage: bool
    replay_buffer_kwargs: dict[str, Any]

    def set_env(self, env: GymEnv, force_reset: bool = True) -> None:
        """
        Set the env to learn on, as SB3's ``set_env``; the step size ``dt`` follows the new env's (unless ``dt``
        was given explicitly), and with it ``gamma = exp(-beta h)``, a ``window_time`` window length and a
        ``train_time`` update frequency; so does ``discount_rate`` where the new env states one.

        :raises ValueError: if the step size changes while the replay buffer holds transitions of the old one, or
            the new env states another discount rate than one given explicitly
        """
        super().set_env(env, force_reset)  # type: ignore[misc]
        self._follow_env_timing()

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

    def _follow_env_timing(self) -> None:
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
            self._apply_buffer_time()
            if getattr(self, "buffer_time", None) is not None and buffer is not None:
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
        self._window_range = window_range(self.window_length, self.window_time, self.dt)
        self._apply_train_time()

    def _apply_buffer_time(self) -> None:
        """With ``buffer_time``, hold ``round(buffer_time / h)`` transitions (over all envs)."""
        if getattr(self, "buffer_time", None) is None:
            return
        assert self.dt is not None and self.buffer_time is not None
        self.buffer_size = steps_of_duration(self.buffer_time, self.dt)

    def _apply_train_time(self) -> None:
        """With ``train_time``, update every ``round(train_time / h)`` steps (at least one): the same time at any ``h``."""
        if self.train_time is None:
            return
        assert self.dt is not None
        self.train_freq = TrainFreq(steps_of_duration(self.train_time, self.dt), TrainFrequencyUnit.STEP)
