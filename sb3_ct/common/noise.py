"""
Exploration noise: SB3 ``ActionNoise`` classes whose law the algorithm completes (its action dimension, and for
the noises given per second the env's step size ``h``), and Gaussian noise drawn for many envs in one call.
"""

from __future__ import annotations

import copy
import math
from typing import TypeVar

import numpy as np
from stable_baselines3.common.noise import (
    ActionNoise,
    NormalActionNoise,
    OrnsteinUhlenbeckActionNoise,
    VectorizedActionNoise,
)

SelfBoundNoise = TypeVar("SelfBoundNoise", bound="BoundActionNoise")


class BoundActionNoise(ActionNoise):
    """
    An action noise whose parameters may be numbers (the same for every action dimension) and whose per-step law
    may depend on the step size ``h``: the package's algorithms use a copy :meth:`bound` to their action space and
    ``h``, and call :meth:`set_step_size` when the env's ``h`` changes (``set_env``, ``load``). To draw from one
    outside an algorithm, pass ``action_dim`` (and ``dt``) at construction.
    """

    action_dim: int | None
    dt: float | None

    def bound(self: SelfBoundNoise, action_dim: int, dt: float | None) -> SelfBoundNoise:
        """A copy of this noise for ``action_dim`` actions and step size ``dt`` (its state reset)."""
        if self.action_dim is not None and self.action_dim != action_dim:
            raise ValueError(f"{self!r} is sized for {self.action_dim} actions, and the action space has {action_dim}.")
        noise = copy.deepcopy(self)
        noise.action_dim = action_dim
        noise._size()
        if dt is not None:
            noise.set_step_size(dt)
        noise.reset()
        return noise

    def set_step_size(self, dt: float) -> None:
        """Follow the step size ``h = dt`` seconds (the noises whose law is per step ignore it)."""
        self.dt = float(dt)

    def _size(self) -> None:
        raise NotImplementedError

    def _check_ready(self) -> None:
        if self.action_dim is None:
            raise RuntimeError(
                f"{type(self).__name__} has no action dimension yet: give it to an algorithm (which sizes it to its "
                "action space), or pass action_dim=... to draw from it directly."
            )


class GaussianActionNoise(BoundActionNoise, NormalActionNoise):
    """
    i.i.d. Gaussian exploration of standard deviation ``std`` per step in the scaled action space (the paper's
    ``sigma_explore``; default 0.1), the same at any ``h``; draws as SB3's ``NormalActionNoise``.

    :param std: standard deviation, a number or one per action dimension
    :param mean: mean, a number or one per action dimension
    :param action_dim: number of actions (default: the algorithm's)
    """

    def __init__(self, std: float | np.ndarray = 0.1, mean: float | np.ndarray = 0.0, action_dim: int | None = None):
        self.std, self.mean, self.action_dim, self.dt = std, mean, action_dim, None
        if np.any(np.asarray(std) < 0):
            raise ValueError(f"std must be >= 0, got {std!r}.")
        NormalActionNoise.__init__(self, np.asarray(mean, dtype=float), np.asarray(std, dtype=float))
        if action_dim is not None:
            self._size()

    def _size(self) -> None:
        assert self.action_dim is not None
        self._mu = np.broadcast_to(np.asarray(self.mean, dtype=float), (self.action_dim,)).copy()
        self._sigma = np.broadcast_to(self._step_std(), (self.action_dim,)).copy()

    def _step_std(self) -> np.ndarray:
        return np.asarray(self.std, dtype=float)

    def __call__(self) -> np.ndarray:
        self._check_ready()
        return super().__call__()

    def __repr__(self) -> str:
        return f"{type(self).__name__}(std={self.std!r}, mean={self.mean!r})"


class WhiteActionNoise(GaussianActionNoise):
    """
    Gaussian white noise in physical time: i.i.d. per step with standard deviation ``intensity / sqrt(h)``, so
    that the perturbation integrated over a second has standard deviation ``intensity`` at any ``h``.

    :param intensity: standard deviation per square root of a second, a number or one per action dimension
    :param mean: mean, a number or one per action dimension
    :param action_dim: number of actions (default: the algorithm's)
    :param dt: step size ``h`` in seconds (default: the algorithm's)
    """

    def __init__(
        self,
        intensity: float | np.ndarray,
        mean: float | np.ndarray = 0.0,
        action_dim: int | None = None,
        dt: float | None = None,
    ):
        if np.any(np.asarray(intensity) <= 0):
            raise ValueError(f"intensity must be > 0 (per square root of a second), got {intensity!r}.")
        self.intensity = intensity
        super().__init__(std=intensity, mean=mean, action_dim=None)
        self.action_dim, self.dt = action_dim, dt
        if action_dim is not None:
            self._size()

    def _step_std(self) -> np.ndarray:
        if self.dt is None:
            return np.asarray(self.intensity, dtype=float)  # sized, not yet stepped: _check_ready refuses to draw
        return np.asarray(self.intensity, dtype=float) / math.sqrt(self.dt)

    def set_step_size(self, dt: float) -> None:
        super().set_step_size(dt)
        if self.action_dim is not None:
            self._size()

    def _check_ready(self) -> None:
        super()._check_ready()
        if self.dt is None:
            raise RuntimeError("WhiteActionNoise has no step size yet: give it to an algorithm, or pass dt=... (s).")

    def __repr__(self) -> str:
        return f"WhiteActionNoise(intensity={self.intensity!r}, mean={self.mean!r}, dt={self.dt!r})"


class OrnsteinUhlenbeckTimeNoise(BoundActionNoise, OrnsteinUhlenbeckActionNoise):
    """
    Ornstein-Uhlenbeck exploration in physical time, ``d eps = -theta eps dt + sigma dW`` stepped with ``dt = h``,
    so that its correlation time ``1 / theta`` and stationary std ``sigma / sqrt(2 theta)`` do not depend on
    ``h``. Defaults: DAU's original (Tallec, Blier, Ollivier 2019), ``theta = 7.5`` per second, ``sigma = 1.5``
    (stationary std 0.39).

    :param sigma: diffusion per square root of a second, a number or one per action dimension
    :param theta: mean-reversion rate per second
    :param action_dim: number of actions (default: the algorithm's)
    :param dt: step size ``h`` in seconds (default: the algorithm's)
    """

    def __init__(
        self, sigma: float | np.ndarray = 1.5, theta: float = 7.5, action_dim: int | None = None, dt: float | None = None
    ):
        if np.any(np.asarray(sigma) <= 0) or not theta > 0:
            raise ValueError(f"sigma and theta must be > 0, got sigma={sigma!r}, theta={theta!r}.")
        self.sigma, self.theta, self.action_dim, self.dt = sigma, theta, action_dim, dt
        OrnsteinUhlenbeckActionNoise.__init__(
            self, np.zeros(()), np.asarray(sigma, dtype=float), theta=theta, dt=1.0 if dt is None else dt
        )
        if action_dim is not None:
            self._size()
            self.reset()

    def _size(self) -> None:
        assert self.action_dim is not None
        self._mu = np.zeros(self.action_dim)
        self._sigma = np.broadcast_to(np.asarray(self.sigma, dtype=float), (self.action_dim,)).copy()

    def set_step_size(self, dt: float) -> None:
        super().set_step_size(dt)
        self._dt = float(dt)

    def __call__(self) -> np.ndarray:
        self._check_ready()
        if self.dt is None:
            raise RuntimeError("OrnsteinUhlenbeckTimeNoise has no step size: give it to an algorithm, or pass dt=... (s).")
        return super().__call__()

    def __repr__(self) -> str:
        return f"OrnsteinUhlenbeckTimeNoise(sigma={self.sigma!r}, theta={self._theta!r}, dt={self.dt!r})"


# the noises that draw normal(mu, sigma) per step, as SB3's NormalActionNoise
GAUSSIAN_NOISES = (NormalActionNoise, GaussianActionNoise, WhiteActionNoise)

# the noise_type values an entry may use: rl_zoo3's, and the package's white noise (noise_std: its intensity)
NOISE_TYPES = ("normal", "ornstein-uhlenbeck", "white")


def make_action_noise(noise_type: str, noise_std: float, action_dim: int | None = None) -> ActionNoise:
    """
    The action noise of an rl_zoo3 entry's ``noise_type`` / ``noise_std``: ``"normal"`` (:class:`GaussianActionNoise`
    of std ``noise_std``, drawn as rl_zoo3's ``NormalActionNoise``), ``"white"`` (:class:`WhiteActionNoise` of
    intensity ``noise_std``) or ``"ornstein-uhlenbeck"`` (SB3's, as rl_zoo3 builds it; needs ``action_dim``).

    :param action_dim: number of actions; ``None``: sized by the algorithm that uses it
    """
    noise_type = noise_type.strip()
    if noise_type == "normal":
        return GaussianActionNoise(noise_std, action_dim=action_dim)
    if noise_type == "white":
        return WhiteActionNoise(intensity=noise_std, action_dim=action_dim)
    if noise_type == "ornstein-uhlenbeck" and action_dim is not None:
        return OrnsteinUhlenbeckActionNoise(np.zeros(action_dim), noise_std * np.ones(action_dim))
    raise ValueError(f"Unknown noise_type {noise_type!r} (or one that needs action_dim): use one of {list(NOISE_TYPES)}.")


def bind_action_noise(action_noise: ActionNoise | None, action_dim: int, dt: float | None) -> ActionNoise | None:
    """``action_noise`` for an algorithm: a :class:`BoundActionNoise` copied, sized and stepped; others as given."""
    if isinstance(action_noise, BoundActionNoise):
        return action_noise.bound(action_dim, dt)
    return action_noise


def set_noise_step_size(action_noise: ActionNoise | None, dt: float) -> None:
    """Give ``dt`` to every :class:`BoundActionNoise` in ``action_noise`` (one, or SB3's vectorized wrapper's)."""
    processes = [action_noise]
    if isinstance(action_noise, VectorizedActionNoise):
        processes = [action_noise.base_noise, *action_noise.noises]
    for process in processes:
        if isinstance(process, BoundActionNoise):
            process.set_step_size(dt)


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
        if type(base_noise) not in GAUSSIAN_NOISES:
            raise TypeError(
                f"VectorizedNormalActionNoise draws {', '.join(t.__name__ for t in GAUSSIAN_NOISES)} only, got "
                f"{type(base_noise).__name__}: wrap other noises in VectorizedActionNoise."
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
    if n_envs > 1 and isinstance(action_noise, NormalActionNoise) and type(action_noise) in GAUSSIAN_NOISES:
        return VectorizedNormalActionNoise(action_noise, n_envs)
    return action_noise
