"""Gaussian exploration noise drawn for all envs in one call: the same numbers as SB3's per-env loop."""

import numpy as np
import pytest
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise, VectorizedActionNoise

import sb3_ct.common.off_policy as off_policy
from sb3_ct import CTDDPG
from sb3_ct.common.noise import (
    GaussianActionNoise,
    VectorizedNormalActionNoise,
    WhiteActionNoise,
    make_action_noise,
    vectorize_action_noise,
)


def test_draws_the_numbers_of_sb3s_vectorized_noise():
    base = NormalActionNoise(np.array([0.0, 1.0]), np.array([0.1, 0.5]))
    np.random.seed(7)
    expected = [VectorizedActionNoise(base, 4)() for _ in range(50)]
    np.random.seed(7)
    noise = VectorizedNormalActionNoise(base, 4)
    draws = [noise() for _ in range(50)]
    assert draws[0].shape == (4, 2)
    np.testing.assert_array_equal(np.array(draws), np.array(expected))
    noise.reset([1, 3])  # SB3 resets the noise of each env whose episode ended
    noise.reset()


def test_only_gaussian_noise_for_several_envs_is_replaced():
    gaussian = NormalActionNoise(np.zeros(1), np.ones(1))
    ou = OrnsteinUhlenbeckActionNoise(np.zeros(1), np.ones(1))
    assert isinstance(vectorize_action_noise(gaussian, 3), VectorizedNormalActionNoise)
    assert vectorize_action_noise(gaussian, 1) is gaussian
    assert vectorize_action_noise(ou, 3) is ou and vectorize_action_noise(None, 3) is None
    with pytest.raises(TypeError, match="VectorizedActionNoise"):
        VectorizedNormalActionNoise(ou, 3)
    # a model given an env with another number of envs gets noise of the new shape
    vectorized = vectorize_action_noise(gaussian, 3)
    assert vectorize_action_noise(vectorized, 3) is vectorized
    assert vectorize_action_noise(vectorized, 2)().shape == (2, 1)
    assert vectorize_action_noise(vectorized, 1) is gaussian


def _collected_actions(monkeypatch, replace: bool) -> np.ndarray:
    if not replace:
        monkeypatch.setattr(off_policy, "vectorize_action_noise", lambda noise, n_envs: noise)
    env = make_vec_env("sb3_ct/Pendulum-v1", n_envs=3, env_kwargs=dict(h=0.01), seed=0)
    model = CTDDPG("MlpPolicy", env, learning_starts=30, batch_size=16, policy_kwargs=dict(net_arch=[8]), seed=0)
    model.learn(150)
    assert isinstance(model.action_noise, VectorizedNormalActionNoise) == replace
    return model.replay_buffer.actions[: model.replay_buffer.pos].copy()


def test_training_run_is_the_same_as_with_sb3s_noise_wrapper(monkeypatch):
    fast = _collected_actions(monkeypatch, replace=True)
    with monkeypatch.context() as patched:
        reference = _collected_actions(patched, replace=False)
    np.testing.assert_array_equal(fast, reference)


def test_entry_noise_types_build_the_package_noises():
    normal = make_action_noise("normal", 0.2)  # size-free: the algorithm sizes it
    assert isinstance(normal, GaussianActionNoise) and normal.action_dim is None
    white = make_action_noise(" white ", 0.05, action_dim=2).bound(2, 0.0025)
    assert isinstance(white, WhiteActionNoise) and np.allclose(white._sigma, [1.0, 1.0])
    assert isinstance(make_action_noise("ornstein-uhlenbeck", 0.1, action_dim=3), OrnsteinUhlenbeckActionNoise)
    with pytest.raises(ValueError, match="Unknown noise_type 'brown'"):
        make_action_noise("brown", 0.1, action_dim=1)
