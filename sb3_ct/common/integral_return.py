"""The integral return of episodes of a vector env: the continuous-time score of SPEC Section 1."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from sb3_ct.common.buffers import TERMINAL_REWARD_KEY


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
