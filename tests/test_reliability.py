"""Numerical faults, bad input, checkpoints and interrupted training."""

import os
import signal
import subprocess
import sys
import time

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.callbacks import CheckpointCallback
from stable_baselines3.common.env_util import make_vec_env

from sb3_ct import CTDDPG, CTSPG, DAU
from sb3_ct.envs import LQVecEnv
from sb3_ct.envs.lq import MODEL_AGNOSTIC


class BrokenEnv(gym.Env):
    """Returns a NaN reward (or observation) after a few steps."""

    observation_space = spaces.Box(-10, 10, (2,), dtype=np.float32)
    action_space = spaces.Box(-1, 1, (1,), dtype=np.float32)
    dt = 0.1

    def __init__(self, broken="reward"):
        self.broken, self.steps = broken, 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(2, dtype=np.float32), {}

    def step(self, action):
        self.steps += 1
        obs = np.zeros(2, dtype=np.float32)
        reward = 0.0
        if self.steps > 20:
            if self.broken == "reward":
                reward = float("nan")
            else:
                obs[0] = np.inf
        return obs, reward, False, self.steps % 30 == 0, {}


gym.register("BrokenEnv-v0", entry_point=BrokenEnv)


@pytest.mark.parametrize("broken", ["reward", "observation"])
def test_non_finite_env_outputs_are_rejected_with_the_env_name(broken):
    env = make_vec_env("BrokenEnv-v0", n_envs=1, env_kwargs=dict(broken=broken))
    model = CTDDPG("MlpPolicy", env, learning_starts=5, batch_size=8, policy_kwargs=dict(net_arch=[8]))
    with pytest.raises(ValueError, match=f"BrokenEnv-v0 returned a non-finite {broken}"):
        model.learn(100)
    # nothing non-finite reached the buffer
    assert np.all(np.isfinite(model.replay_buffer.rewards))
    assert np.all(np.isfinite(model.replay_buffer.observations))


@pytest.mark.parametrize("algorithm", [CTDDPG, CTSPG])
def test_non_finite_loss_stops_training_and_names_it(algorithm):
    env = make_vec_env("sb3_ct/ModelAgnosticLQ-v0", n_envs=1, env_kwargs=dict(h=0.05))
    model = algorithm("MlpPolicy", env, learning_starts=30, batch_size=8, policy_kwargs=dict(net_arch=[8]))
    model.learn(40)
    with th.no_grad():
        model.critic.value.value_net[0].weight.fill_(float("nan"))
    before = [p.clone() for p in model.actor.parameters()]
    with pytest.raises(FloatingPointError, match=r"critic loss .* at gradient step"):
        model.train(gradient_steps=1, batch_size=8)
    for old, new in zip(before, model.actor.parameters(), strict=True):
        th.testing.assert_close(old, new)  # the actor was not touched


def test_window_longer_than_episode_fails_early():
    env = make_vec_env("sb3_ct/ModelAgnosticLQ-v0", n_envs=1, env_kwargs=dict(h=0.1))  # 10 steps
    model = CTDDPG("MlpPolicy", env, window_length=(12, 20), policy_kwargs=dict(net_arch=[8]))
    with pytest.raises(ValueError, match=r"longer than the env's episodes \(10 steps"):
        model.learn(100)
    vec_env = LQVecEnv(num_envs=2, h=0.25, **MODEL_AGNOSTIC)  # 4 steps
    with pytest.raises(ValueError, match="window_length <= 4"):
        CTDDPG("MlpPolicy", vec_env, window_time=2.0, policy_kwargs=dict(net_arch=[8])).learn(10)


def test_checkpoint_callback_with_replay_buffer(tmp_path):
    env = make_vec_env("sb3_ct/ModelAgnosticLQ-v0", n_envs=2, env_kwargs=dict(h=0.05))
    model = DAU("MlpPolicy", env, learning_starts=20, batch_size=16, policy_kwargs=dict(net_arch=[8]))
    checkpoint = CheckpointCallback(save_freq=50, save_path=str(tmp_path), save_replay_buffer=True, name_prefix="dau")
    model.learn(200, callback=checkpoint)
    zips = sorted(tmp_path.glob("dau_*_steps.zip"))
    buffers = sorted(tmp_path.glob("dau_replay_buffer_*_steps.pkl"))
    assert zips and buffers
    loaded = DAU.load(zips[-1], env=env)
    loaded.load_replay_buffer(buffers[-1])
    # SB3 checkpoints on a step before storing its transitions
    assert loaded.replay_buffer.size() == loaded.num_timesteps // 2 - 1
    assert loaded.replay_buffer.n_episode_ends == 2 * ((loaded.num_timesteps // 2 - 1) // 20)
    loaded.learn(100, reset_num_timesteps=False)


def test_ctrl_c_in_the_train_command_leaves_a_usable_model(tmp_path):
    args = ["--algo", "ctddpg", "--env", "sb3_ct/ModelAgnosticLQ-v0", "-n", "1000000", "-f", "logs", "--eval-freq", "-1"]
    args += ["-params", "learning_starts:50", "n_envs:1", "policy_kwargs:dict(net_arch=[8])"]
    process = subprocess.Popen(
        [sys.executable, "-m", "sb3_ct.zoo.train", *args],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
        # as from a terminal: a child inherits an ignored SIGINT (something in a pytest-xdist worker ignores it),
        # and Python then installs no KeyboardInterrupt handler, so Ctrl-C would never reach the train command
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    log = ""
    deadline = time.time() + 120
    while "total_timesteps" not in log and time.time() < deadline:  # training has started
        log += process.stdout.readline()
    process.send_signal(signal.SIGINT)
    try:
        process.communicate(timeout=300)
    except subprocess.TimeoutExpired:  # seen once on a machine with 5 busy processes on 2 cores: show why
        process.kill()
        output, _ = process.communicate()
        pytest.fail(f"the train command did not stop within 300 s of Ctrl-C; its last output:\n{(log + output)[-3000:]}")
    model_path = tmp_path / "logs" / "ctddpg" / "sb3_ct-ModelAgnosticLQ-v0_1" / "sb3_ct-ModelAgnosticLQ-v0.zip"
    assert model_path.is_file()
    model = CTDDPG.load(model_path, buffer_size=1)
    assert 0 < model.num_timesteps < 1_000_000
    action, _ = model.predict(np.zeros(4, dtype=np.float32), deterministic=True)
    assert np.all(np.isfinite(action))
