import numpy as np
import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.noise import OrnsteinUhlenbeckActionNoise

from sb3_ct import CTDDPG, CTSPG, DAU
from sb3_ct.common.noise import OrnsteinUhlenbeckTimeNoise


@pytest.mark.parametrize("algorithm", [CTDDPG, CTSPG])
def test_save_load_identical_predictions(algorithm, tmp_path, tiny_kwargs):
    env = make_vec_env("sb3_ct/ModelAgnosticLQ-v0", n_envs=2, env_kwargs=dict(h=0.05))
    model = algorithm("MlpPolicy", env, window_length=(2, 5), **tiny_kwargs)
    model.learn(300)
    observations = np.stack([env.observation_space.sample() for _ in range(20)])
    expected, _ = model.predict(observations, deterministic=True)
    model.save(tmp_path / "ctddpg")
    model.save_replay_buffer(tmp_path / "buffer")

    loaded = algorithm.load(tmp_path / "ctddpg", env=env)
    actions, _ = loaded.predict(observations, deterministic=True)
    np.testing.assert_array_equal(actions, expected)
    assert loaded.dt == model.dt
    assert tuple(loaded.window_length) == (2, 5)
    assert {loaded.draw_window_length() for _ in range(100)} == {2, 3, 4, 5}
    assert loaded.discount_rate == model.discount_rate
    for key, value in model.policy.state_dict().items():
        th.testing.assert_close(loaded.policy.state_dict()[key], value)

    loaded.load_replay_buffer(tmp_path / "buffer")
    buffer, original = loaded.replay_buffer, model.replay_buffer
    assert buffer.n_episode_ends == original.n_episode_ends
    np.testing.assert_array_equal(buffer.terminal_rewards, original.terminal_rewards)
    np.random.seed(3)
    windows = buffer.sample_windows(16, 4)
    np.random.seed(3)
    reference = original.sample_windows(16, 4)
    for got, want in zip(windows, reference, strict=False):
        th.testing.assert_close(got, want)
    # training continues from the loaded state
    loaded.learn(100, reset_num_timesteps=False)
    assert loaded.num_timesteps >= model.num_timesteps + 100


@pytest.mark.parametrize("algorithm", [CTDDPG, DAU, CTSPG])
def test_load_without_env(algorithm, tmp_path, tiny_kwargs):
    env = make_vec_env("sb3_ct/ModelAgnosticLQ-v0", n_envs=1, env_kwargs=dict(h=0.05))
    model = algorithm("MlpPolicy", env, **tiny_kwargs)
    model.learn(100)
    model.save(tmp_path / "model.zip")
    loaded = algorithm.load(tmp_path / "model.zip")
    obs = env.observation_space.sample()
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])


def test_dau_options_survive_save_load(tmp_path, tiny_kwargs):
    env = make_vec_env("sb3_ct/ModelAgnosticLQ-v0", n_envs=4, env_kwargs=dict(h=0.05))
    model = DAU("MlpPolicy", env, action_noise=OrnsteinUhlenbeckTimeNoise(), **tiny_kwargs)
    model.learn(200)
    model.save(tmp_path / "dau")
    loaded = DAU.load(tmp_path / "dau", env=env)
    assert isinstance(loaded.action_noise.base_noise, OrnsteinUhlenbeckActionNoise)
    assert loaded.draw_window_length() == 1
    loaded.learn(100, reset_num_timesteps=False)


def pendulum(h: float, n_envs: int = 1):
    return make_vec_env("sb3_ct/Pendulum-v1", n_envs=n_envs, env_kwargs=dict(h=h))


@pytest.mark.parametrize("algorithm", [CTDDPG, DAU, CTSPG])
def test_step_size_follows_the_env_on_load_and_set_env(algorithm, tmp_path, tiny_kwargs):
    window = {} if algorithm is DAU else dict(window_time=0.2)  # DAU learns from one-step windows
    model = algorithm("MlpPolicy", pendulum(0.05), train_time=0.1, **window, **tiny_kwargs)
    window_lengths = (lambda h: 1) if algorithm is DAU else (lambda h: round(0.2 / h))
    assert model.draw_window_length() == window_lengths(0.05)
    assert model.train_freq.frequency == 2
    model.save(tmp_path / "model")

    loaded = algorithm.load(tmp_path / "model", env=pendulum(0.01))
    assert loaded.dt == 0.01
    assert loaded.gamma == pytest.approx(np.exp(-loaded.discount_rate * 0.01))
    assert loaded.draw_window_length() == window_lengths(0.01)
    assert loaded.train_freq.frequency == 10  # train_time = 0.1 s at h = 0.01
    loaded.learn(60)
    assert loaded.get_env().dt == 0.01  # the integral returns are recorded with the new h

    model.set_env(pendulum(0.02))
    assert (model.dt, model.draw_window_length()) == (0.02, window_lengths(0.02))
    assert model.train_freq.frequency == 5
    assert model.gamma == pytest.approx(np.exp(-model.discount_rate * 0.02))
    model.learn(60)
    # the buffer now holds transitions of h = 0.02: another h would mix two step sizes in one window
    with pytest.raises(ValueError, match=r"replay_buffer.reset"):
        model.set_env(pendulum(0.05))
    model.replay_buffer.reset()
    model.set_env(pendulum(0.05))
    assert model.dt == 0.05


def test_explicit_dt_that_disagrees_with_the_env_warns_and_stays(tmp_path, tiny_kwargs):
    with pytest.warns(UserWarning, match=r"dt=0.01.*dt=0.05"):
        model = CTDDPG("MlpPolicy", pendulum(0.05), dt=0.01, **tiny_kwargs)
    assert model.dt == 0.01
    model.save(tmp_path / "model")
    with pytest.warns(UserWarning, match=r"keeps its explicit dt=0.01"):
        loaded = CTDDPG.load(tmp_path / "model", env=pendulum(0.05))
    assert loaded.dt == 0.01


def test_overrides_at_load_take_effect(tmp_path, tiny_kwargs):
    CTDDPG("MlpPolicy", pendulum(0.05), window_length=(2, 10), **tiny_kwargs).save(tmp_path / "model")
    loaded = CTDDPG.load(tmp_path / "model", env=pendulum(0.05), window_length=3)
    assert {loaded.draw_window_length() for _ in range(50)} == {3}


def test_linear_quadratic_policy_models_load(tmp_path):
    from sb3_ct.ctddpg.lq_policies import LinearQuadraticPolicy

    env = make_vec_env("sb3_ct/ModelAwareLQ-v0", n_envs=2)
    model = CTDDPG("LinearQuadraticPolicy", env, learning_starts=20, batch_size=16, seed=0)
    model.learn(100)
    observations = np.stack([env.observation_space.sample() for _ in range(10)])
    expected, _ = model.predict(observations, deterministic=True)
    model.save(tmp_path / "model")
    loaded = CTDDPG.load(tmp_path / "model", env=env)
    np.testing.assert_array_equal(loaded.predict(observations, deterministic=True)[0], expected)
    model.policy.save(tmp_path / "policy")
    policy = LinearQuadraticPolicy.load(tmp_path / "policy")
    np.testing.assert_array_equal(policy.predict(observations, deterministic=True)[0], expected)


def test_loading_another_algorithms_model_names_both(tmp_path, tiny_kwargs):
    from stable_baselines3 import DDPG

    DAU("MlpPolicy", pendulum(0.05), **tiny_kwargs).save(tmp_path / "dau")
    with pytest.raises(ValueError, match="saved by DAU, not by CTSPG"):
        CTSPG.load(tmp_path / "dau")
    with pytest.raises(ValueError, match="saved by DAU, not by CTDDPG"):
        CTDDPG.load(tmp_path / "dau.zip", env=pendulum(0.05))
    DDPG("MlpPolicy", pendulum(0.05), learning_starts=10, policy_kwargs=dict(net_arch=[8])).save(tmp_path / "ddpg")
    with pytest.raises(ValueError, match=r"saved by SB3's TD3 or DDPG .*not by CTDDPG"):
        CTDDPG.load(tmp_path / "ddpg")
    assert isinstance(DAU.load(tmp_path / "dau"), DAU)
