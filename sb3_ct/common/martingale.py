"""The martingale loss of every algorithm of the package: the windowed target, its estimators and the value losses."""

from __future__ import annotations

import torch as th

from sb3_ct.common.buffers import TerminalSamples, WindowSamples


def windowed_martingale_target(
    reward_rates: th.Tensor,
    advantage_rates: th.Tensor,
    mask: th.Tensor,
    bootstrap_values: th.Tensor,
    terminated: th.Tensor,
    terminal_rewards: th.Tensor,
    dt: float,
    discount_rate: float,
) -> th.Tensor:
    """
    Target of the martingale loss (eq. 4.3 / the loss of Algorithm 1) over windows of transitions.

    For a window of ``n <= L`` valid steps starting at ``x_k``::

        target = sum_{l<n} exp(-beta l h) [r_{k+l} - q(x_{k+l}, a_{k+l})] h + exp(-beta n h) Y

    where ``Y`` is the terminal payoff ``g`` if the window ends on a termination and the
    (target) value network at the bootstrap state otherwise (truncation at ``T``, or a full window).
    With ``L = 1`` this is DAU's one-step target ``(r - A) h + exp(-beta h) V(x')``.

    Gradients flow through ``advantage_rates`` where they carry one (see
    :func:`restrict_advantage_gradient` for which steps do) and through ``bootstrap_values`` if the
    caller passes a tensor that requires them.

    :param reward_rates: ``(B, L)`` reward rates ``r``
    :param advantage_rates: ``(B, L)`` advantage rates ``q`` of the taken actions
    :param mask: ``(B, L)`` 1.0 for valid steps; each row is a run of ones then zeros
    :param bootstrap_values: ``(B,)`` value of the state after the last valid step
    :param terminated: ``(B,)`` 1.0 where the last valid step is a termination
    :param terminal_rewards: ``(B,)`` terminal payoff ``g`` at a termination
    :param dt: step size ``h`` in seconds
    :param discount_rate: discount rate ``beta`` (per second)
    :return: ``(B,)`` targets for ``V(x_k)``
    """
    window_length = reward_rates.shape[1]
    steps = th.arange(window_length, device=reward_rates.device, dtype=reward_rates.dtype)
    discounts = th.exp(-discount_rate * dt * steps)
    running_reward = (discounts * (reward_rates - advantage_rates) * mask).sum(dim=1) * dt
    n_valid = mask.sum(dim=1)
    bootstrap = th.where(terminated > 0.5, terminal_rewards, bootstrap_values)
    return running_reward + th.exp(-discount_rate * dt * n_valid) * bootstrap


ADVANTAGE_GRADIENTS = ("window_start", "window", "first_step")


def sample_later_steps(mask: th.Tensor, n_samples: int) -> tuple[th.Tensor, th.Tensor]:
    """
    Draw ``n_samples`` of each window's later steps ``1 .. n-1`` uniformly without replacement, with the
    weights that keep their share of the target unbiased.

    With ``"window_start"`` the later steps' advantage rates enter the target as values, and only through
    ``sum_{l=1}^{n-1} exp(-beta l h) q_{k+l} h``: the weighted sum over a uniform draw of ``m`` of the
    ``n - 1`` steps, each weighted ``(n - 1) / m``, has that sum as its expectation. The draw is
    independent of the window, so the gradient of the squared residual stays unbiased; only its variance
    grows (by the spread of ``q`` over the window, a term of order ``h`` against the increments' ``sqrt(L h)``).

    :param mask: ``(B, L)`` 1.0 for valid steps; each row is a run of ones then zeros
    :param n_samples: steps ``m >= 1`` to draw per window, at most ``L - 1`` (a window with no more than ``m``
        later steps keeps all of them, with weight 1)
    :return: ``(B, m)`` step indices in ``1 .. L-1`` and ``(B, m)`` weights, 0 for a drawn step past the window's end
    """
    later_mask = mask[:, 1:]
    # random keys, the steps past the end last: the m smallest keys are a uniform draw of the valid steps
    keys = th.rand(later_mask.shape, device=mask.device) + 2.0 * (later_mask < 0.5)
    steps = keys.topk(n_samples, dim=1, largest=False).indices
    n_later = later_mask.sum(dim=1, keepdim=True)
    weights = later_mask.gather(1, steps) * n_later / th.clamp(n_later, max=n_samples).clamp(min=1.0)
    return steps + 1, weights


def first_step_martingale_targets(
    reward_rates: th.Tensor,
    advantage_rates: th.Tensor,
    mask: th.Tensor,
    bootstrap_values: th.Tensor,
    first_step_end_values: th.Tensor,
    terminated: th.Tensor,
    terminal_rewards: th.Tensor,
    dt: float,
    discount_rate: float,
    first_step_length: int = 1,
) -> th.Tensor:
    """
    The window's target of ``V(x_k)`` for the value network and, beside it, the target of its first step alone
    for the advantage rate's test function; the first step is the window's first ``m = first_step_length`` steps
    of ``h`` (one step by default)::

        G   = windowed_martingale_target(...)                    (every rate a value: theta's target)
        G_1 = sum_{l<m} exp(-beta l h) h (r_{k+l} - q_{k+l}) + exp(-beta m h) V'(x_{k+m})
                                                                 (q_k's gradient: psi's target)

    Both are martingale conditions (windows of ``n`` and of ``m`` steps), so each estimating equation is unbiased
    at the true ``V`` and ``q``. The test function ``dq(x_k, a_k)/dpsi`` of ``"window_start"`` multiplies the whole
    window's residual, whose noise (the value's diffusion over the window) grows like ``n h`` while the
    advantage's share of it is one step's ``h q``; against ``G_1`` it multiplies ``m`` steps' noise only, about
    ``n / m`` times less variance for the same signal. The value network still learns from the whole window, whose
    longer bootstrap carries the payoff back in time faster than one-step targets (DAU's). A window of at most
    ``m`` steps (or one that ends within them) has ``G_1 = G``.

    :param reward_rates: ``(B, L)`` reward rates ``r``
    :param advantage_rates: ``(B, L)`` advantage rates ``q``; the first step's carries the gradient
    :param mask: ``(B, L)`` 1.0 for valid steps; each row is a run of ones then zeros
    :param bootstrap_values: ``(B,)`` value of the state after the last valid step
    :param first_step_end_values: ``(B,)`` value ``V'(x_{k+m})`` of the state after each window's first step
        (used where the window goes on after it; ignored when ``L <= m``)
    :param terminated: ``(B,)`` 1.0 where the last valid step is a termination
    :param terminal_rewards: ``(B,)`` terminal payoff ``g`` at a termination
    :param dt: step size ``h`` in seconds
    :param discount_rate: discount rate ``beta`` (per second)
    :param first_step_length: ``m >= 1``, the first step's number of steps of ``h``
    :return: ``(B, 2)``: ``G`` (no gradient in ``q``) and ``G_1``
    """
    window = windowed_martingale_target(
        reward_rates, advantage_rates.detach(), mask, bootstrap_values, terminated, terminal_rewards, dt, discount_rate
    )
    steps = first_step_length
    # windows that end within the first step bootstrap as the whole window does
    ends_early = mask[:, steps] < 0.5 if mask.shape[1] > steps else th.ones_like(terminated, dtype=th.bool)
    first_step = windowed_martingale_target(
        reward_rates[:, :steps],
        advantage_rates[:, :steps],
        mask[:, :steps],
        th.where(ends_early, bootstrap_values, first_step_end_values),
        terminated * ends_early,
        terminal_rewards,
        dt,
        discount_rate,
    )
    return th.stack([window, first_step], dim=1)


def restrict_advantage_gradient(advantage_rates: th.Tensor, advantage_gradient: str) -> th.Tensor:
    """
    Choose the test function of the advantage-rate update in the full-window target.

    - ``"window_start"``: the martingale orthogonality condition with the test function
      ``d q_psi(t, x_t, a_t) / d psi`` of Section 4 (the paper's update of ``psi``): only ``q`` at the
      window's first step carries a gradient, the later ones enter the target as values;
    - ``"window"``: the gradient of ``L_M`` through every ``q`` of the window (Algorithm 1 read literally);
    - ``"first_step"``: as ``"window_start"``, for :func:`first_step_martingale_targets`, which takes the first
      step's gradient against that step's own residual.

    All coincide for one-step windows.

    :param advantage_rates: ``(B, L)`` advantage rates of the window's steps
    :param advantage_gradient: one of :data:`ADVANTAGE_GRADIENTS`
    """
    if advantage_gradient == "window":
        return advantage_rates
    return th.cat([advantage_rates[:, :1], advantage_rates[:, 1:].detach()], dim=1)


def advantage_gradient_for(advantage_gradient: str, window_length: int) -> str:
    """``advantage_gradient`` on windows of ``window_length`` steps: ``"first_step"`` fits one-step windows as
    ``"window_start"`` does (to their whole residual)."""
    if advantage_gradient == "first_step" and window_length <= 1:
        return "window_start"
    return advantage_gradient


def window_targets(
    windows: WindowSamples,
    advantage_rates: th.Tensor,
    value_target: th.nn.Module,
    advantage_gradient: str,
    dt: float,
    discount_rate: float,
) -> th.Tensor:
    """
    The martingale targets of ``advantage_gradient``'s estimator from the windows' advantage rates of the taken
    actions (with their gradients), every bootstrap from the target value network: ``(B,)`` window targets
    (``"window_start"``, ``"window"``, and ``"first_step"`` on one-step windows) or ``(B, 2)`` window and first-step
    targets (``"first_step"``, :func:`first_step_martingale_targets`), for :func:`target_and_first_step_loss`.

    :param windows: the sampled windows
    :param advantage_rates: ``(B, L)`` advantage rates ``q`` of the windows' steps
    :param value_target: the target value network ``V'``
    :param advantage_gradient: one of :data:`ADVANTAGE_GRADIENTS`
    :param dt: step size ``h`` in seconds
    :param discount_rate: discount rate ``beta`` (per second)
    """
    estimator = advantage_gradient_for(advantage_gradient, windows.mask.shape[1])
    batch = len(windows.mask)
    states = [windows.next_observations]
    if estimator == "first_step":
        states.append(windows.observations[:, 1])
    with th.no_grad():  # one pass of the target network over every state it bootstraps from
        values = value_target(th.cat(states))
    data = (windows.rewards, restrict_advantage_gradient(advantage_rates, estimator), windows.mask, values[:batch])
    ends = (windows.terminated, windows.terminal_rewards)
    if estimator == "first_step":
        return first_step_martingale_targets(*data, values[batch:], *ends, dt=dt, discount_rate=discount_rate)
    return windowed_martingale_target(*data, *ends, dt=dt, discount_rate=discount_rate)


def target_and_first_step_loss(
    windows: WindowSamples, targets: th.Tensor, value_target: th.nn.Module
) -> tuple[th.Tensor, th.Tensor]:
    """
    The window-start target of ``L_M`` and the advantage's loss beyond it: for ``"first_step"``
    ``mean_batch (V'(x_k) - G_1)^2`` with ``G_1`` of :func:`first_step_martingale_targets` and ``V'`` the target value
    network (no gradient), the same network as the bootstraps; ``theta`` learns from the full window (in ``L_M``) alone.

    :param windows: the sampled windows
    :param targets: the targets of :func:`window_targets`
    :param value_target: the target value network ``V'``
    :return: ``(B,)`` targets of ``V(x_k)`` and the advantage's extra loss (0 but for ``"first_step"`` on windows of
        more than one step)
    """
    if targets.ndim == 1:
        return targets, th.zeros((), device=targets.device)
    with th.no_grad():
        start_values = value_target(windows.observations[:, 0])
    return targets[:, 0], ((start_values - targets[:, 1]) ** 2).mean()


def value_losses(
    value_net: th.nn.Module, start_states: th.Tensor, target: th.Tensor, terminal: TerminalSamples | None
) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
    """
    Martingale loss ``L_M = mean (V(x_k) - target)^2`` (eq. 4.3) and terminal value constraint
    ``L_C = mean (V(x_T) - g(x_T))^2``, with one pass of the value network over both batches.

    :return: ``(L_M, L_C, residuals)``; ``L_C`` is 0 while no episode has ended; the ``(B,)`` residuals
        ``V(x_k) - target`` come with their gradient
    """
    if terminal is None:
        start_values, terminal_loss = value_net(start_states), th.zeros((), device=target.device)
    else:
        values = value_net(th.cat([start_states, terminal.observations]))
        start_values, terminal_values = values.split([len(start_states), len(terminal.observations)])
        terminal_loss = ((terminal_values - terminal.terminal_rewards) ** 2).mean()
    residuals = start_values - target
    return (residuals**2).mean(), terminal_loss, residuals
