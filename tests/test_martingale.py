import math

import pytest
import torch as th

from sb3_ct.common.martingale import windowed_martingale_target


def test_hand_computed_windows():
    h, beta = 0.5, 0.4
    decay = math.exp(-beta * h)
    rewards = th.tensor([[1.0, 2.0, 3.0], [1.0, -1.0, 0.0], [4.0, 0.0, 0.0]])
    advantages = th.tensor([[0.5, 1.0, -1.0], [0.0, 2.0, 9.0], [1.0, 9.0, 9.0]])
    mask = th.tensor([[1.0, 1.0, 1.0], [1.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
    bootstrap = th.tensor([10.0, 20.0, 30.0])
    terminated = th.tensor([0.0, 0.0, 1.0])
    payoff = th.tensor([0.0, 0.0, -7.0])
    target = windowed_martingale_target(rewards, advantages, mask, bootstrap, terminated, payoff, dt=h, discount_rate=beta)
    expected = th.tensor(
        [
            # full window of 3: sum e^{-beta l h} (r - q) h + e^{-3 beta h} V
            (0.5 + decay * 1.0 + decay**2 * 4.0) * h + decay**3 * 10.0,
            # truncated after 2 steps: bootstrap from the value network after 2 steps
            (1.0 + decay * (-3.0)) * h + decay**2 * 20.0,
            # terminated after 1 step: bootstrap with the terminal payoff, not V
            3.0 * h + decay * (-7.0),
        ]
    )
    th.testing.assert_close(target, expected)


def test_one_step_is_dau_target():
    h, beta = 0.01, 0.8
    r, q, v_next = th.tensor([[2.0]]), th.tensor([[0.5]]), th.tensor([3.0])
    target = windowed_martingale_target(r, q, th.ones(1, 1), v_next, th.zeros(1), th.zeros(1), dt=h, discount_rate=beta)
    assert target.item() == pytest.approx((2.0 - 0.5) * h + math.exp(-beta * h) * 3.0)


def test_gradient_flows_through_advantage():
    q = th.tensor([[0.3, 0.1]], requires_grad=True)
    target = windowed_martingale_target(
        th.zeros(1, 2), q, th.ones(1, 2), th.zeros(1), th.zeros(1), th.zeros(1), dt=0.1, discount_rate=0.0
    )
    target.sum().backward()
    assert q.grad is not None
    th.testing.assert_close(q.grad, th.tensor([[-0.1, -0.1]]))


def test_advantage_gradient_test_functions():
    from sb3_ct.common.martingale import restrict_advantage_gradient

    for advantage_gradient, expected in (("window_start", [[-0.1, 0.0, 0.0]]), ("window", [[-0.1, -0.1, -0.1]])):
        q = th.tensor([[0.3, 0.1, -0.2]], requires_grad=True)
        restricted = restrict_advantage_gradient(q, advantage_gradient)
        th.testing.assert_close(restricted, q)  # the values are the same
        target = windowed_martingale_target(
            th.zeros(1, 3), restricted, th.ones(1, 3), th.zeros(1), th.zeros(1), th.zeros(1), dt=0.1, discount_rate=0.0
        )
        target.sum().backward()
        th.testing.assert_close(q.grad, th.tensor(expected))


def two_windows() -> tuple[th.Tensor, ...]:
    """A window of 3 steps with a bootstrap and a one-step window that ends on a termination (payoff -7)."""
    rewards = th.tensor([[1.0, 2.0, 3.0], [4.0, 0.0, 0.0]])
    q = th.tensor([[0.5, 1.0, -1.0], [1.0, 9.0, 9.0]], requires_grad=True)
    mask = th.tensor([[1.0, 1.0, 1.0], [1.0, 0.0, 0.0]])
    bootstrap, terminated, payoff = th.tensor([10.0, 30.0]), th.tensor([0.0, 1.0]), th.tensor([0.0, -7.0])
    return rewards, q, mask, bootstrap, terminated, payoff


def test_first_step_targets_hand_computed_with_the_advantage_gradient_on_the_first_step_alone():
    from sb3_ct.common.martingale import first_step_martingale_targets, restrict_advantage_gradient

    h, beta = 0.5, 0.4
    decay = math.exp(-beta * h)
    rewards, q, mask, bootstrap, terminated, payoff = two_windows()
    second_values = th.tensor([5.0, 99.0])  # the one-step window's is not used: it has no second state
    targets = first_step_martingale_targets(
        rewards, restrict_advantage_gradient(q, "first_step"), mask, bootstrap, second_values, terminated, payoff,
        dt=h, discount_rate=beta,
    )  # fmt: skip
    full = windowed_martingale_target(rewards, q, mask, bootstrap, terminated, payoff, dt=h, discount_rate=beta)
    th.testing.assert_close(targets[:, 0], full.detach())
    # a window of several steps bootstraps its first step from V'(x_{k+1}); a one-step window is its own first step
    th.testing.assert_close(targets[:, 1], th.tensor([0.5 * h + decay * 5.0, 3.0 * h + decay * -7.0]))
    # the value network's target has every rate as a value; the first step's carries q_k's gradient alone
    (grad,) = th.autograd.grad(targets[:, 0].sum(), q, retain_graph=True)
    th.testing.assert_close(grad, th.zeros_like(q))
    (grad,) = th.autograd.grad(targets[:, 1].sum(), q)
    th.testing.assert_close(grad, th.tensor([[-h, 0.0, 0.0], [-h, 0.0, 0.0]]))


def test_first_step_of_two_steps_hand_computed():
    from sb3_ct.common.martingale import first_step_martingale_targets, restrict_advantage_gradient

    h, beta = 0.5, 0.4
    decay = math.exp(-beta * h)
    rewards, q, mask, bootstrap, terminated, payoff = two_windows()
    end_values = th.tensor([5.0, 99.0])  # V'(x_{k+2}); the one-step window ends within its first step
    targets = first_step_martingale_targets(
        rewards, restrict_advantage_gradient(q, "first_step"), mask, bootstrap, end_values, terminated, payoff,
        dt=h, discount_rate=beta, first_step_length=2,
    )  # fmt: skip
    # two steps of (r - q) h, then V'(x_{k+2}); the later step's rate is a value, q_k carries the gradient alone
    expected = th.tensor([(0.5 + decay * 1.0) * h + decay**2 * 5.0, 3.0 * h + decay * -7.0])
    th.testing.assert_close(targets[:, 1], expected)
    (grad,) = th.autograd.grad(targets[:, 1].sum(), q)
    th.testing.assert_close(grad, th.tensor([[-h, 0.0, 0.0], [-h, 0.0, 0.0]]))


def test_first_step_mode_adds_the_first_steps_loss_and_refuses_residual_weighting():
    from sb3_ct import CTDDPG
    from sb3_ct.common.martingale import target_and_first_step_loss
    from sb3_ct.envs import LQVecEnv
    from sb3_ct.envs.lq import MODEL_AWARE
    from sb3_ct.experimental import ResidualWeightedCTDDPG

    env = LQVecEnv(num_envs=2, h=0.05, seed=0, **MODEL_AWARE)
    kwargs = dict(window_length=4, learning_starts=40, batch_size=8, policy_kwargs=dict(net_arch=[8]), seed=0)
    model = CTDDPG("MlpPolicy", env, advantage_gradient="first_step", **kwargs)
    model.learn(60)
    windows = model.replay_buffer.sample_windows(8, 4)
    states = windows.observations[:, 0]
    targets = model.martingale_target(windows, model.actor(states))
    target, first_step_loss = target_and_first_step_loss(windows, targets, model.value_target)
    with th.no_grad():
        expected = ((model.value_target(states) - targets[:, 1]) ** 2).mean()
    th.testing.assert_close(first_step_loss.detach(), expected)
    # the value network's target is the window's, as with "window_start"
    model.advantage_gradient = "window_start"
    th.testing.assert_close(target.detach(), model.martingale_target(windows, model.actor(states)).detach())
    with pytest.raises(ValueError, match=r"residual weighting.*'first_step'"):
        ResidualWeightedCTDDPG("MlpPolicy", env, advantage_gradient="first_step", **kwargs)


def test_later_step_draws_are_uniform_and_weighted_to_the_full_sum():
    from sb3_ct.common.martingale import sample_later_steps

    th.manual_seed(0)
    mask = th.ones(40_000, 8)
    mask[:20_000, 3:] = 0.0  # windows of 3 valid steps (2 later ones) and full windows (7 later ones)
    steps, weights = sample_later_steps(mask, 2)
    assert steps.shape == weights.shape == (40_000, 2)
    assert (steps >= 1).all() and (steps < 8).all()
    assert (steps[:, 0] != steps[:, 1]).all()  # without replacement
    # the weighted indicators of the draws have the later steps' mask as their mean: the target's share
    # of the later steps is unbiased
    counted = th.zeros_like(mask).scatter_(1, steps, weights)
    th.testing.assert_close(counted[:, 0], th.zeros(40_000))
    th.testing.assert_close(counted[20_000:, 1:].mean(dim=0), th.ones(7), atol=0.04, rtol=0.0)
    # a window with no more later steps than draws keeps each of them, with weight 1
    th.testing.assert_close(counted[:20_000, 1:3], th.ones(20_000, 2))
    th.testing.assert_close(counted[:20_000, 3:], th.zeros(20_000, 5))
    one_step = sample_later_steps(th.tensor([[1.0, 0.0, 0.0]]), 1)[1]
    th.testing.assert_close(one_step, th.zeros(1, 1))  # no later step: nothing to weigh


def test_ctddpg_target_with_later_step_draws_averages_to_the_full_target():
    from stable_baselines3.common.env_util import make_vec_env

    from sb3_ct import CTDDPG

    env = make_vec_env("sb3_ct/ModelAgnosticLQ-v0", n_envs=2, seed=0, env_kwargs=dict(h=0.05))
    model = CTDDPG(
        "MlpPolicy", env, learning_starts=50, batch_size=32, window_length=6, critic_warmup_steps=0,
        later_step_samples=2, policy_kwargs=dict(net_arch=[16, 16]), seed=0,
    )  # fmt: skip
    model.learn(300)
    windows = model.replay_buffer.sample_windows(16, 6)
    start_actions = model.actor(windows.observations[:, 0])
    model.later_step_samples = None
    full = model.martingale_target(windows, start_actions)
    first_layer = next(model.critic.advantage.parameters())
    (full_gradient,) = th.autograd.grad(full.sum(), [first_layer])
    model.later_step_samples = 2
    draws = th.stack([model.martingale_target(windows, start_actions).detach() for _ in range(3000)])
    assert not th.allclose(draws[0], draws[1])  # the draws differ ...
    # ... and average to the full window's target (standard error at most 3e-4 here; weights of 1 in place of
    # (n - 1) / m miss it by 1.4e-2)
    th.testing.assert_close(draws.mean(dim=0), full.detach(), atol=1.5e-3, rtol=0.0)
    # the window start's rate carries the same gradient as with every step evaluated
    (drawn_gradient,) = th.autograd.grad(model.martingale_target(windows, start_actions).sum(), [first_layer])
    th.testing.assert_close(drawn_gradient, full_gradient)


def test_later_step_samples_errors_say_what_to_do():
    from stable_baselines3.common.env_util import make_vec_env

    from sb3_ct import CTDDPG

    env = make_vec_env("sb3_ct/ModelAgnosticLQ-v0", n_envs=1, env_kwargs=dict(h=0.05))
    for bad in (0, 1.5, True, "auto"):
        with pytest.raises(ValueError, match="later_step_samples must be an int >= 1, or None"):
            CTDDPG("MlpPolicy", env, later_step_samples=bad)
    with pytest.raises(ValueError, match=r"needs advantage_gradient='window_start'.*pass None"):
        CTDDPG("MlpPolicy", env, advantage_gradient="window", later_step_samples=1)
    assert CTDDPG("MlpPolicy", env).later_step_samples is None  # every step unless asked
