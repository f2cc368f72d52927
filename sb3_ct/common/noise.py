"""Exploration noise for parallel environments."""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.noise import ActionNoise, NormalActionNoise, VectorizedActionNoise


class VectorizedNormalActionNoise(VectorizedActionNoise):
    """
    i.i.d. Gaussian action noise for ``n_envs`` environments, drawn in one call.

    SB3's :class:`~stable_baselines3.common.noise.VectorizedActionNoise` calls one noise object per env and
    stacks the draws: for Gaussian noise, which has no state to reset, that loop costs as much as the
    actor's forward pass at every vector step (about 100 against 6 microseconds for 8 envs). This draws the same
    numbers from NumPy's global generator in the same order (env by env), so a run is the same as with
    SB3's wrapper, only faster.

    :param base_noise: the per-env Gaussian noise
    :param n_envs: Number of parallel environments
    """

    def __init__(self, base_noise: NormalActionNoise, n_envs: int) -> None:
        if type(base_noise) is not NormalActionNoise:
            raise TypeError(
                f"VectorizedNormalActionNoise draws SB3's NormalActionNoise only, got {type(base_noise).__name__}: "
                "wrap other noises in VectorizedActionNoise."
            )
        super().__init__(base_noise, n_envs)

    def __call__(self) -> np.ndarray:
        base = self.base_noise
        assert isinstance(base, NormalActionNoise)
        # NumPy's normal(mu, sigma) is mu + sigma * (a standard normal draw), in this order and precision
        draws = base._mu + base._sigma * np.random.standard_normal((self.n_envs, *np.shape(base._mu)))
        return draws.astype(base._dtype)


def vectorize_action_noise(action_noise: ActionNoise | None, n_envs: int) -> ActionNoise | None:
    """
    ``action_noise`` for ``n_envs`` environments: Gaussian noise drawn in one call (re-made when the number of
    envs changed since it was made), other noises left to SB3.
    """
    if isinstance(action_noise, VectorizedNormalActionNoise):
        if action_noise.n_envs == n_envs:
            return action_noise
        action_noise = action_noise.base_noise
    if n_envs > 1 and type(action_noise) is NormalActionNoise:
        return VectorizedNormalActionNoise(action_noise, n_envs)
    return action_noise
