"""Policies for CT-SPG: a squashed Gaussian actor, a q network and a value network."""

from __future__ import annotations

from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from stable_baselines3.sac.policies import Actor as GaussianActor

from sb3_ct.ctddpg.policies import CTDDPGPolicy


class CTSPGPolicy(CTDDPGPolicy):
    """
    Policy class for CT-SPG: Gaussian policy ``pi_phi(a | x~)`` (mean and log standard deviation from
    networks, tanh-squashed into the action space as in SB3's SAC, with the tanh correction in
    ``log pi``), q-function ``q_psi(x~, a)`` (``critic.advantage``, no re-centring), value ``V_theta``
    and target value network. Deterministic predictions use the mean action.

    Parameters are :class:`~sb3_ct.ctddpg.policies.CTDDPGPolicy`'s, plus:

    :param log_std_init: initial bias of the log standard deviation head
    """

    actor: GaussianActor  # type: ignore[assignment]

    def __init__(self, observation_space: spaces.Space, action_space: spaces.Box, lr_schedule: Schedule, **kwargs: Any):
        self.log_std_init = kwargs.pop("log_std_init", 0.0)
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)

    def make_actor(self) -> GaussianActor:  # type: ignore[override]
        kwargs = self._update_features_extractor(self.actor_kwargs)
        return GaussianActor(**kwargs, log_std_init=self.log_std_init).to(self.device)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(log_std_init=self.log_std_init)
        return data

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        return self.actor(observation, deterministic=deterministic)


MlpPolicy = CTSPGPolicy
