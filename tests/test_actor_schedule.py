"""The actor's schedule (the critic warm-up) and its saturation diagnostics."""

import pandas as pd
import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure

from sb3_ct import CTDDPG, CTSPG, DAU
from sb3_ct.common.noise import GaussianActionNoise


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


@pytest.mark.parametrize(
    "kwargs,message",
    [
        (dict(critic_warmup_steps=-1), "critic_warmup_steps"),
        (dict(critic_warmup_steps=2.5), "critic_warmup_steps"),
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


def test_frozen_gives_back_each_parameters_own_requires_grad():
    from torch import nn

    from sb3_ct.common.policies import frozen

    module = nn.Sequential(nn.Linear(2, 2), nn.Linear(2, 1))
    module[0].requires_grad_(False)  # the user froze the first layer
    with frozen(module):
        assert not any(parameter.requires_grad for parameter in module.parameters())
    assert [parameter.requires_grad for parameter in module.parameters()] == [False, False, True, True]


def centred_model_and_batch(tiny_kwargs, n_rows: int, seed: int):
    """A briefly trained CT-DDPG with the centred test function (noise std 0.5), and ``n_rows`` of its buffer's
    states with the policy's actions ``mu`` and actions drawn from the current policy's behaviour law."""
    model = CTDDPG(
        "MlpPolicy",
        lq_env(),
        centred_test_function=True,
        action_noise=GaussianActionNoise(0.5),
        critic_warmup_steps=0,
        **tiny_kwargs,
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


def test_centred_test_function_needs_a_noise_law(tiny_kwargs):
    with pytest.raises(ValueError, match="centred_test_function"):
        CTDDPG("MlpPolicy", lq_env(), centred_test_function=True, action_noise=None, **tiny_kwargs)
