"""Where torch's fused Adam kernel runs, for the networks' optimizers."""

from __future__ import annotations

from collections.abc import Iterable

import torch as th
from torch.utils._foreach_utils import _get_fused_kernels_supported_devices


def fused_adam_supported(params: Iterable[th.Tensor]) -> bool:
    """
    Whether torch's fused Adam kernel (``th.optim.Adam(fused=True)``) runs on these parameters: each a floating-point
    tensor on a device that this torch release lists for its fused optimizers. torch applies the same rule, at
    construction in older releases and only at the first step in newer ones, so it is checked here, before either.

    :param params: the parameters to train
    """
    devices = _get_fused_kernels_supported_devices()
    return all(param.is_floating_point() and param.device.type in devices for param in params)
