"""
One-dimensional stochastic linear-quadratic (LQ) control problems with exact solutions
(paper Section 5.1, docs/environments.md).

    dX = (A X + B a) dt + (C X + D a) dW,            X_0 ~ Unif[x_low, x_high]
    reward rate  r = -(Q X^2 + R a^2 + 2 S X a),     terminal payoff  g = -G (X_T - w)^2

The optimal value is ``V(t, x) = -(k2 x^2 + k1 x + k0)`` with ``k2, k1, k0`` solving the Riccati
system below, integrated backward from ``T`` with a fine RK4 grid.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_ct.common.buffers import TERMINAL_REWARD_KEY
from sb3_ct.envs.wrappers import DEFAULT_TIME_FEATURES, TimeFeatureKind, time_feature_size, time_features

Gain = float | Callable[[float], float]
RICCATI_STEPS = 4096


def _as_function(gain: Gain) -> Callable[[float], float]:
    if callable(gain):
        return gain
    value = float(gain)

    def constant(t: float) -> float:
        return value

    return constant


@dataclass(frozen=True)
class LQProblem:
    """
    A 1-D stochastic LQ problem, its optimal solution and the exact value of linear policies.

    :param A: drift coefficient of the state
    :param B: drift coefficient of the action
    :param C: diffusion coefficient of the state
    :param D: diffusion coefficient of the action
    :param Q: running cost weight of ``x^2``
    :param R: running cost weight of ``a^2``
    :param S: running cost weight of ``2 x a``
    :param G: terminal cost weight of ``(x - w)^2``
    :param w: terminal target
    :param T: horizon in seconds
    :param beta: discount rate (per second)
    :param x_low: lower end of the uniform initial-state range
    :param x_high: upper end of the uniform initial-state range
    """

    A: float = 0.0
    B: float = 0.1
    C: float = 0.0
    D: float = 0.2
    Q: float = 0.0
    R: float = 0.0
    S: float = 0.0
    G: float = 1.0
    w: float = 1.0
    T: float = 1.0
    beta: float = 0.0
    x_low: float = 0.0
    x_high: float = 1.0

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"LQ coefficient {name} must be a finite number, got {value!r}.")
        if self.T <= 0:
            raise ValueError(f"The horizon T must be positive, got {self.T}.")
        if self.x_high < self.x_low:
            raise ValueError(f"x_low must not exceed x_high, got [{self.x_low}, {self.x_high}].")
        if self.beta < 0:
            raise ValueError(f"The discount rate beta must be >= 0, got {self.beta}.")

    # --- initial-state moments -----------------------------------------------------------

    @property
    def initial_mean(self) -> float:
        return 0.5 * (self.x_low + self.x_high)

    @property
    def initial_second_moment(self) -> float:
        return (self.x_low**2 + self.x_low * self.x_high + self.x_high**2) / 3.0

    # --- reward and payoff ----------------------------------------------------------------

    def reward_rate(self, x, a):
        return -(self.Q * x**2 + self.R * a**2 + 2 * self.S * x * a)

    def terminal_payoff(self, x):
        return -self.G * (x - self.w) ** 2

    def euler_step(self, x, a, h: float, xi):
        """One Euler-Maruyama step ``x + (A x + B a) h + (C x + D a) sqrt(h) xi``."""
        return x + (self.A * x + self.B * a) * h + (self.C * x + self.D * a) * math.sqrt(h) * xi

    # --- Riccati solution -----------------------------------------------------------------

    def _riccati_rhs(self, k: np.ndarray) -> np.ndarray:
        k2, k1, _ = k
        n = self.R + k2 * self.D**2
        if n <= 0:
            raise ValueError(
                f"R + k2 D^2 = {n} <= 0: this LQ problem has no optimal control (the Hamiltonian is not concave)."
            )
        p = k2 * (self.B + self.C * self.D) + self.S
        return np.array(
            [
                (self.beta - 2 * self.A - self.C**2) * k2 - self.Q + p**2 / n,
                (self.beta - self.A) * k1 + self.B * p * k1 / n,
                self.beta * k[2] + self.B**2 * k1**2 / (4 * n),
            ]
        )

    def _riccati_grid(self) -> tuple[np.ndarray, np.ndarray]:
        cached = self.__dict__.get("_riccati_cache")
        if cached is not None:
            return cached
        times = np.linspace(self.T, 0.0, RICCATI_STEPS + 1)
        k = np.array([self.G, -2 * self.G * self.w, self.G * self.w**2])
        values = [k]
        step = -self.T / RICCATI_STEPS  # integrate backward in time
        for _ in range(RICCATI_STEPS):
            k1_ = self._riccati_rhs(k)
            k2_ = self._riccati_rhs(k + 0.5 * step * k1_)
            k3_ = self._riccati_rhs(k + 0.5 * step * k2_)
            k4_ = self._riccati_rhs(k + step * k3_)
            k = k + step / 6 * (k1_ + 2 * k2_ + 2 * k3_ + k4_)
            values.append(k)
        result = (times[::-1].copy(), np.array(values[::-1]))
        object.__setattr__(self, "_riccati_cache", result)
        return result

    def riccati(self, t: float | np.ndarray) -> np.ndarray:
        """``(k2, k1, k0)`` at time(s) ``t``, shape ``(*np.shape(t), 3)``, interpolated on the fine RK4 grid."""
        times, values = self._riccati_grid()
        t = np.clip(np.asarray(t, dtype=np.float64), 0.0, self.T)
        return np.stack([np.interp(t, times, values[:, i]) for i in range(3)], axis=-1)

    def value(self, t, x):
        """Optimal value ``V(t, x) = -(k2 x^2 + k1 x + k0)``."""
        k = self.riccati(t)
        x = np.asarray(x, dtype=np.float64)
        return -(k[..., 0] * x**2 + k[..., 1] * x + k[..., 2])

    def optimal_feedback(self, t) -> tuple[np.ndarray, np.ndarray]:
        """``(K(t), c(t))`` of the optimal control ``a*(t, x) = K(t) x + c(t)``."""
        k = self.riccati(t)
        n = self.R + k[..., 0] * self.D**2
        p = k[..., 0] * (self.B + self.C * self.D) + self.S
        return -p / n, -self.B * k[..., 1] / (2 * n)

    def optimal_action(self, t, x):
        """Optimal control ``a*(t, x) = -(P x + B k1 / 2) / N``."""
        gain, offset = self.optimal_feedback(t)
        return gain * np.asarray(x, dtype=np.float64) + offset

    def optimal_value(self) -> float:
        """``J* = E[V(0, X_0)] = -(k2(0) E[X0^2] + k1(0) E[X0] + k0(0))``."""
        k2, k1, k0 = self.riccati(0.0)
        return float(-(k2 * self.initial_second_moment + k1 * self.initial_mean + k0))

    # --- exact value of a linear policy -----------------------------------------------------

    def _running_reward(self, m1, m2, gain, offset):
        # E[r] for a = K x + c given E[X] = m1, E[X^2] = m2
        e_a2 = gain**2 * m2 + 2 * gain * offset * m1 + offset**2
        e_xa = gain * m2 + offset * m1
        return -(self.Q * m2 + self.R * e_a2 + 2 * self.S * e_xa)

    def _terminal_reward(self, m1, m2):
        return -self.G * (m2 - 2 * self.w * m1 + self.w**2)

    def linear_policy_value(self, gain: Gain, offset: Gain = 0.0, n_steps: int = RICCATI_STEPS) -> float:
        """
        Exact expected discounted return of ``a = K(t) x + c(t)`` in continuous time.

        The first two moments of ``X`` follow linear ODEs, integrated with RK4 on ``n_steps``.

        :param gain: ``K``, a number or a function of ``t``
        :param offset: ``c``, a number or a function of ``t``
        :param n_steps: RK4 steps over ``[0, T]``
        :return: ``E[int_0^T e^{-beta t} r dt + e^{-beta T} g(X_T)]``
        """
        gain_fn, offset_fn = _as_function(gain), _as_function(offset)

        def rhs(t: float, y: np.ndarray) -> np.ndarray:
            m1, m2, _ = y
            k, c = gain_fn(t), offset_fn(t)
            drift, drift0 = self.A + self.B * k, self.B * c
            vol, vol0 = self.C + self.D * k, self.D * c
            return np.array(
                [
                    drift * m1 + drift0,
                    2 * (drift * m2 + drift0 * m1) + vol**2 * m2 + 2 * vol * vol0 * m1 + vol0**2,
                    math.exp(-self.beta * t) * self._running_reward(m1, m2, k, c),
                ]
            )

        y = np.array([self.initial_mean, self.initial_second_moment, 0.0])
        step = self.T / n_steps
        for i in range(n_steps):
            t = i * step
            s1 = rhs(t, y)
            s2 = rhs(t + step / 2, y + step / 2 * s1)
            s3 = rhs(t + step / 2, y + step / 2 * s2)
            s4 = rhs(t + step, y + step * s3)
            y = y + step / 6 * (s1 + 2 * s2 + 2 * s3 + s4)
        m1, m2, running = y
        return float(running + math.exp(-self.beta * self.T) * self._terminal_reward(m1, m2))

    def euler_linear_policy_value(self, gain: Gain, offset: Gain = 0.0, h: float = 1e-2) -> float:
        """
        Exact expected integral return of ``a = K(t) x + c(t)`` on the Euler-Maruyama grid of step ``h``.

        This is the expectation of what :class:`LQEnv` returns, ``sum_k e^{-beta t_k} r_k h
        + e^{-beta T} g(X_K)`` with ``K = round(T / h)``, from an exact recursion of the first two
        moments (no Monte-Carlo noise). Action bounds of the env are not applied.
        """
        gain_fn, offset_fn = _as_function(gain), _as_function(offset)
        n_steps = round(self.T / h)
        m1, m2, total = self.initial_mean, self.initial_second_moment, 0.0
        sqrt_h = math.sqrt(h)
        for i in range(n_steps):
            t = i * h
            k, c = gain_fn(t), offset_fn(t)
            total += math.exp(-self.beta * t) * self._running_reward(m1, m2, k, c) * h
            # X' = alpha X + gamma + (delta X + eps) xi
            alpha, gamma = 1 + (self.A + self.B * k) * h, self.B * c * h
            delta, eps = (self.C + self.D * k) * sqrt_h, self.D * c * sqrt_h
            m1, m2 = (
                alpha * m1 + gamma,
                (alpha**2 + delta**2) * m2 + 2 * (alpha * gamma + delta * eps) * m1 + gamma**2 + eps**2,
            )
        return float(total + math.exp(-self.beta * n_steps * h) * self._terminal_reward(m1, m2))

    def euler_optimal_value(self, h: float) -> float:
        """Exact value of the continuous-time optimal feedback applied on the Euler grid of step ``h``."""

        def gain(t: float) -> float:
            return float(self.optimal_feedback(t)[0])

        def offset(t: float) -> float:
            return float(self.optimal_feedback(t)[1])

        return self.euler_linear_policy_value(gain, offset, h=h)


# The paper's two settings (Section 5.1); T, the X_0 range and beta are not given there.
MODEL_AWARE: dict[str, Any] = dict(A=0.0, B=0.1, C=0.0, D=0.2, Q=0.0, R=0.0, S=0.0, G=1.0, w=1.0)
MODEL_AGNOSTIC: dict[str, Any] = dict(A=1.0, B=0.1, C=0.1, D=0.2, Q=1.0, R=1.0, S=1.0, G=0.0, w=0.0)
PROBLEM_FIELDS = tuple(LQProblem.__dataclass_fields__)


class LQEnv(gym.Env):
    """
    Gymnasium env of a 1-D stochastic LQ problem, simulated with Euler-Maruyama steps of ``h``.

    Observation: ``(x, time features)``. Reward: the rate ``r(x_k, a_k)`` (the algorithms multiply
    it by ``h``). The episode is truncated at ``T`` (``round(T / h)`` steps) and the last step
    carries ``info["terminal_reward"] = g(x_T)``. The problem is ``env.unwrapped.problem``.

    :param h: step size in seconds
    :param action_bound: actions are clipped to ``[-action_bound, action_bound]``; SB3's policies
        are squashed into this box, which must contain the optimal actions on the states reached
    :param time_features: kind of time features (see :func:`sb3_ct.envs.wrappers.time_features`)
    :param render_mode: unused, for Gymnasium's signature
    :param problem_kwargs: the :class:`LQProblem` coefficients (``A B C D Q R S G w T beta x_low x_high``)
    """

    metadata = {"render_modes": []}  # noqa: RUF012

    def __init__(
        self,
        h: float = 1e-2,
        action_bound: float = 5.0,
        time_features: TimeFeatureKind | None = DEFAULT_TIME_FEATURES,
        render_mode: str | None = None,
        **problem_kwargs: float,
    ):
        self.problem, self.observation_space, self.action_space = make_lq_problem_and_spaces(
            h, action_bound, time_features, problem_kwargs
        )
        self.dt = float(h)
        self.horizon_steps = round(self.problem.T / self.dt)
        self.time_feature_kind = time_features
        self.action_bound = float(action_bound)
        self.render_mode = render_mode
        self._x = 0.0
        self._k = 0

    @property
    def discount_rate(self) -> float:
        """The problem's discount rate ``beta`` per second, which the algorithms follow (docs/environments.md)."""
        return self.problem.beta

    @property
    def time(self) -> float:
        return self._k * self.dt

    def _obs(self) -> np.ndarray:
        features = time_features(self.time, self.problem.T, self.time_feature_kind)
        return np.concatenate([[self._x], features]).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._x = float(self.np_random.uniform(self.problem.x_low, self.problem.x_high))
        self._k = 0
        return self._obs(), {}

    def step(self, action):
        p, h = self.problem, self.dt
        a = float(np.clip(np.asarray(action, dtype=np.float64).reshape(-1)[0], -self.action_bound, self.action_bound))
        x = self._x
        reward = float(p.reward_rate(x, a))
        self._x = float(p.euler_step(x, a, h, self.np_random.standard_normal()))
        self._k += 1
        truncated = self._k >= self.horizon_steps
        info = {TERMINAL_REWARD_KEY: float(p.terminal_payoff(self._x))} if truncated else {}
        return self._obs(), reward, False, truncated, info


def make_lq_problem_and_spaces(
    h: float, action_bound: float, time_features: str | None, problem_kwargs: dict[str, Any]
) -> tuple[LQProblem, spaces.Box, spaces.Box]:
    """Check an LQ env's arguments; return its problem, observation space ``(x, time features)`` and action box."""
    unknown = set(problem_kwargs) - set(PROBLEM_FIELDS)
    if unknown:
        raise TypeError(f"Unknown LQ kwargs {sorted(unknown)}; the problem's coefficients are {PROBLEM_FIELDS}.")
    problem = LQProblem(**problem_kwargs)
    check_step_size(h, problem.T)
    if not (isinstance(action_bound, (int, float)) and action_bound > 0):
        raise ValueError(f"action_bound must be a positive number, got {action_bound!r}.")
    n_obs = 1 + time_feature_size(time_features)
    observation_space = spaces.Box(-np.inf, np.inf, shape=(n_obs,), dtype=np.float32)
    action_space = spaces.Box(-float(action_bound), float(action_bound), shape=(1,), dtype=np.float32)
    return problem, observation_space, action_space


def check_step_size(h: float, horizon: float) -> None:
    if not (isinstance(h, (int, float)) and math.isfinite(h) and h > 0):
        raise ValueError(f"The step size h must be a positive number of seconds, got {h!r}.")
    if round(horizon / h) < 1:
        raise ValueError(f"The step size h={h} is longer than the horizon T={horizon}.")


def make_lq_env(setting: dict[str, Any], **kwargs) -> LQEnv:
    """An :class:`LQEnv` with the coefficients of ``setting``, overridden by ``kwargs``."""
    return LQEnv(**{**setting, **kwargs})


def make_model_aware_lq(**kwargs) -> LQEnv:
    """The paper's model-aware setting: ``A=C=0, B=0.1, D=0.2, Q=R=S=0, G=1, w=1`` (``a* = -2.5 (x - 1)``)."""
    return make_lq_env(MODEL_AWARE, **kwargs)


def make_model_agnostic_lq(**kwargs) -> LQEnv:
    """The paper's model-agnostic setting: ``A=1, B=C=0.1, D=0.2, Q=R=S=1, G=0`` (``a* = -x``, ``J* = 0``)."""
    return make_lq_env(MODEL_AGNOSTIC, **kwargs)
