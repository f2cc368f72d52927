import numpy as np
import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env

from sb3_ct import CTDDPG, CTSPG, DAU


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
    model = DAU("MlpPolicy", env, lr_scaling="dt", action_noise="ou", **tiny_kwargs)
    model.learn(200)
    model.save(tmp_path / "dau")
    loaded = DAU.load(tmp_path / "dau", env=env)
    assert loaded.lr_scaling == "dt"
    assert loaded.lr_schedule(1.0) == pytest.approx(3e-4 * 0.05)
    assert loaded.draw_window_length() == 1
    loaded.learn(100, reset_num_timesteps=False)
    assert loaded.actor.optimizer.param_groups[0]["lr"] == pytest.approx(3e-4 * 0.05)
