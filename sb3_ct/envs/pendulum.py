"""Gymnasium's Pendulum with a chosen step size and a noisy angular acceleration."""

from __future__ import annotations

import numpy as np
from gymnasium.envs.classic_control.pendulum import PendulumEnv, angle_normalize

from sb3_ct.envs.wrappers import DEFAULT_NOISE_SCALING, NoiseScaling, check_noise


class StochasticPendulumEnv(PendulumEnv):
    """
    Pendulum-v1 with step size ``h`` and a Gaussian perturbation of the angular acceleration.

    Pendulum has no MuJoCo model, so the noise enters its Euler step directly::

        thdot' = clip(thdot + (3 g / 2 l sin th + 3 / (m l^2) u + noise) h, -8, 8)

    with ``noise = sigma xi`` (``"per_step"``, the paper's literal scaling) or
    ``noise = sigma xi / sqrt(h)`` (``"brownian"``, an SDE whose diffusion does not depend on ``h``).
    With ``h = 0.05`` and ``sigma = 0`` it is Gymnasium's Pendulum-v1 step for step.
    The reward is Gymnasium's, a cost rate.

    :param h: step size in seconds (Gymnasium: 0.05)
    :param sigma: noise level
    :param noise_scaling: ``"per_step"`` or ``"brownian"``
    :param render_mode: Gymnasium render mode
    :param g: gravity
    """

    def __init__(
        self,
        h: float = 0.05,
        sigma: float = 0.0,
        noise_scaling: NoiseScaling = DEFAULT_NOISE_SCALING,
        render_mode: str | None = None,
        g: float = 10.0,
    ):
        super().__init__(render_mode=render_mode, g=g)
        if not (isinstance(h, (int, float)) and h > 0):
            raise ValueError(f"The step size h must be a positive number of seconds, got {h!r}.")
        check_noise(sigma, noise_scaling)
        self.dt = float(h)
        self.sigma = float(sigma)
        self.noise_scaling = noise_scaling

    def noise_scale(self) -> float:
        """Standard deviation of the angular-acceleration perturbation."""
        if self.noise_scaling == "brownian":
            return self.sigma / np.sqrt(self.dt)
        return self.sigma

    def step(self, u):
        th, thdot = self.state
        dt = self.dt
        u = np.clip(u, -self.max_torque, self.max_torque)[0]
        self.last_u = u
        costs = angle_normalize(th) ** 2 + 0.1 * thdot**2 + 0.001 * (u**2)
        acceleration = 3 * self.g / (2 * self.l) * np.sin(th) + 3.0 / (self.m * self.l**2) * u
        if self.sigma > 0:
            acceleration = acceleration + self.noise_scale() * self.np_random.standard_normal()
        newthdot = np.clip(thdot + acceleration * dt, -self.max_speed, self.max_speed)
        newth = th + newthdot * dt
        self.state = np.array([newth, newthdot])
        if self.render_mode == "human":
            self.render()
        return self._get_obs(), -float(costs), False, False, {}
