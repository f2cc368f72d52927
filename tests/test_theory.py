"""
Theorems 4.2 and 4.3 with fixed networks on the model-aware LQ problem (loose bounds).

One-step (L = 1) semi-gradient, scaled by 1/h as in eq. (4.4): its variance grows like 1/h, so
h Var stays of order one. Windowed semi-gradient with L h = delta held fixed: its variance stays
bounded as h shrinks.
"""

import numpy as np
import pytest
import torch as th

from sb3_ct import CTDDPG
from sb3_ct.common.callbacks import GradientNoiseRatioCallback, noise_to_signal_ratio, value_gradient_samples
from sb3_ct.ctddpg.lq_policies import LinearQuadraticPolicy
from sb3_ct.envs import LQVecEnv
from sb3_ct.envs.lq import MODEL_AWARE

DELTA = 0.1  # window duration L h


def fixed_model(h: float, window_length: int) -> CTDDPG:
    """A CTDDPG with fixed linear-quadratic networks and a buffer of 64 full episodes of random actions."""
    steps = round(1.0 / h)  # T = 1
    env = LQVecEnv(num_envs=64, h=h, seed=0, **MODEL_AWARE)
    model = CTDDPG(
        LinearQuadraticPolicy,
        env,
        window_length=window_length,
        learning_starts=10**9,  # no training: uniform random actions fill the buffer
        discount_rate=0.0,
        buffer_size=64 * steps,
        policy_kwargs=dict(target=1.0, gain_init=2.0),
        seed=0,
    )
    model.learn(64 * steps)
    with th.no_grad():
        for value in (model.critic.value, model.value_target):
            value.theta.copy_(th.tensor([0.1, -0.2, 0.0]))
        model.critic.advantage.gain.fill_(2.5)
        model.critic.advantage.log_scale.copy_(th.tensor([-3.2, 0.0]))
    return model


def gradient_variance(h: float, window_length: int, scale_by_inverse_h: bool) -> float:
    th.manual_seed(0)
    gradients = value_gradient_samples(fixed_model(h, window_length), 2000, 1, scale_by_inverse_h=scale_by_inverse_h)
    return float(((gradients - gradients.mean(dim=0)) ** 2).sum(dim=1).mean())


def test_one_step_variance_blows_up_and_windowed_variance_stays_bounded():
    coarse, fine = 3e-3, 1e-3
    one_step = {h: gradient_variance(h, 1, scale_by_inverse_h=True) for h in (coarse, fine)}
    windowed = {h: gradient_variance(h, round(DELTA / h), scale_by_inverse_h=False) for h in (coarse, fine)}
    # Theorem 4.2: Var grows like 1/h (here h shrinks 3.3x), h Var stays of order one
    assert one_step[fine] / one_step[coarse] > 2.0
    assert 0.5 < (fine * one_step[fine]) / (coarse * one_step[coarse]) < 2.0
    # Theorem 4.3: with L h fixed the variance does not blow up (seen: ratio 1.1)
    assert windowed[fine] / windowed[coarse] < 1.6


def test_nsr_helpers_and_callback():
    samples = th.tensor([[1.0, 0.0], [3.0, 0.0]])  # mean (2, 0), variance 1
    assert noise_to_signal_ratio(samples) == pytest.approx(0.25)
    env = LQVecEnv(num_envs=4, h=0.05, seed=0, **MODEL_AWARE)
    model = CTDDPG("MlpPolicy", env, learning_starts=40, batch_size=16, policy_kwargs=dict(net_arch=[8]))
    callback = GradientNoiseRatioCallback(log_freq=20, n_batches=4)
    model.learn(400, callback=callback)
    assert callback.history and all(np.isfinite(nsr) and nsr > 0 for _, nsr, _ in callback.history)
    timesteps = [step for step, _, _ in callback.history]
    assert timesteps == sorted(timesteps) and timesteps[0] > model.learning_starts
    assert callback.moving_average == pytest.approx(callback.history[-1][2])
