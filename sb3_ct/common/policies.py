"""Network pieces shared by the continuous-time algorithms: the value network, net_arch, optimizers, target updates."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BaseModel
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, create_mlp
from torch import nn

from sb3_ct.common.optimizers import fused_adam_supported

NET_ARCH_KEYS = ("pi", "qf", "vf")


@contextlib.contextmanager
def frozen(module: nn.Module) -> Iterator[None]:
    """
    Hold a module's parameters fixed (no gradients) inside the block, also when it raises; on exit each
    parameter gets back its own ``requires_grad`` (those the user froze stay frozen).
    """
    trainable = [parameter for parameter in module.parameters() if parameter.requires_grad]
    module.requires_grad_(False)
    try:
        yield
    finally:
        for parameter in trainable:
            parameter.requires_grad_(True)


def polyak_update_(average: nn.Module, source: nn.Module, weight: float) -> None:
    """
    ``average <- (1 - weight) average + weight source`` over all parameters, in place: SB3's ``polyak_update`` as one
    fused ``lerp`` (an eighth of its cost for a ``[64, 64]`` network, which matters at one gradient step per few env
    steps).
    """
    with th.no_grad():
        th._foreach_lerp_(list(average.parameters()), list(source.parameters()), weight)


def make_optimizer(
    optimizer_class: type[th.optim.Optimizer], parameters: Iterator[nn.Parameter], lr: float, optimizer_kwargs: dict[str, Any]
) -> th.optim.Optimizer:
    """
    The policy's optimizer; Adam (and AdamW) run their fused implementation unless ``optimizer_kwargs`` choose
    one (``fused`` or ``foreach``).

    With the small networks of these tasks a gradient step is dominated by per-tensor overhead: the fused
    update of Adam costs about a fifth of the default per-parameter loop on CPU (0.08 against 0.36 ms for
    two networks of ``[64, 64]``, one thread) and computes the same update up to rounding. Where the device or torch
    version has no fused Adam the default implementation is used.

    :param optimizer_class: the optimizer's class (``policy_kwargs["optimizer_class"]``)
    :param parameters: the parameters it trains
    :param lr: the initial learning rate
    :param optimizer_kwargs: the user's keyword arguments (``policy_kwargs["optimizer_kwargs"]``), not modified
    """
    trained = list(parameters)
    chosen = {"fused", "foreach"} & set(optimizer_kwargs)
    is_adam = optimizer_class in (th.optim.Adam, th.optim.AdamW)
    # torch has no fused differentiable Adam (it refuses the pair)
    if is_adam and not chosen and not optimizer_kwargs.get("differentiable", False) and fused_adam_supported(trained):
        return optimizer_class(trained, lr=lr, fused=True, **optimizer_kwargs)  # type: ignore[call-arg]
    return optimizer_class(trained, lr=lr, **optimizer_kwargs)  # type: ignore[call-arg]


def split_net_arch(net_arch: list[int] | dict[str, list[int]]) -> tuple[list[int], list[int], list[int]]:
    """
    Hidden layer sizes of the policy (``pi``), advantage or q network (``qf``) and value network (``vf``).

    :param net_arch: one list used for every network, or a dict with keys among ``pi``, ``qf``,
        ``vf`` (a missing key takes the ``qf`` sizes, or the ``pi`` sizes if ``qf`` is missing too)
    :return: the three lists of hidden sizes
    """
    if isinstance(net_arch, list):
        return list(net_arch), list(net_arch), list(net_arch)
    if not isinstance(net_arch, dict):
        raise TypeError(f"net_arch must be a list of layer sizes or a dict with keys {NET_ARCH_KEYS}, got {net_arch!r}.")
    unknown = set(net_arch) - set(NET_ARCH_KEYS)
    if unknown:
        raise ValueError(f"Unknown net_arch keys {sorted(unknown)}: use 'pi' (policy), 'qf' (advantage) and 'vf' (value).")
    if not net_arch:
        raise ValueError("net_arch is an empty dict: give at least one of 'pi', 'qf', 'vf'.")
    fallback = net_arch.get("qf", net_arch.get("pi", net_arch.get("vf")))
    assert fallback is not None
    return (
        list(net_arch.get("pi", fallback)),
        list(net_arch.get("qf", fallback)),
        list(net_arch.get("vf", fallback)),
    )


class FeaturesMlpModel(BaseModel):
    """
    An SB3 model made of a features extractor and MLPs of its features: it keeps the MLPs' settings, which
    ``_get_constructor_parameters`` saves with the model, and builds its networks in :meth:`_build_networks`.

    :param observation_space: Observation space
    :param action_space: Action space
    :param net_arch: Hidden layer sizes
    :param features_extractor: Network to extract features
    :param features_dim: Number of features
    :param activation_fn: Activation function
    :param normalize_images: Whether to divide image observations by 255
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        net_arch: list[int],
        features_extractor: BaseFeaturesExtractor,
        features_dim: int,
        activation_fn: type[nn.Module] = nn.ReLU,
        normalize_images: bool = True,
    ):
        super().__init__(
            observation_space,
            action_space,
            features_extractor=features_extractor,
            normalize_images=normalize_images,
        )
        self.net_arch = net_arch
        self.features_dim = features_dim
        self.activation_fn = activation_fn
        self._build_networks()

    def _build_networks(self) -> None:
        """Build the model's networks (called at the end of ``__init__``)."""
        raise NotImplementedError

    def make_mlp(self, n_outputs: int) -> nn.Sequential:
        """:return: an MLP from the features to ``n_outputs``, with the model's hidden layers and activation"""
        return nn.Sequential(*create_mlp(self.features_dim, n_outputs, self.net_arch, self.activation_fn))

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            dict(
                net_arch=self.net_arch,
                features_dim=self.features_dim,
                activation_fn=self.activation_fn,
                features_extractor=self.features_extractor,
            )
        )
        return data


class ValueNetwork(FeaturesMlpModel):
    """
    State-value network ``V_theta(x~)`` of the time-augmented state.

    :param observation_space: Observation space
    :param action_space: Action space (unused, kept for SB3's model signature)
    :param net_arch: Hidden layer sizes
    :param features_extractor: Network to extract features
    :param features_dim: Number of features
    :param activation_fn: Activation function
    :param normalize_images: Whether to divide image observations by 255
    """

    def _build_networks(self) -> None:
        self.value_net = self.make_mlp(1)

    def forward(self, obs: th.Tensor) -> th.Tensor:
        """:return: ``(B,)`` values"""
        assert self.features_extractor is not None
        features = self.extract_features(obs, self.features_extractor)
        return self.value_net(features).squeeze(-1)
