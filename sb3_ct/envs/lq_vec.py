"""A numpy-vectorized SB3 VecEnv of N sample paths of an LQ problem, for very small step sizes."""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvStepReturn

from sb3_ct.common.buffers import TERMINAL_REWARD_KEY
from sb3_ct.envs.lq import make_lq_problem_and_spaces
from sb3_ct.envs.wrappers import DEFAULT_TIME_FEATURES, TimeFeatureKind, time_feature_size, time_features


class LQVecEnv(VecEnv):
    """
    ``num_envs`` independent paths of an LQ problem stepped together with numpy.

    Same observations, rewards, truncation at ``T`` and ``info["terminal_reward"]`` as
    :class:`sb3_ct.envs.lq.LQEnv`, but one vector step costs a few array operations, which makes
    the paper's ``h = 1e-5`` (1e5 steps an episode) affordable. All paths start together, so they
    share the clock and end together; they auto-reset as SB3's VecEnvs do, putting
    ``terminal_observation``, ``TimeLimit.truncated`` and a Monitor-style ``episode`` entry in the
    infos of the last step.

    :param num_envs: number of paths ``N``
    :param h: step size in seconds
    :param action_bound: actions are clipped to ``[-action_bound, action_bound]``
    :param time_features: kind of time features (see :func:`sb3_ct.envs.wrappers.time_features`)
    :param seed: seed of the paths' random numbers
    :param problem_kwargs: the :class:`LQProblem` coefficients
    """

    def __init__(
        self,
        num_envs: int = 256,
        h: float = 1e-2,
        action_bound: float = 5.0,
        time_features: TimeFeatureKind | None = DEFAULT_TIME_FEATURES,
        seed: int | None = None,
        **problem_kwargs: float,
    ):
        self.problem, observation_space, action_space = make_lq_problem_and_spaces(
            h, action_bound, time_features, problem_kwargs
        )
        self.dt = float(h)
        self.horizon_steps = round(self.problem.T / self.dt)
        self.time_feature_kind = time_features
        self.action_bound = float(action_bound)
        self.render_mode = None
        super().__init__(num_envs, observation_space, action_space)
        self._rng = np.random.default_rng(seed)
        self._x = np.zeros(num_envs)
        self._k = 0
        self._returns = np.zeros(num_envs)
        self._episode_start = time.time()
        self._actions = np.zeros(num_envs)

    def _obs(self) -> np.ndarray:
        obs = np.empty((self.num_envs, 1 + time_feature_size(self.time_feature_kind)), dtype=np.float32)
        obs[:, 0] = self._x
        obs[:, 1:] = time_features(self._k * self.dt, self.problem.T, self.time_feature_kind)
        return obs

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        self._rng = np.random.default_rng(seed)
        return [seed] * self.num_envs

    def reset(self) -> np.ndarray:
        if self._seeds[0] is not None:
            self._rng = np.random.default_rng(self._seeds[0])
            self._reset_seeds()
        self._x = self._rng.uniform(self.problem.x_low, self.problem.x_high, size=self.num_envs)
        self._k = 0
        self._returns[:] = 0.0
        self._episode_start = time.time()
        return self._obs()

    def step_async(self, actions: np.ndarray) -> None:
        actions = np.asarray(actions, dtype=np.float64).reshape(self.num_envs)
        self._actions = np.clip(actions, -self.action_bound, self.action_bound)

    def step_wait(self) -> VecEnvStepReturn:
        p, h, x, a = self.problem, self.dt, self._x, self._actions
        rewards = p.reward_rate(x, a)
        self._x = p.euler_step(x, a, h, self._rng.standard_normal(self.num_envs))
        self._k += 1
        self._returns += rewards
        if self._k < self.horizon_steps:
            no_infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
            return self._obs(), rewards.astype(np.float32), np.zeros(self.num_envs, dtype=bool), no_infos
        terminal_obs = self._obs()
        payoffs = p.terminal_payoff(self._x)
        elapsed = round(time.time() - self._episode_start, 6)
        infos = [
            {
                "terminal_observation": terminal_obs[i],
                "TimeLimit.truncated": True,
                TERMINAL_REWARD_KEY: float(payoffs[i]),
                "episode": {"r": float(self._returns[i]), "l": self._k, "t": elapsed},
            }
            for i in range(self.num_envs)
        ]
        obs = self.reset()
        return obs, rewards.astype(np.float32), np.ones(self.num_envs, dtype=bool), infos

    def close(self) -> None:
        pass

    @property
    def discount_rate(self) -> float:
        """The problem's discount rate ``beta`` per second, which the algorithms follow (docs/environments.md)."""
        return self.problem.beta

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        method = getattr(self, method_name)
        return [method(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]
