"""The same seed on CPU gives identical actions and losses (as sb3-contrib's test_deterministic.py)."""

import numpy as np
import pytest
from stable_baselines3.common.env_util import make_vec_env

from sb3_ct import CTDDPG, CTSPG, DAU


@pytest.mark.parametrize("algorithm", [CTDDPG, DAU, CTSPG])
def test_same_seed_same_run(algorithm):
    runs = []
    for _ in range(2):
        env = make_vec_env("sb3_ct/ModelAgnosticLQ-v0", n_envs=2, seed=3, env_kwargs=dict(h=0.05))
        model = algorithm(
            "MlpPolicy", env, seed=3, learning_starts=40, batch_size=32, policy_kwargs=dict(net_arch=[16]), device="cpu"
        )
        model.learn(300)
        obs = np.stack([env.observation_space.sample() for _ in range(5)]) * 0 + 0.5
        actions, _ = model.predict(obs, deterministic=True)
        losses = {key: value for key, value in model.logger.name_to_value.items() if key.startswith("train/")}
        params = np.concatenate([p.detach().numpy().ravel() for p in model.policy.parameters()])
        runs.append((actions, losses, params, model.replay_buffer.actions.copy()))
    (actions_a, losses_a, params_a, buffer_a), (actions_b, losses_b, params_b, buffer_b) = runs
    np.testing.assert_array_equal(actions_a, actions_b)
    assert losses_a == losses_b and losses_a
    np.testing.assert_array_equal(params_a, params_b)
    np.testing.assert_array_equal(buffer_a, buffer_b)
