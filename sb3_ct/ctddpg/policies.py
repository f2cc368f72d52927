"""Policies for CT-DDPG: a deterministic actor, an advantage-rate network and a value network."""

from __future__ import annotations

import copy
from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy, ContinuousCritic
from stable_baselines3.common.preprocessing import get_action_dim
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, FlattenExtractor, create_mlp
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from stable_baselines3.td3.policies import Actor
from torch import nn

from sb3_ct.common.policies import ValueNetwork, make_optimizer, split_net_arch


class AdvantageValueCritic(nn.Module):
    """
    The critic of CT-DDPG: advantage-rate network ``qbar_psi(x~, a)`` and value network ``V_theta(x~)``.

    Both are trained together by one optimizer (``self.optimizer``) on the martingale loss.

    :param advantage: the advantage-rate network (an SB3 ``ContinuousCritic`` with one head)
    :param value: the value network
    """

    optimizer: th.optim.Optimizer

    def __init__(self, advantage: ContinuousCritic, value: ValueNetwork):
        super().__init__()
        self.advantage = advantage
        self.value = value

    def advantage_rate(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """:return: ``(B,)`` raw advantage rate ``qbar_psi(x~, a)`` (not yet re-centred on the policy)"""
        return self.advantage.q1_forward(obs, actions).squeeze(-1)

    def set_training_mode(self, mode: bool) -> None:
        self.advantage.set_training_mode(mode)
        self.value.set_training_mode(mode)
        self.training = mode


class CTDDPGPolicy(BasePolicy):
    """
    Policy class for CT-DDPG (and DAU): actor ``mu_phi``, advantage rate ``qbar_psi``,
    value ``V_theta`` and target value network.

    :param observation_space: Observation space
    :param action_space: Action space
    :param lr_schedule: Learning rate schedule (could be constant)
    :param net_arch: Hidden layer sizes, one list for every network or a dict with keys
        ``pi`` (policy), ``qf`` (advantage rate) and ``vf`` (value). Default: the paper's
        two hidden layers of 400 units.
    :param activation_fn: Activation function
    :param features_extractor_class: Features extractor to use
    :param features_extractor_kwargs: Keyword arguments to pass to the features extractor
    :param normalize_images: Whether to normalize images or not, dividing by 255.0
    :param optimizer_class: The optimizer to use, ``th.optim.Adam`` by default
    :param optimizer_kwargs: Additional keyword arguments, excluding the learning rate,
        to pass to the optimizer
    :param actor_average: also keep ``actor_average``, a moving average of the actor's weights (never trained
        directly) that deterministic predictions use: the algorithm sets it for ``actor_average_rate``
    :param critic_layer_norm: a LayerNorm after every hidden layer of the value and advantage-rate networks
        (default ``False``)
    """

    actor: Actor
    critic: AdvantageValueCritic
    value_target: ValueNetwork
    actor_average: Actor | None

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        features_extractor_class: type[BaseFeaturesExtractor] = FlattenExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
        actor_average: bool = False,
        critic_layer_norm: bool = False,
    ):
        self.critic_layer_norm = bool(critic_layer_norm)
        self.use_actor_average = bool(actor_average)
        super().__init__(
            observation_space,
            action_space,
            features_extractor_class,
            features_extractor_kwargs,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            squash_output=True,
            normalize_images=normalize_images,
        )
        if net_arch is None:
            net_arch = [400, 400]
        self.net_arch = net_arch
        self.activation_fn = activation_fn
        actor_arch, advantage_arch, value_arch = split_net_arch(net_arch)
        self.advantage_arch, self.value_arch = advantage_arch, value_arch
        base_kwargs = {
            "observation_space": self.observation_space,
            "action_space": self.action_space,
            "activation_fn": self.activation_fn,
            "normalize_images": normalize_images,
        }
        self.actor_kwargs = {**base_kwargs, "net_arch": actor_arch}
        self.advantage_kwargs = {**base_kwargs, "net_arch": advantage_arch, "n_critics": 1}
        self.value_kwargs = {**base_kwargs, "net_arch": value_arch}
        self._build(lr_schedule)

    def _build(self, lr_schedule: Schedule) -> None:
        self.actor = self.make_actor()
        self.actor_average = None
        if self.use_actor_average:
            # a copy, not a second make_actor(): the same start, and no draws that would change the other nets' init
            self.actor_average = copy.deepcopy(self.actor)
            self.actor_average.eval()
            self.actor_average.requires_grad_(False)
        lr = lr_schedule(1)
        self.actor.optimizer = make_optimizer(self.optimizer_class, self.actor.parameters(), lr, self.optimizer_kwargs)
        self.critic = AdvantageValueCritic(self.make_advantage(), self.make_value())
        self.critic.optimizer = make_optimizer(self.optimizer_class, self.critic.parameters(), lr, self.optimizer_kwargs)
        self.value_target = self.make_value()
        self.value_target.load_state_dict(self.critic.value.state_dict())
        # Target networks are never trained directly
        self.value_target.set_training_mode(False)
        self.value_target.requires_grad_(False)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            dict(
                net_arch=self.net_arch,
                activation_fn=self.activation_fn,
                lr_schedule=self._dummy_schedule,  # not needed to load the policy alone
                optimizer_class=self.optimizer_class,
                optimizer_kwargs=self.optimizer_kwargs,
                features_extractor_class=self.features_extractor_class,
                features_extractor_kwargs=self.features_extractor_kwargs,
                actor_average=self.use_actor_average,
                critic_layer_norm=self.critic_layer_norm,
            )
        )
        return data

    def make_actor(self) -> Actor:
        kwargs = self._update_features_extractor(self.actor_kwargs)
        return Actor(**kwargs).to(self.device)

    def make_advantage(self) -> ContinuousCritic:
        kwargs = self._update_features_extractor(self.advantage_kwargs)
        advantage = ContinuousCritic(**kwargs)
        if self.critic_layer_norm:
            n_inputs = kwargs["features_dim"] + get_action_dim(self.action_space)
            network = self._layer_norm_mlp(n_inputs, self.advantage_arch)
            advantage.q_networks[0] = network
            advantage.add_module("qf0", network)
        return advantage.to(self.device)

    def make_value(self) -> ValueNetwork:
        kwargs = self._update_features_extractor(self.value_kwargs)
        value = ValueNetwork(**kwargs)
        if self.critic_layer_norm:
            value.value_net = self._layer_norm_mlp(value.features_dim, self.value_arch)
        return value.to(self.device)

    def _layer_norm_mlp(self, n_inputs: int, net_arch: list[int]) -> nn.Sequential:
        """A critic MLP of one output with a LayerNorm after every hidden layer (``critic_layer_norm``)."""
        norm: list[type[nn.Module]] = [nn.LayerNorm]
        return nn.Sequential(*create_mlp(n_inputs, 1, net_arch, self.activation_fn, post_linear_modules=norm))

    def forward(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        return self._predict(observation, deterministic=deterministic)

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        # The policy is deterministic: exploration noise is added by the algorithm. Rollouts (SB3 collects them
        # with deterministic=False) follow the live actor, whose data the critic's centring and the actor's
        # step assume; a deterministic action (evaluation, deployment) is the average's where it is kept
        if deterministic and self.actor_average is not None:
            return self.actor_average(observation)
        return self.actor(observation)

    def set_training_mode(self, mode: bool) -> None:
        # predict() and train() call this at every step; walking every module to set its flag costs more than
        # a forward pass of small networks, so it is skipped when the mode does not change
        if mode == self.training == self.actor.training == self.critic.training:
            return
        self.actor.set_training_mode(mode)
        self.critic.set_training_mode(mode)
        self.training = mode


MlpPolicy = CTDDPGPolicy
