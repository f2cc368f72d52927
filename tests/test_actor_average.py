"""The moving average of the actor's weights (``actor_average_rate``) that deterministic predictions use."""

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env

from sb3_ct import CTDDPG, DAU


def lq_env(n_envs: int = 2):
    return make_vec_env("sb3_ct/ModelAgnosticLQ-v0", n_envs=n_envs, seed=0, env_kwargs=dict(h=0.05))


def vector(module: th.nn.Module) -> th.Tensor:
    return th.nn.utils.parameters_to_vector(module.parameters()).detach().clone()


def trained(tiny_kwargs, n_steps: int = 300, **kwargs) -> CTDDPG:
    model = CTDDPG("MlpPolicy", lq_env(), critic_warmup_steps=0, **kwargs, **tiny_kwargs)
    model.learn(n_steps)
    return model


def test_the_average_is_kept_beside_training_without_changing_it(tiny_kwargs):
    # each model built and trained in turn: SB3 seeds the global generators when it builds a model
    plain = CTDDPG("MlpPolicy", lq_env(), critic_warmup_steps=0, **tiny_kwargs)
    initial = {name: vector(getattr(plain, name)) for name in ("actor", "critic", "value_target")}
    plain.learn(300)
    averaged = CTDDPG("MlpPolicy", lq_env(), critic_warmup_steps=0, actor_average_rate=0.05, **tiny_kwargs)
    assert plain.policy.actor_average is None
    assert averaged.policy.actor_average is not None
    # it starts as the actor, and building it draws nothing that would change the other networks' initialisation
    th.testing.assert_close(vector(averaged.policy.actor_average), vector(averaged.actor), rtol=0, atol=0)
    for name, start in initial.items():
        th.testing.assert_close(vector(getattr(averaged, name)), start, rtol=0, atol=0)
    averaged.learn(300)
    th.testing.assert_close(vector(averaged.actor), vector(plain.actor), rtol=0, atol=0)
    th.testing.assert_close(vector(averaged.critic), vector(plain.critic), rtol=0, atol=0)
    assert not th.equal(vector(averaged.policy.actor_average), vector(averaged.actor))


@pytest.mark.parametrize("gradient_steps", [1, 3])
def test_a_train_call_folds_in_its_gradient_steps_as_polyak_steps(tiny_kwargs, gradient_steps):
    rate = 0.05
    model = trained(tiny_kwargs, actor_average_rate=rate)
    average_before = vector(model.policy.actor_average)
    model.train(gradient_steps=gradient_steps, batch_size=32)
    live = vector(model.actor)
    weight = 1 - (1 - rate) ** gradient_steps  # k steps of rate r toward the iterate at the end of the call
    th.testing.assert_close(vector(model.policy.actor_average), average_before + weight * (live - average_before))


def test_deterministic_predictions_use_the_average_and_rollouts_the_live_actor(tiny_kwargs):
    model = trained(tiny_kwargs, actor_average_rate=0.05)
    observations = np.stack([model.observation_space.sample() for _ in range(16)])
    with th.no_grad():
        obs = th.as_tensor(observations)
        from_average = model.policy.actor_average(obs).numpy()  # tanh outputs, in [-1, 1]
        from_live = model.actor(obs).numpy()
    deterministic, _ = model.predict(observations, deterministic=True)
    exploring, _ = model.predict(observations, deterministic=False)  # what SB3's rollouts ask for, noise added after
    np.testing.assert_allclose(model.policy.scale_action(deterministic), from_average, rtol=1e-6)
    np.testing.assert_allclose(model.policy.scale_action(exploring), from_live, rtol=1e-6)
    assert not np.allclose(from_average, from_live)


def test_without_a_rate_predictions_are_the_live_actors(tiny_kwargs):
    model = trained(tiny_kwargs)
    observations = np.stack([model.observation_space.sample() for _ in range(8)])
    np.testing.assert_array_equal(
        model.predict(observations, deterministic=True)[0], model.predict(observations, deterministic=False)[0]
    )


@pytest.mark.parametrize("algorithm", [CTDDPG, DAU])
def test_the_average_saves_loads_and_trains_on(algorithm, tiny_kwargs, tmp_path):
    model = algorithm("MlpPolicy", lq_env(), critic_warmup_steps=0, actor_average_rate=0.05, **tiny_kwargs)
    model.learn(300)
    model.save(tmp_path / "model")
    loaded = algorithm.load(tmp_path / "model", env=lq_env())
    assert loaded.actor_average_rate == 0.05
    observations = np.stack([model.observation_space.sample() for _ in range(8)])
    np.testing.assert_array_equal(
        loaded.predict(observations, deterministic=True)[0], model.predict(observations, deterministic=True)[0]
    )
    average = vector(loaded.policy.actor_average)
    loaded.learn(100, reset_num_timesteps=False)
    assert not th.equal(vector(loaded.policy.actor_average), average)


@pytest.mark.parametrize("rate", [0, -0.1, 1.5, "1e-4"])
def test_actor_average_rate_must_be_in_the_unit_interval(tiny_kwargs, rate):
    with pytest.raises(ValueError, match="actor_average_rate"):
        CTDDPG("MlpPolicy", lq_env(1), actor_average_rate=rate, **tiny_kwargs)
