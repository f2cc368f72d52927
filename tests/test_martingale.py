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


def test_tail_targets_hand_computed_and_one_gradient_per_term():
    from sb3_ct.common.martingale import tail_martingale_targets

    h, beta = 0.5, 0.4
    decay = math.exp(-beta * h)
    rewards, q, mask, bootstrap, terminated, payoff = two_windows()
    targets = tail_martingale_targets(rewards, q, mask, bootstrap, terminated, payoff, dt=h, discount_rate=beta)
    last = 4.0 * h + decay * 10.0
    middle = 1.0 * h + decay * last
    expected = th.tensor([[0.5 * h + decay * middle, middle, last], [3.0 * h + decay * (-7.0), -7.0, -7.0]])
    th.testing.assert_close(targets, expected)
    # G_0 is the full window's target
    full = windowed_martingale_target(rewards, q, mask, bootstrap, terminated, payoff, dt=h, discount_rate=beta)
    th.testing.assert_close(targets[:, 0], full)
    # term l carries the gradient of q_l alone: d G_l / d q_j = -h [j == l] on valid steps
    for step in range(3):
        (grad,) = th.autograd.grad(targets[0, step], q, retain_graph=True)
        th.testing.assert_close(grad[0], th.tensor([-h if j == step else 0.0 for j in range(3)]))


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


def test_first_step_time_sets_the_first_step_in_seconds_and_covering_the_window_is_window_start():
    import hashlib

    from sb3_ct import CTDDPG
    from sb3_ct.envs import LQVecEnv
    from sb3_ct.envs.lq import MODEL_AWARE

    def trained(**estimator) -> tuple[CTDDPG, str]:
        env = LQVecEnv(num_envs=2, h=0.05, seed=0, **MODEL_AWARE)
        model = CTDDPG(
            "MlpPolicy", env, window_length=(2, 3), learning_starts=40, batch_size=8, policy_kwargs=dict(net_arch=[8]),
            seed=0, **estimator,
        )  # fmt: skip
        model.learn(80)
        digest = hashlib.sha256(b"".join(p.detach().numpy().tobytes() for p in model.policy.parameters()))
        return model, digest.hexdigest()

    model, one_step = trained(advantage_gradient="first_step")
    assert model.first_step_length() == 1
    model, two_steps = trained(advantage_gradient="first_step", first_step_time=0.1)
    assert model.first_step_length() == 2
    # the first step of windows of 2-3 steps covers the 2-step ones: a different fit from one step's
    assert two_steps != one_step
    # a first step at least as long as every window: each window is fitted as with "window_start", bit for bit
    model, covering = trained(advantage_gradient="first_step", first_step_time=0.15)
    assert model.first_step_length() == 3
    assert covering == trained(advantage_gradient="window_start")[1]
    assert covering != one_step
    # the duration stays in seconds when the step size changes
    model.dt = 0.01
    assert model.first_step_length() == 15
    env = LQVecEnv(num_envs=2, h=0.05, seed=0, **MODEL_AWARE)
    with pytest.raises(ValueError, match=r"first_step_time is the duration"):
        CTDDPG("MlpPolicy", env, advantage_gradient="first_step", first_step_time=0.0)
    with pytest.raises(ValueError, match=r"first_step_time=0.1 sets the step of.*'window_start'"):
        CTDDPG("MlpPolicy", env, first_step_time=0.1)


def test_each_step_targets_hand_computed_with_one_gradient_per_step():
    from sb3_ct.common.martingale import each_step_martingale_targets, restrict_advantage_gradient

    h, beta = 0.5, 0.4
    decay = math.exp(-beta * h)
    rewards, q, mask, bootstrap, terminated, payoff = two_windows()
    full = windowed_martingale_target(rewards, q, mask, bootstrap, terminated, payoff, dt=h, discount_rate=beta)
    # steps of one step of h: V'(x_{k+1}), V'(x_{k+2}) bootstrap the first two, the window's end the last; the
    # one-step window ends on its termination (column 0 of the values is each step's own start, not used)
    start_values = th.tensor([[0.0, 5.0, 6.0], [0.0, 99.0, 99.0]])
    targets = each_step_martingale_targets(
        rewards, restrict_advantage_gradient(q, "each_step"), mask, bootstrap, start_values, terminated, payoff,
        dt=h, discount_rate=beta,
    )  # fmt: skip
    th.testing.assert_close(targets[:, 0], full.detach())
    expected = [0.5 * h + decay * 5.0, 1.0 * h + decay * 6.0, 4.0 * h + decay * 10.0]
    th.testing.assert_close(targets[0, 1:], th.tensor(expected))
    th.testing.assert_close(targets[1, 1], th.tensor(3.0 * h + decay * -7.0))
    for step in range(3):  # each step's target carries its own rate's gradient alone
        (grad,) = th.autograd.grad(targets[0, 1 + step], q, retain_graph=True)
        th.testing.assert_close(grad[0], th.tensor([-h if j == step else 0.0 for j in range(3)]))
    # steps of two steps of h: (r - q) h over steps 0-1 then V'(x_{k+2}); step 2 alone to the window's end
    targets = each_step_martingale_targets(
        rewards, restrict_advantage_gradient(q, "each_step"), mask, bootstrap, start_values[:, ::2], terminated,
        payoff, dt=h, discount_rate=beta, step_length=2,
    )  # fmt: skip
    th.testing.assert_close(targets[0, 1:], th.tensor([(0.5 + decay * 1.0) * h + decay**2 * 6.0, 4.0 * h + decay * 10.0]))
    th.testing.assert_close(targets[1, 1], th.tensor(3.0 * h + decay * -7.0))
    (grad,) = th.autograd.grad(targets[0, 1], q, retain_graph=True)
    th.testing.assert_close(grad[0], th.tensor([-h, 0.0, 0.0]))  # the later rate of the step is a value
    (grad,) = th.autograd.grad(targets[0, 2], q)
    th.testing.assert_close(grad[0], th.tensor([0.0, 0.0, -h]))


def test_each_step_mode_fits_every_step_and_is_window_start_where_the_step_covers_the_window():
    import hashlib

    from sb3_ct import CTDDPG
    from sb3_ct.envs import LQVecEnv
    from sb3_ct.envs.lq import MODEL_AWARE

    kwargs = dict(window_length=(2, 3), learning_starts=40, batch_size=8, policy_kwargs=dict(net_arch=[8]), seed=0)

    def trained(**estimator) -> tuple[CTDDPG, str]:
        model = CTDDPG("MlpPolicy", LQVecEnv(num_envs=2, h=0.05, seed=0, **MODEL_AWARE), **kwargs, **estimator)
        model.learn(80)
        digest = hashlib.sha256(b"".join(p.detach().numpy().tobytes() for p in model.policy.parameters()))
        return model, digest.hexdigest()

    model, each_step = trained(advantage_gradient="each_step")
    assert each_step != trained(advantage_gradient="first_step")[1]
    # the advantage's loss: every valid step's residual against the target network at the step's start
    windows = model.replay_buffer.sample_windows(8, 3)
    states = windows.observations[:, 0]
    targets = model.martingale_target(windows, model.actor(states))
    assert targets.shape == (8, 4)
    target, each_step_loss = model._split_targets(windows, targets)
    with th.no_grad():
        start_values = model.value_target(windows.observations.flatten(0, 1)).reshape(8, 3)
        expected = (((start_values - targets[:, 1:]) * windows.mask) ** 2).sum(dim=1).mean()
    th.testing.assert_close(each_step_loss.detach(), expected)
    model.advantage_gradient = "window_start"  # the value network's target is the window's
    th.testing.assert_close(target.detach(), model.martingale_target(windows, model.actor(states)).detach())
    # a step as long as every window: each window is fitted as with "window_start", bit for bit
    covering = trained(advantage_gradient="each_step", first_step_time=0.15)[1]
    assert covering == trained(advantage_gradient="window_start")[1]
    env = LQVecEnv(num_envs=2, h=0.05, seed=0, **MODEL_AWARE)
    with pytest.raises(ValueError, match=r"residual_weighting=True.*'each_step'"):
        CTDDPG("MlpPolicy", env, advantage_gradient="each_step", residual_weighting=True, **kwargs)
    with pytest.raises(ValueError, match=r"later_step_samples=2 needs.*'each_step' every step carries a gradient"):
        CTDDPG("MlpPolicy", env, advantage_gradient="each_step", later_step_samples=2, **kwargs)


def test_first_step_mode_adds_the_first_steps_loss_and_refuses_residual_weighting():
    from sb3_ct import CTDDPG
    from sb3_ct.envs import LQVecEnv
    from sb3_ct.envs.lq import MODEL_AWARE

    env = LQVecEnv(num_envs=2, h=0.05, seed=0, **MODEL_AWARE)
    kwargs = dict(window_length=4, learning_starts=40, batch_size=8, policy_kwargs=dict(net_arch=[8]), seed=0)
    model = CTDDPG("MlpPolicy", env, advantage_gradient="first_step", **kwargs)
    model.learn(60)
    windows = model.replay_buffer.sample_windows(8, 4)
    states = windows.observations[:, 0]
    targets = model.martingale_target(windows, model.actor(states))
    target, first_step_loss = model._split_targets(windows, targets)
    with th.no_grad():
        expected = ((model.value_target(states) - targets[:, 1]) ** 2).mean()
    th.testing.assert_close(first_step_loss.detach(), expected)
    # the value network's target is the window's, as with "window_start"
    model.advantage_gradient = "window_start"
    th.testing.assert_close(target.detach(), model.martingale_target(windows, model.actor(states)).detach())
    with pytest.raises(ValueError, match=r"residual_weighting=True.*'first_step'"):
        CTDDPG("MlpPolicy", env, advantage_gradient="first_step", residual_weighting=True, **kwargs)


def test_tail_mode_gives_the_window_start_gradient_to_g0_and_q_l_to_each_tail_term():
    # the tail terms must keep their gradients: a restriction that detached the later steps (as
    # "window_start" does) made "tail" train exactly as "window_start"
    from sb3_ct.common.martingale import restrict_advantage_gradient, tail_martingale_targets

    q = th.tensor([[0.3, 0.1, -0.2]], requires_grad=True)
    targets = tail_martingale_targets(
        th.zeros(1, 3),
        restrict_advantage_gradient(q, "tail"),
        th.ones(1, 3),
        th.zeros(1),
        th.zeros(1),
        th.zeros(1),
        dt=0.1,
        discount_rate=0.0,
    )
    for step in range(3):
        (grad,) = th.autograd.grad(targets[0, step], q, retain_graph=True)
        th.testing.assert_close(grad, th.tensor([[-0.1 if j == step else 0.0 for j in range(3)]]))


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
