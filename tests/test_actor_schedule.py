"""The actor's schedule (critic warm-up, policy delay), its saturation diagnostics, and the horizon bootstrap."""

import numpy as np
import pandas as pd
import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure

from sb3_ct import CTDDPG, CTSPG, DAU


def actor_vector(model) -> th.Tensor:
    return th.nn.utils.parameters_to_vector(model.actor.parameters()).detach().clone()


def lq_env(n_envs: int = 2):
    return make_vec_env("sb3_ct/ModelAgnosticLQ-v0", n_envs=n_envs, seed=0, env_kwargs=dict(h=0.05))


@pytest.mark.parametrize("algorithm", [CTDDPG, DAU, CTSPG])
def test_actor_waits_for_the_critic_warmup(algorithm, tiny_kwargs):
    # learning_starts=50 of 2 envs, one gradient step per vec step: 2 x 100 - 50 steps -> 75 updates
    model = algorithm("MlpPolicy", lq_env(), critic_warmup_steps=80, **tiny_kwargs)
    start = actor_vector(model)
    critic_start = th.nn.utils.parameters_to_vector(model.critic.parameters()).detach().clone()
    model.learn(200)
    assert 0 < model._n_updates <= 80
    th.testing.assert_close(actor_vector(model), start)  # the actor has not moved ...
    assert not th.equal(th.nn.utils.parameters_to_vector(model.critic.parameters()), critic_start)  # ... the critic has
    model.learn(100, reset_num_timesteps=False)  # past the warm-up, the actor learns
    assert model._n_updates > 80
    assert not th.equal(actor_vector(model), start)


def test_policy_delay_counts_actor_steps(tiny_kwargs):
    model = CTDDPG("MlpPolicy", lq_env(1), critic_warmup_steps=4, policy_delay=3, **tiny_kwargs)
    due = []
    for update in range(1, 14):
        model._n_updates = update
        due.append(model._actor_step_due())
    # steps 1-4 warm up the critic, then every third step moves the actor: 7, 10, 13
    assert [update for update, is_due in zip(range(1, 14), due, strict=True) if is_due] == [7, 10, 13]


@pytest.mark.parametrize(
    "kwargs,message",
    [
        (dict(critic_warmup_steps=-1), "critic_warmup_steps"),
        (dict(critic_warmup_steps=2.5), "critic_warmup_steps"),
        (dict(policy_delay=0), "policy_delay"),
        (dict(horizon_bootstrap="g"), "horizon_bootstrap"),
        (dict(advantage_gradient="tails"), "advantage_gradient"),
    ],
)
def test_bad_schedule_arguments_say_what_to_do(kwargs, message, tiny_kwargs):
    with pytest.raises(ValueError, match=message):
        CTDDPG("MlpPolicy", lq_env(1), **kwargs, **tiny_kwargs)


def test_saturation_diagnostics_see_an_actor_at_the_bound(tiny_kwargs, tmp_path):
    model = CTDDPG("MlpPolicy", lq_env(), critic_warmup_steps=0, **tiny_kwargs)
    # drive the pre-tanh output far past the bound: every action saturates
    last = model.actor.mu[-2]
    with th.no_grad():
        last.weight.zero_()
        last.bias.fill_(20.0)
    policy_actions, pre_tanh = model._policy_actions(th.zeros(3, *model.observation_space.shape))
    th.testing.assert_close(pre_tanh, th.full((3, 1), 20.0))
    th.testing.assert_close(policy_actions, model.actor(th.zeros(3, *model.observation_space.shape)))
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(120, log_interval=1)
    progress = pd.read_csv(tmp_path / "progress.csv")
    for key in ("train/actions_at_bound", "train/pre_tanh_abs_mean", "train/inward_slope_at_bound"):
        assert key in progress.columns
    assert progress["train/actions_at_bound"].dropna().iloc[0] == pytest.approx(1.0)
    assert progress["train/pre_tanh_abs_mean"].dropna().iloc[0] > 15.0
    inward = progress["train/inward_slope_at_bound"].dropna()
    assert ((inward >= 0) & (inward <= 1)).all()


@pytest.mark.parametrize("horizon_bootstrap", ["value", "payoff"])
def test_horizon_bootstrap(horizon_bootstrap, tiny_kwargs):
    # 4 steps of h = 0.25 per episode: every window that reaches the episode end is cut by the time limit
    env = make_vec_env("sb3_ct/LQ-v0", n_envs=1, seed=0, env_kwargs=dict(h=0.25, T=1.0, G=1.0, w=3.0))
    model = CTDDPG("MlpPolicy", env, horizon_bootstrap=horizon_bootstrap, window_length=4, **tiny_kwargs)
    model.learn(40)
    np.random.seed(0)
    _, windows, _ = model._sample_windows_and_terminals(64)
    reaches_end = windows.truncated > 0
    assert reaches_end.any()
    if horizon_bootstrap == "payoff":
        # the time limit is the problem's end: bootstrap with g(x_T) = -(x_T - 3)^2 < 0, known exactly
        assert th.all(windows.terminated[reaches_end] == 1.0)
        assert th.all(windows.terminal_rewards[reaches_end] < 0)
    else:
        assert th.all(windows.terminated[reaches_end] == 0.0)


def saturated_pre_tanh_after_training(pre_tanh_penalty: float, tiny_kwargs) -> float:
    """Mean |pre-tanh output| after 150 updates of an actor started far past the bound (u = 20)."""
    model = CTDDPG("MlpPolicy", lq_env(), critic_warmup_steps=0, pre_tanh_penalty=pre_tanh_penalty, **tiny_kwargs)
    with th.no_grad():
        model.actor.mu[-2].bias.fill_(20.0)
    model.learn(200)
    _, pre_tanh = model._policy_actions(th.as_tensor(model.replay_buffer.observations[:100, 0]))
    assert pre_tanh is not None
    return pre_tanh.abs().mean().item()


def test_pre_tanh_penalty_brings_a_saturated_actor_back():
    # tanh'(20) is 0 in float32: the critic's gradient cannot move the actor, only the penalty can
    # (seen: 19.95 without it, 1.37 with lambda = 1, 4.28 with the default 1e-3)
    tiny_kwargs = dict(learning_starts=50, batch_size=32, policy_kwargs=dict(net_arch=[16, 16]), seed=0, learning_rate=1e-2)
    assert saturated_pre_tanh_after_training(0.0, tiny_kwargs) > 19.0
    assert saturated_pre_tanh_after_training(1.0, tiny_kwargs) < 15.0
    with pytest.raises(ValueError, match="pre_tanh_penalty"):
        CTDDPG("MlpPolicy", lq_env(1), pre_tanh_penalty=-1.0, **tiny_kwargs)


@pytest.mark.parametrize("algorithm", [CTDDPG, CTSPG])
def test_tail_estimator_trains_and_logs_its_loss(algorithm, tiny_kwargs, tmp_path):
    model = algorithm(
        "MlpPolicy", lq_env(), advantage_gradient="tail", window_length=(2, 4), critic_warmup_steps=10, **tiny_kwargs
    )
    start = th.nn.utils.parameters_to_vector(model.critic.advantage.parameters()).detach().clone()
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(300, log_interval=1)
    assert not th.equal(th.nn.utils.parameters_to_vector(model.critic.advantage.parameters()), start)
    tail_loss = pd.read_csv(tmp_path / "progress.csv")["train/tail_loss"].dropna()
    assert len(tail_loss) > 0 and (tail_loss > 0).all()


def test_tail_terms_give_the_later_steps_test_functions_a_gradient(tiny_kwargs):
    # "tail" once trained exactly as "window_start" (its later terms had lost their gradients): the
    # advantage network's gradient must differ from the window-start one by the tail terms' own
    model = CTDDPG("MlpPolicy", lq_env(), advantage_gradient="tail", window_length=4, critic_warmup_steps=0, **tiny_kwargs)
    model.learn(200)
    windows = model.replay_buffer.sample_windows(64, 4)

    def advantage_gradient(mode: str) -> tuple[th.Tensor, th.Tensor]:
        model.advantage_gradient = mode
        targets = model.martingale_target(windows, model.actor(windows.observations[:, 0]))
        target, tail_loss = model._split_targets(windows, targets)
        loss = ((model.critic.value(windows.observations[:, 0]) - target) ** 2).mean() + tail_loss
        grads = th.autograd.grad(loss, list(model.critic.advantage.parameters()))
        return th.cat([grad.flatten() for grad in grads]), tail_loss

    tail, tail_loss = advantage_gradient("tail")
    start, no_tail_loss = advantage_gradient("window_start")
    assert tail_loss > 0 and no_tail_loss == 0
    assert (tail - start).norm() > 0.1 * start.norm()


def test_frozen_gives_back_each_parameters_own_requires_grad():
    from torch import nn

    from sb3_ct.common.policies import frozen

    module = nn.Sequential(nn.Linear(2, 2), nn.Linear(2, 1))
    module[0].requires_grad_(False)  # the user froze the first layer
    with frozen(module):
        assert not any(parameter.requires_grad for parameter in module.parameters())
    assert [parameter.requires_grad for parameter in module.parameters()] == [False, False, True, True]


def test_tail_terms_compare_their_targets_with_the_target_value_network(tiny_kwargs):
    # with the online V as the later states' baseline, the later q fit V(x_{k+1}) - ... and the window's target
    # bootstraps from the online network: the tail estimator diverged that way on general LQ problems
    model = CTDDPG("MlpPolicy", lq_env(), advantage_gradient="tail", window_length=4, critic_warmup_steps=0, **tiny_kwargs)
    model.learn(200)
    with th.no_grad():
        for parameter in model.value_target.parameters():
            parameter.add_(0.5 * th.randn_like(parameter))
    windows = model.replay_buffer.sample_windows(64, 4)
    with th.no_grad():
        targets = model.martingale_target(windows, model.actor(windows.observations[:, 0]))
        _, tail_loss = model._split_targets(windows, targets)
        later = windows.observations[:, 1:].reshape(64 * 3, -1)

        def tail_loss_with(value_net: th.nn.Module) -> th.Tensor:
            residuals = (value_net(later).reshape(64, 3) - targets[:, 1:]) * windows.mask[:, 1:]
            return (residuals**2).sum(dim=1).mean()

        assert th.isclose(tail_loss, tail_loss_with(model.value_target))
        assert not th.isclose(tail_loss, tail_loss_with(model.critic.value))


def centred_model_and_batch(tiny_kwargs, n_rows: int, seed: int):
    """A briefly trained CT-DDPG with the centred test function (noise std 0.5), and ``n_rows`` of its buffer's
    states with the policy's actions ``mu`` and actions drawn from the current policy's behaviour law."""
    model = CTDDPG(
        "MlpPolicy", lq_env(), centred_test_function=True, exploration_std=0.5, critic_warmup_steps=0, **tiny_kwargs
    )
    model.learn(200)
    th.manual_seed(seed)
    obs = model.replay_buffer.sample_windows(n_rows, 1).observations[:, 0]
    with th.no_grad():
        mu = model.actor(obs)
    actions = th.clamp(mu + 0.5 * th.randn_like(mu), -1.0, 1.0)
    return model, obs, mu, actions


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_centred_test_function_keeps_the_rates_and_takes_the_noise_mean_out_of_their_gradient(tiny_kwargs, seed):
    model, obs, mu, actions = centred_model_and_batch(tiny_kwargs, 8192, seed)

    def rates_and_mean_gradient(centred: bool) -> tuple[th.Tensor, th.Tensor]:
        model.centred_test_function = centred
        rates = model._recentred_advantage_rates(obs, actions, mu)
        grads = th.autograd.grad(rates.mean(), list(model.critic.advantage.parameters()))
        return rates.detach(), th.cat([grad.flatten() for grad in grads])

    centred_rates, centred_gradient = rates_and_mean_gradient(True)
    rates, gradient = rates_and_mean_gradient(False)
    th.testing.assert_close(centred_rates, rates)
    # the gradient of mean(q) is the mean effect on psi of a residual that is the same at every action (here 1):
    # re-centred at mu it is the test function's curvature term; centred on the noise it is only sampling noise
    assert centred_gradient.norm() < 0.3 * gradient.norm()


def test_centring_pairs_estimate_the_noise_mean_closer_and_keep_the_rates(tiny_kwargs):
    model, obs, mu, actions = centred_model_and_batch(tiny_kwargs, 256, seed=0)

    def rates_and_gradient(pairs: int, seed: int) -> tuple[th.Tensor, th.Tensor]:
        model.centring_pairs = pairs
        th.manual_seed(seed)
        rates = model._recentred_advantage_rates(obs, actions, mu)
        grads = th.autograd.grad(rates.sum(), list(model.critic.advantage.parameters()))
        return rates.detach(), th.cat([grad.flatten() for grad in grads])

    # the test function's noise mean, estimated with many pairs: what K pairs estimate with an error ~ 1 / sqrt(K)
    reference_rates, reference = rates_and_gradient(512, seed=100)
    errors = {pairs: [] for pairs in (1, 8)}
    for pairs in errors:
        for seed in range(4):
            rates, gradient = rates_and_gradient(pairs, seed)
            th.testing.assert_close(rates, reference_rates)  # the rates' values do not depend on the draws
            errors[pairs].append((gradient - reference).norm().item())
    assert np.mean(errors[8]) < 0.6 * np.mean(errors[1])  # about 1 / sqrt(8) = 0.35 expected


@pytest.mark.parametrize("pairs", [0, 2.5, True])
def test_centring_pairs_must_be_a_positive_integer(tiny_kwargs, pairs):
    with pytest.raises(ValueError, match="centring_pairs must be an integer >= 1"):
        CTDDPG("MlpPolicy", lq_env(), centred_test_function=True, centring_pairs=pairs, **tiny_kwargs)


def test_centring_pairs_need_the_centred_test_function(tiny_kwargs):
    with pytest.raises(ValueError, match="needs centred_test_function=True"):
        CTDDPG("MlpPolicy", lq_env(), centring_pairs=4, **tiny_kwargs)


def test_centred_test_function_needs_a_noise_law(tiny_kwargs):
    with pytest.raises(ValueError, match="centred_test_function"):
        CTDDPG("MlpPolicy", lq_env(), centred_test_function=True, action_noise=None, **tiny_kwargs)
