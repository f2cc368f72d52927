"""
Inverse-variance weighting of the martingale loss, for CT-DDPG and DAU: a weighted least-squares fit in which each
window's squared residual counts by the inverse of its variance, learned by a second network. It won only inside
the model-aware benchmark's configuration (docs/experiment-log.md#weighting-the-residuals-by-their-variance), so
it is kept here, out of the algorithms' arguments.
"""

from __future__ import annotations

from typing import Any

import torch as th

from sb3_ct.common.buffers import WindowSamples
from sb3_ct.ctddpg.ctddpg import CTDDPG
from sb3_ct.dau.dau import DAU

DEFAULT_RESIDUAL_VARIANCE_FLOOR = 0.1


def inverse_variance_weights(log_variances: th.Tensor, variance_floor: float) -> th.Tensor:
    """
    Weights ``1 / (s^2(x~_k, a_k) + c m)`` of the windows' squared martingale residuals, ``m`` the batch's median
    variance and ``c`` the ``variance_floor``, normalized to mean 1 over the batch: a weighted least-squares fit of
    the martingale loss.

    The residual of a window is a martingale increment plus the critic's error; its noise is the value's
    diffusion over the window, ``dV/dx sigma(x, a) dW``, whose size changes with the state and the action (on the
    LQ problems it is proportional to ``(x - w) a``). Weights that are functions of the window's start state and
    action keep the fixed point (the residual has mean 0 given them, at the true ``V`` and ``q``), and the inverse
    of the residual's conditional variance makes the fit efficient: on the model-aware LQ problem it brings the
    gain's standard deviation at the one-step fixed point from about 3 times the Cramér-Rao floor to about the
    floor (docs/experiment-log.md#weighting-the-residuals-by-their-variance). The floor keeps the windows of
    nearly no noise (there, near ``x = w`` or ``a = 0``) from taking the batch: with ``c = 0.1`` no window
    weighs more than 11 times the median window.

    :param log_variances: ``(B,)`` log-variances ``log s^2`` of the windows' residuals, without gradient
    :param variance_floor: ``c > 0``, the floor under the variance as a fraction of the batch's median
    :return: ``(B,)`` weights
    """
    relative = th.exp(log_variances - log_variances.median())  # any scale of the variances
    weights = 1.0 / (relative + variance_floor)
    return weights / weights.mean()


def residual_variance_loss(log_variances: th.Tensor, residuals: th.Tensor) -> th.Tensor:
    """
    Gaussian negative log-likelihood ``mean(e^2 / s^2 + log s^2)`` of the residuals ``e`` (without gradient),
    measured in units of the batch's mean ``e^2``: minimized over ``s^2`` at the conditional mean of ``e^2``, the
    residual's variance where its mean is 0, relative to the batch's. The weights need only the variance's shape,
    and the relative scale starts near the network's initial output whatever ``h`` makes the residuals' size.

    :param log_variances: ``(B,)`` predicted ``log s^2`` of each window's residual, relative to the batch
    :param residuals: ``(B,)`` the windows' martingale residuals ``V(x_k) - target``
    """
    squared = residuals.detach() ** 2
    relative = squared / squared.mean().clamp(min=th.finfo(squared.dtype).tiny)
    return (relative * th.exp(-log_variances) + log_variances).mean()


class ResidualWeighting:
    """
    Mixin of :class:`ResidualWeightedCTDDPG` and :class:`ResidualWeightedDAU`: the algorithm's martingale loss with
    each window's squared residual weighted by ``1 / (s^2 + c m)`` (:func:`inverse_variance_weights`), ``s^2`` the
    residual's variance learned from the window's start state and action by the policy's residual-variance network
    (``policy_kwargs["residual_variance"]``, set here), fitted after each critic step (:func:`residual_variance_loss`).

    :param residual_variance_floor: ``c``, the floor under the learned variance as a fraction of the batch's median
        (default 0.1: no window weighs more than 11 median windows)
    """

    def __init__(self, *args: Any, residual_variance_floor: float = DEFAULT_RESIDUAL_VARIANCE_FLOOR, **kwargs: Any):
        if not (isinstance(residual_variance_floor, (int, float)) and residual_variance_floor > 0):
            raise ValueError(
                "residual_variance_floor must be a number > 0 (the floor under the learned variance as a fraction of "
                f"the batch's median; 0.1 caps a window's weight at 11 times the median window's), got "
                f"{residual_variance_floor!r}."
            )
        if kwargs.get("advantage_gradient") == "first_step":
            raise ValueError(
                "residual weighting weights one residual per window, and advantage_gradient='first_step' fits the "
                "advantage to a second residual: use 'window_start' (or 'window') with it."
            )
        self.residual_variance_floor = float(residual_variance_floor)
        self._log_variances: th.Tensor | None = None
        kwargs["policy_kwargs"] = {**(kwargs.get("policy_kwargs") or {}), "residual_variance": True}
        super().__init__(*args, **kwargs)

    def _optimizers(self) -> list[th.optim.Optimizer]:
        return [*super()._optimizers(), self.policy.residual_variance.optimizer]  # type: ignore[misc, attr-defined]

    def _window_weights(self, windows: WindowSamples, logs: dict[str, list[float]]) -> th.Tensor:
        network = self.policy.residual_variance  # type: ignore[attr-defined]
        # one pass serves the weights (detached) and, after the critic's step, the variance's own fit
        self._log_variances = network(windows.observations[:, 0], windows.actions[:, 0])
        with th.no_grad():
            weights = inverse_variance_weights(self._log_variances, self.residual_variance_floor)
        # the share of the batch the weighted fit effectively uses: 1 for equal weights
        logs.setdefault("residual_weight_ess", []).append((weights.sum() ** 2 / (weights**2).sum() / len(weights)).item())
        return weights

    def _after_critic_step(self, residuals: th.Tensor, logs: dict[str, list[float]]) -> None:
        network = self.policy.residual_variance  # type: ignore[attr-defined]
        assert self._log_variances is not None
        loss = residual_variance_loss(self._log_variances, residuals)
        self._check_finite(loss, "residual-variance loss")  # type: ignore[attr-defined]
        network.optimizer.zero_grad()
        loss.backward()
        network.optimizer.step()
        self._log_variances = None
        logs.setdefault("residual_variance_loss", []).append(loss.item())

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts, tensors = super()._get_torch_save_params()  # type: ignore[misc]
        return [*state_dicts, "policy.residual_variance.optimizer"], tensors

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_log_variances"]  # type: ignore[misc]


class ResidualWeightedCTDDPG(ResidualWeighting, CTDDPG):
    """CT-DDPG with the inverse-variance weighted martingale loss (:class:`ResidualWeighting`)."""


class ResidualWeightedDAU(ResidualWeighting, DAU):
    """DAU with the inverse-variance weighted martingale loss (:class:`ResidualWeighting`)."""
