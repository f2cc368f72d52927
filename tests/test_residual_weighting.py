"""sb3_ct.experimental's residual weighting: inverse-variance weights of the martingale residuals, with a learned variance."""

import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.torch_layers import FlattenExtractor

from sb3_ct import CTDDPG
from sb3_ct.experimental import (
    ResidualVarianceNetwork,
    ResidualWeightedCTDDPG,
    ResidualWeightedDAU,
    inverse_variance_weights,
    residual_variance_loss,
)


def test_weights_are_inverse_variances_with_a_floor_and_mean_one():
    variances = th.tensor([1.0, 2.0, 4.0, 4.0, 8.0])
    weights = inverse_variance_weights(th.log(variances), variance_floor=0.1)
    th.testing.assert_close(weights.mean(), th.tensor(1.0))
    # the floor is 0.1 of the median variance, 4
    expected = 1.0 / (variances + 0.4)
    th.testing.assert_close(weights, expected / expected.mean())
    # a window of no noise weighs 1 + 1 / floor times the median window, not the whole batch
    quiet = inverse_variance_weights(th.log(th.tensor([1e-9, 1.0, 1.0, 1.0, 1.0])), variance_floor=0.1)
    th.testing.assert_close(quiet[0] / quiet[1], th.tensor(11.0), rtol=1e-6, atol=0.0)
    # any scale of the variances: no overflow at log-variances of -100
    th.testing.assert_close(inverse_variance_weights(th.log(variances) - 100.0, 0.1), weights)


def test_the_variance_network_learns_the_residuals_relative_variance():
    # residuals with std 1 where the action is negative and 3 where it is positive: a variance ratio of 9
    th.manual_seed(0)
    observation_space = spaces.Box(-1.0, 1.0, (2,))
    action_space = spaces.Box(-1.0, 1.0, (1,))
    network = ResidualVarianceNetwork(
        observation_space, action_space, [32], FlattenExtractor(observation_space), features_dim=2
    )
    optimizer = th.optim.Adam(network.parameters(), lr=1e-2)
    for _ in range(800):
        obs, actions = th.rand(256, 2) * 2 - 1, th.rand(256, 1) * 2 - 1
        residuals = th.where(actions[:, 0] > 0, 3.0, 1.0) * th.randn(256) * 1e-3  # the size of h-scaled residuals
        loss = residual_variance_loss(network(obs, actions), residuals)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    obs = th.zeros(2, 2)
    with th.no_grad():
        log_variance = network(obs, th.tensor([[0.5], [-0.5]]))
    assert th.exp(log_variance[0] - log_variance[1]).item() == pytest.approx(9.0, rel=0.25)


def test_residual_weighting_trains_logs_and_survives_save_load(tmp_path, tiny_kwargs):
    env = make_vec_env("sb3_ct/ModelAgnosticLQ-v0", n_envs=2, env_kwargs=dict(h=0.05))
    model = ResidualWeightedCTDDPG("MlpPolicy", env, window_length=(2, 5), residual_variance_floor=0.2, **tiny_kwargs)
    assert model.residual_variance is not None
    before = [parameter.detach().clone() for parameter in model.residual_variance.parameters()]
    model.learn(300)
    after = list(model.residual_variance.parameters())
    assert any(not th.equal(b, a) for b, a in zip(before, after, strict=True))  # the variance is fitted
    ess = model.logger.name_to_value["train/residual_weight_ess"]
    assert 0.0 < ess <= 1.0
    model.save(tmp_path / "weighted")
    loaded = ResidualWeightedCTDDPG.load(tmp_path / "weighted", env=env)
    assert loaded.residual_variance_floor == 0.2
    for key, value in model.policy.state_dict().items():
        th.testing.assert_close(loaded.policy.state_dict()[key], value)
    saved_state = model.residual_variance.optimizer.state_dict()["state"]
    loaded_state = loaded.residual_variance.optimizer.state_dict()["state"]
    assert saved_state.keys() == loaded_state.keys()
    th.testing.assert_close(loaded_state[0]["exp_avg"], saved_state[0]["exp_avg"])
    loaded.learn(100, reset_num_timesteps=False)


def test_without_weighting_there_is_no_variance_network(tiny_kwargs):
    env = make_vec_env("sb3_ct/ModelAgnosticLQ-v0", n_envs=1, env_kwargs=dict(h=0.05))
    assert not hasattr(CTDDPG("MlpPolicy", env, **tiny_kwargs), "residual_variance")
    assert ResidualWeightedDAU("MlpPolicy", env, **tiny_kwargs).residual_variance is not None


def test_bad_residual_weighting_settings_say_what_to_do(tiny_kwargs):
    env = make_vec_env("sb3_ct/ModelAgnosticLQ-v0", n_envs=1, env_kwargs=dict(h=0.05))
    with pytest.raises(ValueError, match="use 'window_start'"):
        ResidualWeightedCTDDPG("MlpPolicy", env, advantage_gradient="first_step", **tiny_kwargs)
    with pytest.raises(ValueError, match="residual_variance_floor must be a number > 0"):
        ResidualWeightedCTDDPG("MlpPolicy", env, residual_variance_floor=0.0, **tiny_kwargs)


def test_the_weighted_martingale_loss_weights_each_windows_squared_residual(tiny_kwargs):
    # the one extension point of the train step: _critic_losses, the paper's equal weights in CT-DDPG
    env = make_vec_env("sb3_ct/ModelAgnosticLQ-v0", n_envs=1, env_kwargs=dict(h=0.05))
    plain, weighted = (cls("MlpPolicy", env, window_length=2, **tiny_kwargs) for cls in (CTDDPG, ResidualWeightedCTDDPG))
    for model in (plain, weighted):
        model.learn(80)
    windows = plain.replay_buffer.sample_windows(8, 2)
    states = windows.observations[:, 0]
    target = th.randn(8)
    martingale, terminal = plain._critic_losses(windows, target, None, {})
    th.testing.assert_close(martingale, ((plain.critic.value(states) - target) ** 2).mean())
    assert terminal.item() == 0.0
    with th.no_grad():
        log_variances = weighted.residual_variance(states, windows.actions[:, 0])
    before = [parameter.detach().clone() for parameter in weighted.residual_variance.parameters()]
    logs: dict = {}
    martingale, _ = weighted._critic_losses(windows, target, None, logs)
    weights = inverse_variance_weights(log_variances, weighted.residual_variance_floor)
    th.testing.assert_close(martingale, (weights * (weighted.critic.value(states) - target) ** 2).mean())
    assert martingale.requires_grad and set(logs) == {"residual_weight_ess", "residual_variance_loss"}
    after = list(weighted.residual_variance.parameters())
    assert any(not th.equal(b, a) for b, a in zip(before, after, strict=True))  # one step of the variance's fit
