"""
Jia & Zhou's continuous-time q-learning for the model-aware LQ problem (the paper's baseline, Section 5.1).

Gaussian policy and quadratic q-function of docs/ctspg.md (Jia & Zhou's q-learning), with ``tau = T - t``::

    pi(. | t, x) = N(-psi2 (x - w), gamma exp(psi1 + psi3 tau))
    q(t, x, a)  = -1/2 exp(-psi1 - psi3 tau) (a + psi2 (x - w))^2 - gamma/2 [log(2 pi gamma) + psi1 + psi3 tau]
    V(t, x)     = -(theta1 + theta2 tau) (x - w)^2 + theta3 tau

This q satisfies the consistency condition ``E_pi[q - gamma log pi] = 0`` exactly, so no penalty is
needed, and the policy is ``pi ∝ exp(q / gamma)`` by construction. The parameters follow the
martingale orthogonality conditions with the test functions ``dV/dtheta`` and ``dq/dpsi`` and the
one-step TD error (Jia & Zhou 2023, offline q-learning: one update per episode, averaged over the
env's paths)::

    delta_k = V(t_{k+1}, x_{k+1}) - V(t_k, x_k) + (r_k - q(t_k, x_k, a_k)) h - beta V(t_k, x_k) h

with ``V(T, x) = g(x)`` at the last step. ``update="step"`` is the online one-step form the paper analyses
(the semi-gradient of Theorem 4.2, with its 1/h): after every step, ``theta += eta_V (1/h) mean(dV/dtheta delta_k)`` and the
same for ``psi``. With ``eta = alpha h`` the ``T / h`` updates of an episode add up to the episode-wise update of
rate ``alpha``; a per-update rate held fixed as ``h`` shrinks makes an episode's drift grow like ``1 / h``.

It is not an SB3 ``OffPolicyAlgorithm`` (it has no
networks or replay buffer) but uses the package's envs and SB3's logger.
"""

from __future__ import annotations

import math

import numpy as np
from stable_baselines3.common.logger import Logger, configure

from sb3_ct.envs.lq_vec import LQVecEnv


class QLearningLQ:
    """
    Continuous-time q-learning (Jia & Zhou 2023) on the model-aware LQ problem.

    :param env: an :class:`~sb3_ct.envs.LQVecEnv` of the model-aware setting (its paths are averaged)
    :param target: the terminal target ``w``
    :param temperature: entropy temperature ``gamma``
    :param value_learning_rate: step size of ``theta`` (per episode, or per update with ``update="step"``)
    :param q_learning_rate: step size of ``psi`` (per episode, or per update with ``update="step"``)
    :param psi_init: initial ``(psi1, psi2, psi3)``
    :param max_q_step: largest change of each ``psi`` component in one update
    :param update: ``"episode"`` (default: one update per episode from the sum over its steps) or ``"step"``
        (the one-step semi-gradient ``(1/h) dV/dtheta delta_k`` after every step, with per-update rates)
    :param seed: seed of the policy's action noise
    :param verbose: 1 to print the logger's table every ``log_interval`` episodes
    """

    def __init__(
        self,
        env: LQVecEnv,
        target: float = 1.0,
        temperature: float = 0.1,
        value_learning_rate: float = 0.1,
        q_learning_rate: float = 0.1,
        psi_init: tuple[float, float, float] = (0.0, 0.0, 0.0),
        max_q_step: float = 0.25,
        update: str = "episode",
        seed: int | None = None,
        verbose: int = 0,
    ):
        if not isinstance(env, LQVecEnv):
            raise TypeError(f"QLearningLQ runs on sb3_ct.envs.LQVecEnv, got {type(env).__name__}.")
        if not temperature > 0:
            raise ValueError(f"temperature must be positive, got {temperature}.")
        if update not in ("episode", "step"):
            raise ValueError(
                f"update must be 'episode' (one update per episode) or 'step' (after every step), got {update!r}."
            )
        self.env = env
        self.update = update
        self.problem = env.problem
        self.dt = env.dt
        self.target = float(target)
        self.temperature = float(temperature)
        self.value_learning_rate = float(value_learning_rate)
        self.q_learning_rate = float(q_learning_rate)
        self.psi = np.array(psi_init, dtype=np.float64)
        self.theta = np.array([1.0, 0.0, 0.0])  # V(T, x) = -(x - w)^2 at the start
        self.max_q_step = float(max_q_step)
        self.rng = np.random.default_rng(seed)
        self.num_episodes = 0
        self.logger: Logger = configure(None, ["stdout"] if verbose else [""])

    @property
    def gain(self) -> float:
        """The policy's feedback gain ``psi2`` (mean action ``-psi2 (x - w)``; true value ``B / D^2``)."""
        return float(self.psi[1])

    def policy_variance(self, remaining: float) -> float:
        exponent = self.psi[0] + self.psi[2] * remaining
        if not exponent < 700:  # exp overflows float64 beyond about 709
            self._diverged()
        return self.temperature * math.exp(exponent)

    def _diverged(self) -> None:
        raise FloatingPointError(
            f"q-learning diverged after {self.num_episodes} episodes (theta = {self.theta}, psi = {self.psi}): lower "
            "the learning rates (with update='step' they are per update; alpha * h matches an episode-wise rate alpha)."
        )

    def _q_and_gradient(self, remaining: float, x: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        psi1, psi2, psi3 = self.psi
        precision = math.exp(-psi1 - psi3 * remaining)
        residual = a + psi2 * (x - self.target)
        quadratic = 0.5 * precision * residual**2
        q = -quadratic - 0.5 * self.temperature * (math.log(2 * math.pi * self.temperature) + psi1 + psi3 * remaining)
        d_scale = quadratic - 0.5 * self.temperature  # dq/dpsi1 (and dq/dpsi3 / tau)
        gradient = np.stack([d_scale, -precision * residual * (x - self.target), remaining * d_scale])
        return q, gradient

    def _value_and_gradient(self, remaining: float, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        theta1, theta2, theta3 = self.theta
        square = -((x - self.target) ** 2)
        value = (theta1 + theta2 * remaining) * square + theta3 * remaining
        gradient = np.stack([square, remaining * square, np.full_like(x, remaining)])
        return value, gradient

    def learn(self, n_episodes: int, log_interval: int = 1, progress_bar: bool = False) -> QLearningLQ:
        """
        Run ``n_episodes`` episodes of all the env's paths, updating once per episode.

        :param n_episodes: number of episodes
        :param log_interval: log every ``log_interval`` episodes
        :param progress_bar: show a tqdm progress bar over episodes
        """
        episodes = range(n_episodes)
        if progress_bar:
            from tqdm.auto import tqdm

            episodes = tqdm(episodes, desc="q-learning")
        h, horizon, beta = self.dt, self.problem.T, self.problem.beta
        for _ in episodes:
            obs = np.asarray(self.env.reset())
            theta_step, psi_step = np.zeros(3), np.zeros(3)
            for k in range(self.env.horizon_steps):
                remaining = horizon - k * h
                x = obs[:, 0].astype(np.float64)
                mean = -self.psi[1] * (x - self.target)
                action = mean + math.sqrt(self.policy_variance(remaining)) * self.rng.standard_normal(len(x))
                step_obs, reward, dones, infos = self.env.step(action[:, None])
                obs = np.asarray(step_obs)
                if dones[0]:
                    next_value = np.array([info["terminal_reward"] for info in infos])
                else:
                    next_value, _ = self._value_and_gradient(remaining - h, obs[:, 0].astype(np.float64))
                # the env clips actions to its box: learn from the action that was applied
                applied = np.clip(action, -self.env.action_bound, self.env.action_bound)
                value, value_gradient = self._value_and_gradient(remaining, x)
                q, q_gradient = self._q_and_gradient(remaining, x, applied)
                delta = next_value - value + (reward - q) * h - beta * value * h
                theta_direction, psi_direction = (value_gradient * delta).mean(axis=1), (q_gradient * delta).mean(axis=1)
                if self.update == "step":  # Theorem 4.2's one-step semi-gradient: the TD error as a rate, 1/h
                    self._apply(theta_direction / h, psi_direction / h)
                else:
                    theta_step += theta_direction
                    psi_step += psi_direction
            if self.update == "episode":
                self._apply(theta_step, psi_step)
            self.num_episodes += 1
            if log_interval and self.num_episodes % log_interval == 0:
                self.logger.record("train/episodes", self.num_episodes)
                self.logger.record("train/gain", self.gain)
                self.logger.record("train/exact_value", self.exact_value())
                self.logger.dump(self.num_episodes)
        return self

    def _apply(self, theta_direction: np.ndarray, psi_direction: np.ndarray) -> None:
        # V is linear in theta (linear TD is stable); psi enters q through exp, so its
        # steps are clipped to keep one noisy update from throwing it far
        self.theta += self.value_learning_rate * theta_direction
        self.psi += np.clip(self.q_learning_rate * psi_direction, -self.max_q_step, self.max_q_step)
        if not (np.all(np.isfinite(self.theta)) and np.all(np.isfinite(self.psi))):
            self._diverged()

    def exact_value(self, h: float | None = None) -> float:
        """
        Exact value of the mean policy ``a = -psi2 (x - w)`` (continuous time, or on the Euler grid of ``h``).
        """
        gain = -self.gain
        offset = self.gain * self.target
        if h is None:
            return self.problem.linear_policy_value(gain, offset)
        return self.problem.euler_linear_policy_value(gain, offset, h=h)
