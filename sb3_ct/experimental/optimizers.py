"""
An optimizer for the critics of few parameters (``LinearQuadraticPolicy``), passed as SB3's
``policy_kwargs=dict(optimizer_class=...)``; used by the model-aware benchmark (docs/experiment-log.md).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from typing import Any

import torch as th
from torch.optim.adam import adam

from sb3_ct.common.optimizers import fused_adam_supported


class NaturalAdam(th.optim.Optimizer):
    """
    Adam with a full-matrix second moment whose inverse preconditions the step: for a parameter group of ``d``
    parameters it keeps ``m``, the moving average of the gradient ``g``, and ``F``, that of ``g g^T`` (both
    bias-corrected), and steps ``-lr sqrt(tr(F) / d) F^{-1} m`` (``F`` damped, see ``damping``).

    Where the gradient is mostly noise, ``F`` is about the noise's covariance, which for a least-squares fit is
    proportional to the loss's curvature: ``F^{-1}`` then undoes the curvature and every direction of the loss
    relaxes at the same rate, as with Fisher scoring. Adam divides by the square root of ``F``'s diagonal, so a
    direction along which the curvature is small against the noise moves in proportion to ``sqrt`` of its
    curvature (the full-matrix square root, rotation-invariant, is no better), as the model-aware LQ critic's gain and
    value time slope do.
    The factor ``sqrt(tr(F) / d)`` makes ``lr`` a step in the parameters' units, as Adam's: for an isotropic ``F`` the
    step is Adam's ``m / sqrt(v)`` shrunk by ``1 + damping``; a group of one parameter, which has no direction to
    precondition, takes Adam's step. The price is noise: along that direction the step's noise grows as its pull
    does, so a decaying learning rate (or an average of the iterates) is what brings the parameters to rest.

    Far from any fixed point it is the worse optimizer: there the gradient is mostly signal, ``F`` is nearly
    ``m m^T`` and a gradient that turns into one of its small directions is amplified up to the damping's bound.
    Started with the critic (a zero critic, the same problem) a first version without damping drove the
    advantage's log-scale to -30 within 4,000 steps, and with ``damping=1e-3`` the gain did not move; after 2,000
    steps of Adam it learned faster than Adam did. ``adam_steps`` does that: each group takes Adam's steps (torch's
    own update, the same numbers as ``th.optim.Adam``) until it has taken that many, then the full matrix's with
    moments started afresh.

    ``F`` is a ``d x d`` matrix and each step solves it (an eigendecomposition, ``O(d^3)``): groups of more than
    ``max_dense_parameters`` parameters get Adam's update instead (the ``MlpPolicy`` networks, a
    residual-variance network).

    :param params: the parameters, or parameter groups, to train
    :param lr: the learning rate
    :param betas: the moving averages' coefficients of the gradient and of its outer product (Adam's)
    :param eps: added to ``sqrt`` of the eigenvalues of ``F`` (to ``sqrt(v)`` in Adam's update)
    :param max_dense_parameters: the largest group (in parameters) preconditioned by the full matrix
    :param damping: ``F + damping (tr(F) / d) I`` is inverted (Tikhonov damping, as natural-gradient methods damp
        their curvature): a direction whose second moment is a small fraction of the mean moves at most about
        ``1 / (2 sqrt(damping))`` times Adam's step (50 at the default)
    :param adam_steps: the steps each group takes with Adam's update before the full matrix's (0: from the first)
    :param fused: Adam's updates run torch's fused kernel, as ``th.optim.Adam(fused=True)`` does (the policies'
        default, see ``make_optimizer``); ``None``: where every parameter of the group is a floating-point tensor on
        a device with that kernel (decided at the group's first Adam step)
    """

    def __init__(
        self,
        params: Iterable[th.Tensor] | Iterable[dict[str, Any]],
        lr: float = 1e-3,
        betas: tuple[float, float] = (0.9, 0.999),
        eps: float = 1e-8,
        max_dense_parameters: int = 64,
        damping: float = 1e-4,
        adam_steps: int = 0,
        fused: bool | None = None,
    ):
        if not lr > 0:
            raise ValueError(f"NaturalAdam's learning rate must be > 0, got {lr!r}.")
        if not all(0.0 <= beta < 1.0 for beta in betas):
            raise ValueError(f"NaturalAdam's betas must lie in [0, 1), got {betas!r}.")
        if not (isinstance(max_dense_parameters, int) and max_dense_parameters >= 1):
            raise ValueError(
                f"max_dense_parameters must be an integer >= 1 (the largest group given the full matrix), got "
                f"{max_dense_parameters!r}."
            )
        if not damping > 0:
            raise ValueError(
                f"damping must be > 0 (added to F as a fraction of its mean eigenvalue; 1e-4 bounds a step at about 50 "
                f"of Adam's), got {damping!r}."
            )
        if not (isinstance(adam_steps, int) and adam_steps >= 0):
            raise ValueError(
                f"adam_steps must be an integer >= 0 (the steps taken with Adam's update first), got {adam_steps!r}."
            )
        defaults = dict(
            lr=lr,
            betas=betas,
            eps=eps,
            max_dense_parameters=max_dense_parameters,
            damping=damping,
            adam_steps=adam_steps,
            fused=fused,
        )
        super().__init__(params, defaults)

    @th.no_grad()
    def step(self, closure: Callable[[], float] | None = None) -> float | None:  # type: ignore[override]
        loss = None
        if closure is not None:
            with th.enable_grad():
                loss = closure()
        for group in self.param_groups:
            params = [param for param in group["params"] if param.grad is not None]
            if not params:
                continue
            if 1 < sum(param.numel() for param in params) <= group["max_dense_parameters"] and self._dense_due(params, group):
                self._dense_step(params, group)
            else:
                self._adam_step(params, group)
        return loss

    def _dense_due(self, params: list[th.Tensor], group: dict[str, Any]) -> bool:
        """Whether the group's step is the full matrix's; after ``adam_steps`` of Adam, Adam's state is dropped."""
        first = self.state[params[0]]
        if "dense_step" in first:
            return True
        if int(first.get("step", 0)) < group["adam_steps"]:
            return False
        for param in params:
            self.state.pop(param, None)
        return True

    def _moments(self, state: dict[str, Any], gradient: th.Tensor, outer: th.Tensor, group: dict[str, Any]):
        """Update the moving averages in ``state`` and return them bias-corrected."""
        beta1, beta2 = group["betas"]
        state["dense_step"] += 1
        state["exp_avg"].mul_(beta1).add_(gradient, alpha=1 - beta1)
        state["exp_avg_sq"].mul_(beta2).add_(outer, alpha=1 - beta2)
        step = state["dense_step"]
        return state["exp_avg"] / (1 - beta1**step), state["exp_avg_sq"] / (1 - beta2**step)

    def _dense_step(self, params: list[th.Tensor], group: dict[str, Any]) -> None:
        gradient = th.cat([param.grad.reshape(-1) for param in params])  # type: ignore[union-attr]
        # the group's moments live in its first parameter's state (torch saves state per parameter)
        state = self.state[params[0]]
        if not state:
            state["dense_step"] = 0
            state["exp_avg"] = th.zeros_like(gradient)
            state["exp_avg_sq"] = th.zeros(len(gradient), len(gradient), dtype=gradient.dtype, device=gradient.device)
        mean, second = self._moments(state, gradient, th.outer(gradient, gradient), group)
        second = second.double()
        mean_eigenvalue = max(second.trace().item(), 0.0) / len(gradient)
        if mean_eigenvalue == 0.0:  # no gradient yet: Adam's m / (sqrt(v) + eps) is 0 too, where F^{-1} m is 0 / 0
            return
        eigenvalues, eigenvectors = th.linalg.eigh(second)
        # F + damping tr(F) / d I: the step along a direction no larger than 1 / (2 sqrt(damping)) Adam-sized steps
        eigenvalues = eigenvalues.clamp_min(0.0) + group["damping"] * mean_eigenvalue
        # sqrt(tr F / d) F^{-1} m, with eps added to sqrt of each eigenvalue as Adam adds it to sqrt(v)
        scale = math.sqrt(mean_eigenvalue)
        inverse = 1.0 / (eigenvalues.sqrt() * (eigenvalues.sqrt() + group["eps"]))
        update = scale * (eigenvectors @ (inverse * (eigenvectors.T @ mean.double())))
        offset = 0
        for param in params:
            size = param.numel()
            param.add_(update[offset : offset + size].reshape(param.shape).to(param.dtype), alpha=-group["lr"])
            offset += size

    def _adam_step(self, params: list[th.Tensor], group: dict[str, Any]) -> None:
        """torch's Adam update (its functional form, with Adam's state layout), so that it is Adam's to the bit."""
        if group["fused"] is None:  # decided once per group, at its first Adam step, not at every step
            group["fused"] = fused_adam_supported(group["params"])
        fused = group["fused"]
        steps = []
        for param in params:
            state = self.state[param]
            if not state:
                # where th.optim.Adam keeps its step count: on the parameter's device for the fused kernel
                device = param.device if fused else th.device("cpu")
                state["step"] = th.zeros((), dtype=th.float32, device=device)
                state["exp_avg"] = th.zeros_like(param, memory_format=th.preserve_format)
                state["exp_avg_sq"] = th.zeros_like(param, memory_format=th.preserve_format)
            steps.append(state["step"])
        beta1, beta2 = group["betas"]
        adam(
            params,
            [param.grad for param in params],  # type: ignore[misc]
            [self.state[param]["exp_avg"] for param in params],
            [self.state[param]["exp_avg_sq"] for param in params],
            [],
            steps,
            foreach=None,  # th.optim.Adam's choice: the single-tensor loop on CPU, unless fused
            fused=fused,
            amsgrad=False,
            beta1=beta1,
            beta2=beta2,
            lr=group["lr"],
            weight_decay=0.0,
            eps=group["eps"],
            maximize=False,
        )
