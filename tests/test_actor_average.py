"""The moving average of the actor's weights (``actor_averaging_rate``): its update, who acts with it, save/load."""

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env

from sb3_ct import CTDDPG, DAU
from sb3_ct.ctddpg.lq_policies import LinearQuadraticPolicy


def lq_env(n_envs: int = 2, **env_kwargs):
    return make_vec_env("sb3_ct/ModelAgnosticLQ-v0", n_envs=n_envs, seed=0, env_kwargs=dict(h=0.05, **env_kwargs))


def weights(module: th.nn.Module) -> th.Tensor:
    return th.nn.utils.parameters_to_vector(module.parameters()).detach().clone()


@pytest.mark.parametrize("algorithm", [CTDDPG, DAU])
def test_average_follows_each_gradient_step_at_its_rate(algorithm, tiny_kwargs):
    rate = 0.25
    model = algorithm("MlpPolicy", lq_env(), actor_averaging_rate=rate, critic_warmup_steps=0, **tiny_kwargs)
    assert model.actor_average is model.policy.actor_average
    th.testing.assert_close(weights(model.actor_average), weights(model.actor))  # it starts as the actor
    model.learn(100)  # collects the buffer, then gradient steps
    for _ in range(3):
        average_before = weights(model.actor_average)
        model.train(gradient_steps=1, batch_size=16)
        expected = (1 - rate) * average_before + rate * weights(model.actor)
        th.testing.assert_close(weights(model.actor_average), expected)
    assert not th.allclose(weights(model.actor_average), weights(model.actor))
    assert not model.actor_average.training and not any(p.requires_grad for p in model.actor_average.parameters())


def test_deterministic_predictions_use_the_average_and_exploration_the_actor(tiny_kwargs):
    model = CTDDPG("MlpPolicy", lq_env(), actor_averaging_rate=0.01, critic_warmup_steps=0, **tiny_kwargs)
    model.learn(300)
    obs = lq_env(3).reset()
    obs_tensor = th.as_tensor(obs, dtype=th.float32)
    with th.no_grad():  # predict() returns actions in the env's units
        from_average = model.policy.unscale_action(model.actor_average(obs_tensor).numpy())
        from_actor = model.policy.unscale_action(model.actor(obs_tensor).numpy())
    assert not np.allclose(from_average, from_actor)
    np.testing.assert_allclose(model.predict(obs, deterministic=True)[0], from_average, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(model.predict(obs, deterministic=False)[0], from_actor, rtol=1e-5, atol=1e-6)


def test_without_a_rate_there_is_no_average(tiny_kwargs):
    model = CTDDPG("MlpPolicy", lq_env(), **tiny_kwargs)
    assert model.actor_average is None
    assert not any(key.startswith("actor_average") for key in model.policy.state_dict())


def test_average_survives_save_load(tmp_path, tiny_kwargs):
    model = CTDDPG("MlpPolicy", lq_env(), actor_averaging_rate=0.05, critic_warmup_steps=0, **tiny_kwargs)
    model.learn(300)
    model.save(tmp_path / "model.zip")
    loaded = CTDDPG.load(tmp_path / "model.zip", env=lq_env())
    assert loaded.actor_averaging_rate == 0.05
    assert loaded.actor_average is not None
    th.testing.assert_close(weights(loaded.actor_average), weights(model.actor_average))
    th.testing.assert_close(weights(loaded.actor), weights(model.actor))
    obs = lq_env(1).reset()
    np.testing.assert_allclose(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
    loaded.learn(100, reset_num_timesteps=False)  # and it goes on updating
    assert not th.allclose(weights(loaded.actor_average), weights(model.actor_average))


def test_linear_quadratic_policy_averages_its_gain(tiny_kwargs):
    env = lq_env(time_features="fraction")
    model = CTDDPG(
        LinearQuadraticPolicy, env, actor_averaging_rate=0.5, critic_warmup_steps=0, learning_rate=0.05,
        learning_starts=50, batch_size=16, seed=0,
    )  # fmt: skip
    model.learn(150)
    assert model.actor_average is not None
    assert model.actor_average.gain.item() != pytest.approx(model.actor.gain.item())


@pytest.mark.parametrize("rate", [-0.1, 1.5, True, "3e-4"])
def test_bad_rate_says_what_it_is(rate, tiny_kwargs):
    with pytest.raises(ValueError, match="actor_averaging_rate"):
        CTDDPG("MlpPolicy", lq_env(1), actor_averaging_rate=rate, **tiny_kwargs)


def test_average_asked_of_the_policy_alone_points_to_the_rate(tiny_kwargs):
    kwargs = {**tiny_kwargs, "policy_kwargs": dict(net_arch=[16, 16], average_actor=True)}
    with pytest.raises(ValueError, match="actor_averaging_rate"):
        CTDDPG("MlpPolicy", lq_env(1), **kwargs)
