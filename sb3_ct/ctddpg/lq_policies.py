"""
CT-DDPG policy with the known optimal form of the model-aware LQ problem (Section 5.1).

With ``V(t, x) = -k2(t) (x - w)^2 + c(t)``, the optimal control is linear in ``x - w`` and the
advantage rate is a quadratic ``-k2 D^2 (a - a*)^2``. The networks here are those forms with a
handful of parameters; the time input is the remaining-time fraction ``tau = 1 - t/T``, which must
be the last observation feature (time features ``"sinusoid+fraction"`` or ``"fraction"``).
"""

from __future__ import annotations

from typing import Any, cast

import torch as th
from gymnasium import spaces
from torch import nn

from sb3_ct.ctddpg.policies import CTDDPGPolicy


class _ScaledActions(nn.Module):
    """Maps between actions in the env's box and SB3's scaled actions in [-1, 1]."""

    low: th.Tensor
    high: th.Tensor

    def __init__(self, action_space: spaces.Box):
        super().__init__()
        self.register_buffer("low", th.as_tensor(action_space.low, dtype=th.float32))
        self.register_buffer("high", th.as_tensor(action_space.high, dtype=th.float32))

    def scale(self, actions: th.Tensor) -> th.Tensor:
        return 2.0 * (actions - self.low) / (self.high - self.low) - 1.0

    def unscale(self, scaled_actions: th.Tensor) -> th.Tensor:
        return self.low + 0.5 * (scaled_actions + 1.0) * (self.high - self.low)


class LinearFeedbackActor(nn.Module):
    """
    ``mu(x) = -gain * (x - w)`` (in the env's action units), clipped into the action box.

    :param action_space: the env's (1-D) action space
    :param target: the terminal target ``w``
    :param gain_init: initial gain
    """

    optimizer: th.optim.Optimizer

    def __init__(self, action_space: spaces.Box, target: float, gain_init: float = 0.0):
        super().__init__()
        self.actions = _ScaledActions(action_space)
        self.target = target
        self.gain = nn.Parameter(th.tensor(float(gain_init)))

    def forward(self, obs: th.Tensor) -> th.Tensor:
        action = -self.gain * (obs[:, :1].float() - self.target)
        return self.actions.scale(action).clamp(-1.0, 1.0)

    def set_training_mode(self, mode: bool) -> None:
        self.train(mode)


class QuadraticAdvantage(nn.Module):
    """
    ``qbar(x, a) = -exp(psi1 + psi3 tau) (a + psi2 (x - w))^2`` with ``a`` in the env's units.

    :param action_space: the env's (1-D) action space
    :param target: the terminal target ``w``
    """

    def __init__(self, action_space: spaces.Box, target: float):
        super().__init__()
        self.actions = _ScaledActions(action_space)
        self.target = target
        self.log_scale = nn.Parameter(th.zeros(2))  # psi1, psi3
        self.gain = nn.Parameter(th.tensor(0.0))  # psi2

    def q1_forward(self, obs: th.Tensor, scaled_actions: th.Tensor) -> th.Tensor:
        obs = obs.float()
        remaining = obs[:, -1:]
        action = self.actions.unscale(scaled_actions)
        scale = th.exp(self.log_scale[0] + self.log_scale[1] * remaining)
        return -scale * (action + self.gain * (obs[:, :1] - self.target)) ** 2

    def set_training_mode(self, mode: bool) -> None:
        self.train(mode)


class QuadraticValue(nn.Module):
    """``V(x) = -exp(theta1 + theta2 tau) (x - w)^2 + theta3 tau``.

    :param target: the terminal target ``w``
    """

    def __init__(self, target: float):
        super().__init__()
        self.target = target
        self.theta = nn.Parameter(th.zeros(3))

    def forward(self, obs: th.Tensor) -> th.Tensor:
        obs = obs.float()
        remaining = obs[:, -1]
        scale = th.exp(self.theta[0] + self.theta[1] * remaining)
        return -scale * (obs[:, 0] - self.target) ** 2 + self.theta[2] * remaining

    def set_training_mode(self, mode: bool) -> None:
        self.train(mode)


class LinearQuadraticPolicy(CTDDPGPolicy):
    """
    CT-DDPG policy for the model-aware LQ problem: a linear feedback actor ``-gain (x - w)``, a quadratic
    advantage rate and a quadratic value function (see the module docstring). Use it through
    ``CTDDPG(LinearQuadraticPolicy, env, policy_kwargs=dict(target=1.0))``; the learned gain is
    ``model.actor.gain`` (true value ``B / D^2 = 2.5`` in the paper's setting).

    :param observation_space: Observation space: ``(x, ..., 1 - t/T)``
    :param action_space: a 1-D Box action space
    :param lr_schedule: Learning rate schedule
    :param target: the terminal target ``w``
    :param gain_init: initial gain of the actor
    :param optimizer_class: The optimizer to use
    :param optimizer_kwargs: Additional keyword arguments, excluding the learning rate
    :param actor_average: also keep a moving average of the actor (the algorithm sets it for
        ``actor_average_rate``)
    """

    actor: LinearFeedbackActor  # type: ignore[assignment]

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        lr_schedule,
        target: float = 1.0,
        gain_init: float = 0.0,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
        actor_average: bool = False,
    ):
        if action_space.shape != (1,):
            raise ValueError(f"LinearQuadraticPolicy is for 1-D LQ problems, got the action space {action_space}.")
        if not isinstance(observation_space, spaces.Box) or observation_space.shape[0] < 2:
            raise ValueError(
                "LinearQuadraticPolicy needs observations (x, ..., 1 - t/T): use an LQ env with "
                "time_features='sinusoid+fraction' or 'fraction'."
            )
        self.target = float(target)
        self.gain_init = float(gain_init)
        super().__init__(
            observation_space,
            action_space,
            lr_schedule,
            net_arch=[],
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            actor_average=actor_average,
        )

    def make_actor(self) -> LinearFeedbackActor:  # type: ignore[override]
        assert isinstance(self.action_space, spaces.Box)
        return LinearFeedbackActor(self.action_space, self.target, self.gain_init).to(self.device)

    def make_advantage(self) -> QuadraticAdvantage:  # type: ignore[override]
        assert isinstance(self.action_space, spaces.Box)
        return QuadraticAdvantage(self.action_space, self.target).to(self.device)

    def make_value(self) -> QuadraticValue:  # type: ignore[override]
        return QuadraticValue(self.target).to(self.device)

    def quadratic_critic(self) -> tuple[QuadraticAdvantage, QuadraticValue]:
        """The critic's advantage and value networks, typed as this policy makes them (to read their parameters)."""
        return cast(QuadraticAdvantage, self.critic.advantage), cast(QuadraticValue, self.critic.value)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        # the fixed forms take no network architecture, features extractor or image normalization
        networks = ("net_arch", "activation_fn", "features_extractor_class", "features_extractor_kwargs", "normalize_images")
        for key in (*networks, "critic_layer_norm"):
            data.pop(key, None)
        data.update(target=self.target, gain_init=self.gain_init)
        return data
