"""Callbacks that record what the continuous-time algorithms log."""

from __future__ import annotations

import time

import torch as th
from stable_baselines3.common.callbacks import BaseCallback

from sb3_ct.common.integral_return import INTEGRAL_EPISODE_KEY, find_integral_return_wrapper
from sb3_ct.common.off_policy import ContinuousTimeAlgorithm


class IntegralReturnCallback(BaseCallback):
    """
    Record the integral return of every finished training episode, for any SB3 algorithm.

    It reads what :class:`~sb3_ct.common.integral_return.VecIntegralReturn` writes into the infos: the
    package's algorithms wrap their env with it; for SB3's algorithms, wrap the env before building the
    model (``VecIntegralReturn(env, dt, discount_rate)``). After training, ``self.episodes`` holds one dict
    per episode with the keys ``episode``, ``timesteps`` (env steps when it ended), ``wall_seconds`` (since
    training started), ``length``, ``integral_return`` (discounted), ``undiscounted_return`` and
    ``plain_return``.

    :param verbose: Verbosity level
    """

    def __init__(self, verbose: int = 0):
        super().__init__(verbose)
        self.episodes: list[dict[str, float]] = []
        self._start = time.time()

    def _on_training_start(self) -> None:
        assert self.training_env is not None
        if find_integral_return_wrapper(self.training_env) is None:
            raise TypeError(
                f"IntegralReturnCallback reads the integral returns that VecIntegralReturn records, but the env of "
                f"{type(self.model).__name__} has none: wrap it first, e.g. "
                "VecIntegralReturn(make_vec_env(...), dt=h, discount_rate=beta) from sb3_ct.common.integral_return."
            )
        self._start = time.time()

    def _on_step(self) -> bool:
        for info in self.locals["infos"]:
            episode = info.get(INTEGRAL_EPISODE_KEY)
            if episode is not None:
                self.episodes.append(
                    {
                        "episode": len(self.episodes) + 1,
                        "timesteps": self.num_timesteps,
                        "wall_seconds": time.time() - self._start,
                        **episode,
                    }
                )
        return True


def value_gradient_samples(
    model,
    n_batches: int,
    batch_size: int,
    scale_by_inverse_h: bool = False,
    window_length: int | None = None,
    synced_target: bool = False,
) -> th.Tensor:
    """
    ``n_batches`` stochastic gradients of the martingale loss w.r.t. the value network's parameters.

    Each is the semi-gradient ``dV/dtheta (V(x_k) - target)`` averaged over a minibatch of
    ``batch_size`` windows (one window when ``batch_size=1``), with the target held fixed. With
    ``scale_by_inverse_h`` it is divided by ``h``, as the one-step semi-gradient of Theorem 4.2.

    :param model: a trained or untrained model of the package (CT-DDPG, DAU, CT-SPG) with a filled buffer
    :param window_length: one fixed ``L`` for every minibatch (default: the model's draw per minibatch,
        whose differences between ``L`` then count as noise)
    :param synced_target: bootstrap with the online value network instead of the lagged target: the
        gradient at one network with the same ``V`` on both sides of the residual, as Theorems 4.2 and 4.3
        assume (with the lagged target the mean gradient measures how far the network trails its target)
    :return: ``(n_batches, n_parameters)`` gradients
    """
    parameters = [p for p in model.critic.value.parameters() if p.requires_grad]
    lagged_target = model.value_target
    if synced_target:
        model.value_target = model.critic.value  # read only: the target is evaluated under no_grad
    try:
        gradients = []
        for _ in range(n_batches):
            _, windows, _ = model.sample_windows_and_terminals(batch_size, window_length)
            states = windows.observations[:, 0]
            with th.no_grad():
                target = model.window_start_target(windows)
            residual = model.critic.value(states) - target
            loss = (residual**2).mean() / 2  # gradient: dV/dtheta (V - target)
            grads = th.autograd.grad(loss, parameters)
            gradient = th.cat([g.reshape(-1) for g in grads])
            gradients.append(gradient / model.dt if scale_by_inverse_h else gradient)
    finally:
        model.value_target = lagged_target
    return th.stack(gradients)


def gradient_signal_and_noise(gradients: th.Tensor) -> tuple[float, float]:
    """
    Squared norm of the mean and mean squared deviation (the variance summed over parameters) of a
    stochastic gradient, from samples ``(n, n_parameters)``.
    """
    mean = gradients.mean(dim=0)
    return float(mean.pow(2).sum()), float(((gradients - mean) ** 2).sum(dim=1).mean())


def noise_to_signal_ratio(gradients: th.Tensor) -> float:
    """Variance over squared norm of a stochastic gradient, from samples ``(n, n_parameters)``."""
    signal, noise = gradient_signal_and_noise(gradients)
    return noise / max(signal, 1e-30)


class GradientNoiseRatioCallback(BaseCallback):
    """
    Log the noise-to-signal ratio (NSR) of the value network's stochastic gradient, as in Figure 5.

    Every ``log_freq`` calls after learning has started, it draws ``n_batches`` minibatch gradients of
    the martingale loss w.r.t. the value parameters (see :func:`value_gradient_samples`), and logs
    ``train/value_grad_nsr`` (this estimate) and ``train/value_grad_nsr_avg`` (its exponential moving
    average). ``self.history`` keeps ``(timesteps, nsr, moving average)``.

    :param log_freq: callback calls (vector env steps) between two estimates
    :param n_batches: minibatch gradients per estimate
    :param batch_size: windows per minibatch (default: the model's ``batch_size``)
    :param smoothing: weight of the past in the moving average
    :param verbose: Verbosity level
    """

    def __init__(
        self, log_freq: int = 1000, n_batches: int = 16, batch_size: int | None = None, smoothing: float = 0.9, verbose=0
    ):
        super().__init__(verbose)
        self.log_freq = log_freq
        self.n_batches = n_batches
        self.batch_size = batch_size
        self.smoothing = smoothing
        self.moving_average: float | None = None
        self.history: list[tuple[int, float, float]] = []

    def _on_training_start(self) -> None:
        if not isinstance(self.model, ContinuousTimeAlgorithm):
            raise TypeError(
                "GradientNoiseRatioCallback needs a model of the package (CTDDPG, DAU, CTSPG), "
                f"got {type(self.model).__name__}."
            )

    def _on_step(self) -> bool:
        model = self.model
        assert isinstance(model, ContinuousTimeAlgorithm)
        if self.n_calls % self.log_freq != 0 or model.num_timesteps <= model.learning_starts:
            return True
        gradients = value_gradient_samples(model, self.n_batches, self.batch_size or model.batch_size)
        nsr = noise_to_signal_ratio(gradients)
        self.moving_average = (
            nsr if self.moving_average is None else (self.smoothing * self.moving_average + (1 - self.smoothing) * nsr)
        )
        self.history.append((model.num_timesteps, nsr, self.moving_average))
        self.logger.record("train/value_grad_nsr", nsr)
        self.logger.record("train/value_grad_nsr_avg", self.moving_average)
        return True
