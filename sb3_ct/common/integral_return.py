"""
The integral return of episodes of a vector env, the continuous-time score (docs/environments.md).

:class:`VecIntegralReturn` is the one recorder: the algorithms wrap their training env with it, the
callbacks read what it writes into ``info["integral_episode"]``, and the sweep wraps the envs of SB3's
algorithms with it, so every score is computed the same way, from the env's own (unnormalized) rewards.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper, unwrap_vec_normalize
from stable_baselines3.common.vec_env.base_vec_env import VecEnvStepReturn

from sb3_ct.common.buffers import TERMINAL_REWARD_KEY

INTEGRAL_EPISODE_KEY = "integral_episode"


class IntegralReturnAccumulator:
    """
    Accumulate, per env of a vector env, the episode's

    - integral return ``sum_k exp(-beta t_k) r_k h + exp(-beta T) g(x_T)``,
    - undiscounted integral return ``sum_k r_k h + g(x_T)``,
    - plain return ``sum_k r_k`` (Gymnasium's, what SB3's Monitor reports),

    where ``r`` is the reward rate, ``t_k = k h`` and ``g`` is ``info["terminal_reward"]``.

    :param n_envs: number of envs
    :param dt: step size ``h`` in seconds
    :param discount_rate: discount rate ``beta``
    """

    def __init__(self, n_envs: int, dt: float, discount_rate: float):
        self.dt = dt
        self.discount_rate = discount_rate
        # columns: step index k, discounted integral, undiscounted integral, plain sum
        self._sums = np.zeros((n_envs, 4))

    @property
    def n_envs(self) -> int:
        return len(self._sums)

    def reset(self) -> None:
        """Start every env's episode afresh (after a reset of the vector env)."""
        self._sums[:] = 0.0

    def step(self, rewards: np.ndarray, dones: np.ndarray, infos: list[dict[str, Any]]) -> list[dict[str, float]]:
        """
        Add one vector step.

        :return: one dict per episode that ended on this step, with keys ``env``, ``length``,
            ``integral_return``, ``undiscounted_return`` and ``plain_return``
        """
        sums, h = self._sums, self.dt
        rewards = np.asarray(rewards, dtype=np.float64)
        sums[:, 1] += np.exp(-self.discount_rate * sums[:, 0] * h) * rewards * h
        sums[:, 2] += rewards * h
        sums[:, 3] += rewards
        sums[:, 0] += 1
        finished = []
        for env in np.flatnonzero(dones):
            payoff = float(infos[env].get(TERMINAL_REWARD_KEY, 0.0))
            length = int(sums[env, 0])
            finished.append(
                {
                    "env": int(env),
                    "length": length,
                    "integral_return": sums[env, 1] + math.exp(-self.discount_rate * length * h) * payoff,
                    "undiscounted_return": sums[env, 2] + payoff,
                    "plain_return": sums[env, 3],
                }
            )
            sums[env] = 0.0
        return finished


class VecIntegralReturn(VecEnvWrapper):
    """
    Write each finished episode's integral return into its last step's info, as ``VecMonitor`` does
    for the plain return: ``info["integral_episode"]`` holds ``integral_return`` (discounted with
    ``discount_rate``), ``undiscounted_return``, ``plain_return`` and ``length`` (steps).

    Under ``VecNormalize`` (anywhere below this wrapper) it reads the original rewards, so the scores
    do not depend on reward normalization.

    :param venv: the vector env
    :param dt: step size ``h`` in seconds
    :param discount_rate: discount rate ``beta`` per second
    :param keep_episodes: also keep every finished episode's dict in ``self.episodes`` (for a run that no
        callback watches, such as rl_zoo3's enjoy loop)
    """

    def __init__(self, venv: VecEnv, dt: float, discount_rate: float, keep_episodes: bool = False):
        super().__init__(venv)
        self.accumulator = IntegralReturnAccumulator(venv.num_envs, dt, discount_rate)
        self._vec_normalize = unwrap_vec_normalize(venv)
        self.keep_episodes = keep_episodes
        self.episodes: list[dict[str, float]] = []

    @property
    def dt(self) -> float:
        return self.accumulator.dt

    @property
    def discount_rate(self) -> float:
        return self.accumulator.discount_rate

    def reset(self):
        self.accumulator.reset()
        return self.venv.reset()

    def step_wait(self) -> VecEnvStepReturn:
        observations, rewards, dones, infos = self.venv.step_wait()
        original = self._vec_normalize.get_original_reward() if self._vec_normalize is not None else rewards
        for episode in self.accumulator.step(original, dones, infos):
            index = int(episode.pop("env"))
            infos[index][INTEGRAL_EPISODE_KEY] = episode
            if self.keep_episodes:
                self.episodes.append(dict(episode))
        return observations, rewards, dones, infos


def find_integral_return_wrapper(env: VecEnv) -> VecIntegralReturn | None:
    """The outermost :class:`VecIntegralReturn` of a chain of vector env wrappers, if any."""
    while isinstance(env, VecEnvWrapper):
        if isinstance(env, VecIntegralReturn):
            return env
        env = env.venv
    return None


def with_integral_return(env: VecEnv, dt: float, discount_rate: float) -> VecEnv:
    """``env`` if it already records integral returns with this ``dt`` and ``discount_rate``, else it wrapped."""
    wrapper = find_integral_return_wrapper(env)
    if wrapper is not None and math.isclose(wrapper.dt, dt) and math.isclose(wrapper.discount_rate, discount_rate):
        return env
    return VecIntegralReturn(env, dt, discount_rate)
