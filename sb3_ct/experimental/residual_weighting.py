"""
Inverse-variance weighting of the martingale loss, for CT-DDPG and DAU: a weighted least-squares fit in which each
window's squared residual counts by the inverse of its variance, learned by a second network. It won only inside
the model-aware benchmark's configuration (docs/experiment-log.md#weighting-the-residuals-by-their-variance), so
it is kept here, out of the algorithms' arguments.
"""

from __future__ import annotations

from typing import Any

import torch as th
from stable_baselines3.common.preprocessing import get_action_dim
from stable_baselines3.common.torch_layers import create_mlp
from torch import nn

from sb3_ct.common.buffers import TerminalSamples, WindowSamples
from sb3_ct.common.martingale import value_losses
from sb3_ct.common.policies import FeaturesMlpModel, make_optimizer
from sb3_ct.ctddpg.ctddpg import CTDDPG
from sb3_ct.dau.dau import DAU

DEFAULT_RESIDUAL_VARIANCE_FLOOR = 0.1
RESIDUAL_VARIANCE_NET_ARCH = [64, 64]


class ResidualVarianceNetwork(FeaturesMlpModel):
    """
    ``log s^2(x~, a)``: the log of the martingale residual's conditional variance given a window's start state and
    action, for the inverse-variance weights of :func:`inverse_variance_weights`: an MLP
    of the features and the action. The parameters are :class:`FeaturesMlpModel`'s.
    """

    optimizer: th.optim.Optimizer

    def _build_networks(self) -> None:
        action_dim = get_action_dim(self.action_space)
        self.log_variance_net = nn.Sequential(
            *create_mlp(self.features_dim + action_dim, 1, self.net_arch, self.activation_fn)
        )

    def forward(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """:return: ``(B,)`` log-variances"""
        assert self.features_extractor is not None
        features = self.extract_features(obs, self.features_extractor)
        return self.log_variance_net(th.cat([features, actions], dim=1)).squeeze(-1)

    def set_training_mode(self, mode: bool) -> None:
        self.train(mode)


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
    residual's variance learned from the window's start state and action by ``residual_variance`` (a
    :class:`ResidualVarianceNetwork` of ``[64, 64]`` units beside the policy's networks, with its own optimizer of the
    policy's class), fitted to each batch's residuals (:func:`residual_variance_loss`).

    :param residual_variance_floor: ``c``, the floor under the learned variance as a fraction of the batch's median
        (default 0.1: no window weighs more than 11 median windows)
    """

    residual_variance: ResidualVarianceNetwork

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
        super().__init__(*args, **kwargs)

    def _setup_model(self) -> None:
        super()._setup_model()  # type: ignore[misc]
        policy = self.policy  # type: ignore[attr-defined]
        kwargs = policy._update_features_extractor(
            dict(
                observation_space=policy.observation_space,
                action_space=policy.action_space,
                net_arch=RESIDUAL_VARIANCE_NET_ARCH,
                activation_fn=getattr(policy, "activation_fn", nn.ReLU),
                normalize_images=policy.normalize_images,
            )
        )
        self.residual_variance = ResidualVarianceNetwork(**kwargs).to(policy.device)
        self.residual_variance.optimizer = make_optimizer(
            policy.optimizer_class, self.residual_variance.parameters(), self.lr_schedule(1), policy.optimizer_kwargs  # type: ignore[attr-defined]
        )

    def _optimizers(self) -> list[th.optim.Optimizer]:
        return [*super()._optimizers(), self.residual_variance.optimizer]  # type: ignore[misc]

    def _critic_losses(
        self, windows: WindowSamples, target: th.Tensor, terminal: TerminalSamples | None, logs: dict[str, list[float]]
    ) -> tuple[th.Tensor, th.Tensor]:
        states = windows.observations[:, 0]
        # one pass serves the weights (detached) and the variance's own fit
        log_variances = self.residual_variance(states, windows.actions[:, 0])
        with th.no_grad():
            weights = inverse_variance_weights(log_variances, self.residual_variance_floor)
        # the share of the batch the weighted fit effectively uses: 1 for equal weights
        logs.setdefault("residual_weight_ess", []).append((weights.sum() ** 2 / (weights**2).sum() / len(weights)).item())
        _, terminal_loss, residuals = value_losses(self.critic.value, states, target, terminal)  # type: ignore[attr-defined]
        # the variance's fit to this batch's residuals (its parameters are not the critic's)
        variance_loss = residual_variance_loss(log_variances, residuals)
        self._check_finite(variance_loss, "residual-variance loss")  # type: ignore[attr-defined]
        self.residual_variance.optimizer.zero_grad()
        variance_loss.backward()
        self.residual_variance.optimizer.step()
        logs.setdefault("residual_variance_loss", []).append(variance_loss.item())
        return (weights * residuals**2).mean(), terminal_loss

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts, tensors = super()._get_torch_save_params()  # type: ignore[misc]
        return [*state_dicts, "residual_variance", "residual_variance.optimizer"], tensors

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "residual_variance"]  # type: ignore[misc]


class ResidualWeightedCTDDPG(ResidualWeighting, CTDDPG):  # type: ignore[misc]
    """CT-DDPG with the inverse-variance weighted martingale loss (:class:`ResidualWeighting`)."""


class ResidualWeightedDAU(ResidualWeighting, DAU):  # type: ignore[misc]
    """DAU with the inverse-variance weighted martingale loss (:class:`ResidualWeighting`)."""
