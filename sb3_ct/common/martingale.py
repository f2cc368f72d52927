"""The windowed martingale target shared by every algorithm of the package, and the weights of its residuals."""

from __future__ import annotations

import torch as th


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
