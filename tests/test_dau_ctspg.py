"""DAU's one-step target and CT-SPG's consistency penalty against their formulas."""

import math

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

from sb3_ct import CTSPG, DAU
from sb3_ct.common.noise import GaussianActionNoise, OrnsteinUhlenbeckTimeNoise, WhiteActionNoise


def filled(model, steps=300):
    model.learn(steps)
    return model


def test_dau_target_is_the_one_step_formula(tiny_kwargs):
    h, beta = 0.05, 0.8
    env = make_vec_env("sb3_ct/ModelAgnosticLQ-v0", n_envs=2, env_kwargs=dict(h=h, beta=beta))
    model = filled(DAU("MlpPolicy", env, **tiny_kwargs))
    assert model.draw_window_length() == 1
    windows = model.replay_buffer.sample_windows(256, model.draw_window_length())
    assert windows.terminated.sum() == 0 and windows.truncated.sum() > 0  # LQ episodes end at T
    states, actions = windows.observations[:, 0], windows.actions[:, 0]
    with th.no_grad():
        mu = model.actor(states)
        target = model.martingale_target(windows, mu)
        advantage = model.critic.advantage_rate(states, actions) - model.critic.advantage_rate(states, mu)
        expected = (windows.rewards[:, 0] - advantage) * h + math.exp(-beta * h) * model.value_target(
            windows.next_observations
        )
    th.testing.assert_close(target, expected, rtol=1e-5, atol=1e-6)


def test_dau_exploration_options(tiny_kwargs):
    env = make_vec_env("sb3_ct/ModelAgnosticLQ-v0", n_envs=1, env_kwargs=dict(h=0.01))
    default = DAU("MlpPolicy", env, **tiny_kwargs).action_noise
    assert isinstance(default, NormalActionNoise) and np.allclose(default._sigma, 0.1) and default._sigma.shape == (1,)
    noise = DAU("MlpPolicy", env, action_noise=OrnsteinUhlenbeckTimeNoise(), **tiny_kwargs).action_noise
    assert isinstance(noise, OrnsteinUhlenbeckActionNoise)
    assert noise._dt == 0.01 and noise._theta == 7.5 and noise._sigma.shape == (1,)


class UnsquashedGaussianActor(th.nn.Module):
    """pi(a | x) = N(m(x), gamma e^{psi1}), sampled with its exact log-density."""

    def __init__(self, temperature, psi1):
        super().__init__()
        self.temperature, self.psi1 = temperature, psi1

    def action_log_prob(self, obs):
        mean = -2.5 * (obs[:, :1] - 1.0)
        std = math.sqrt(self.temperature * math.exp(self.psi1))
        distribution = th.distributions.Normal(mean, std)
        actions = distribution.sample()
        return actions, distribution.log_prob(actions).sum(dim=1)


class QuadraticQ(th.nn.Module):
    """q = -1/2 e^{-psi1} (a - m(x))^2 - gamma/2 [log(2 pi gamma) + psi1] (docs/ctspg.md)."""

    def __init__(self, temperature, psi1):
        super().__init__()
        self.temperature, self.psi1 = temperature, psi1

    def advantage_rate(self, obs, actions):
        mean = -2.5 * (obs[:, :1] - 1.0)
        quadratic = -0.5 * math.exp(-self.psi1) * ((actions - mean) ** 2).sum(dim=1)
        return quadratic - 0.5 * self.temperature * (math.log(2 * math.pi * self.temperature) + self.psi1)


@pytest.mark.parametrize("psi1", [-1.0, 0.3])
def test_consistency_penalty_vanishes_for_the_exact_quadratic_form(psi1, tiny_kwargs):
    temperature = 0.1
    env = make_vec_env("sb3_ct/ModelAwareLQ-v0", n_envs=1)
    model = CTSPG("MlpPolicy", env, temperature=temperature, **tiny_kwargs)
    model.actor = UnsquashedGaussianActor(temperature, psi1)
    model.critic = QuadraticQ(temperature, psi1)
    states = th.tensor(np.random.default_rng(0).uniform(-1, 2, size=(64, 4)), dtype=th.float32)
    assert model.consistency_penalty(states).item() < 1e-8
    # a q whose scale does not match the policy's variance violates the condition
    # (E[q - gamma log pi] = gamma/2 (1 - e^{-2} - 2) with psi1 off by 2: a penalty of about 3e-3)
    model.critic = QuadraticQ(temperature, psi1 + 2.0)
    assert model.consistency_penalty(states).item() > 1e-3


def test_ctspg_rejects_bad_input(tiny_kwargs):
    env = make_vec_env("sb3_ct/ModelAwareLQ-v0", n_envs=1)
    with pytest.raises(ValueError, match="temperature"):
        CTSPG("MlpPolicy", env, temperature=0.0, **tiny_kwargs)
    with pytest.raises(ValueError, match="n_action_samples"):
        CTSPG("MlpPolicy", env, n_action_samples=0, **tiny_kwargs)


def test_ctddpg_ou_exploration_is_in_physical_time(tiny_kwargs):
    from sb3_ct import CTDDPG

    env = make_vec_env("sb3_ct/Pendulum-v1", n_envs=2, env_kwargs=dict(h=0.002))
    spec = OrnsteinUhlenbeckTimeNoise(sigma=0.1 * math.sqrt(2 * 7.5))
    model = CTDDPG("MlpPolicy", env, action_noise=spec, **tiny_kwargs)
    assert isinstance(model.action_noise, OrnsteinUhlenbeckActionNoise) and model.action_noise._dt == 0.002
    assert spec.dt is None and spec.action_dim is None  # the algorithm uses a bound copy
    # the stationary std of the Euler-stepped process is sigma / sqrt(2 theta - theta^2 h), here 0.1 within 1%
    draws = np.array([model.action_noise() for _ in range(200_000)])[20_000:]
    assert draws.std() == pytest.approx(0.1, rel=0.05)
    # the correlation time 1/theta is in seconds: the autocorrelation at a lag of 0.1 s is exp(-0.75)
    lag = round(0.1 / 0.002)
    assert np.corrcoef(draws[:-lag, 0], draws[lag:, 0])[0, 1] == pytest.approx(math.exp(-0.75), abs=0.05)
    model.learn(200)  # SB3 vectorizes the noise over the 2 envs
    model.replay_buffer.reset()
    model.set_env(make_vec_env("sb3_ct/Pendulum-v1", n_envs=2, env_kwargs=dict(h=0.01)))
    assert model.dt == 0.01 and all(noise._dt == 0.01 for noise in model.action_noise.noises)
    gaussian = CTDDPG("MlpPolicy", env, action_noise=GaussianActionNoise(0.3), **tiny_kwargs).action_noise
    assert isinstance(gaussian, NormalActionNoise) and np.allclose(gaussian._sigma, 0.3)
    with pytest.raises(ValueError, match="an SB3 ActionNoise or None"):
        CTDDPG("MlpPolicy", env, action_noise="ou", **tiny_kwargs)
    with pytest.raises(ValueError, match="sigma and theta must be > 0"):
        OrnsteinUhlenbeckTimeNoise(sigma=-1.0)
    with pytest.raises(RuntimeError, match="no action dimension"):
        OrnsteinUhlenbeckTimeNoise()()


def test_white_noise_exploration_follows_the_step_size(tiny_kwargs, tmp_path):
    from sb3_ct import CTDDPG, DAU

    env = make_vec_env("sb3_ct/Pendulum-v1", n_envs=2, env_kwargs=dict(h=0.01))
    model = CTDDPG("MlpPolicy", env, action_noise=WhiteActionNoise(intensity=0.02), **tiny_kwargs)
    # std intensity / sqrt(h): the integral of the perturbation over a second has std 0.02 at any h
    assert isinstance(model.action_noise, NormalActionNoise) and np.allclose(model.action_noise._sigma, 0.2)
    model.learn(100)  # the noise is vectorized over the 2 envs
    draws = np.array([model.action_noise() for _ in range(20_000)])
    assert draws.shape == (20_000, 2, 1) and draws.std() == pytest.approx(0.2, rel=0.03)
    model.replay_buffer.reset()
    model.set_env(make_vec_env("sb3_ct/Pendulum-v1", n_envs=2, env_kwargs=dict(h=0.001)))
    draws = np.array([model.action_noise() for _ in range(20_000)])
    assert draws.std() == pytest.approx(0.2 * math.sqrt(10), rel=0.03)
    # a saved model keeps its intensity, and the std follows the env it is loaded with
    model.save(tmp_path / "white")
    loaded = CTDDPG.load(tmp_path / "white", env=make_vec_env("sb3_ct/Pendulum-v1", n_envs=2, env_kwargs=dict(h=0.04)))
    assert np.array([loaded.action_noise() for _ in range(20_000)]).std() == pytest.approx(0.1, rel=0.03)
    dau = DAU("MlpPolicy", env, action_noise=WhiteActionNoise(intensity=[0.01]), **tiny_kwargs).action_noise
    assert np.allclose(dau._sigma, 0.1)  # 0.01 per square root of a second at h = 0.01
    # drawn directly, it needs its size and step
    direct = WhiteActionNoise(intensity=0.03, action_dim=3, dt=0.0009)
    assert direct().shape == (3,) and np.allclose(direct._sigma, 1.0)
    with pytest.raises(RuntimeError, match="no step size"):
        WhiteActionNoise(intensity=0.03, action_dim=3)()
    with pytest.raises(ValueError, match="intensity must be > 0"):
        WhiteActionNoise(intensity=0.0)
    with pytest.raises(ValueError, match="sized for 3 actions"):
        CTDDPG("MlpPolicy", env, action_noise=WhiteActionNoise(intensity=0.02, action_dim=3), **tiny_kwargs)
