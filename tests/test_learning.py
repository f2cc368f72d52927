"""Learning tests: fixed seeds, cheap tasks, loose thresholds."""

import numpy as np
from stable_baselines3.common.env_util import make_vec_env

from sb3_ct import CTDDPG
from sb3_ct.common.evaluation import evaluate_integral_return
from sb3_ct.envs import LQVecEnv
from sb3_ct.envs.lq import MODEL_AGNOSTIC


def integral_return(model, h: float) -> float:
    """Mean integral return (J* = 0) of the deterministic policy over 256 LQ paths."""
    paths = LQVecEnv(num_envs=256, h=h, seed=123, **MODEL_AGNOSTIC)
    return evaluate_integral_return(model, paths, n_eval_episodes=paths.num_envs)[0]


def test_ctddpg_learns_model_agnostic_lq():
    h = 0.01
    env = make_vec_env("sb3_ct/ModelAgnosticLQ-v0", n_envs=8, seed=0, env_kwargs=dict(h=h))
    model = CTDDPG(
        "MlpPolicy",
        env,
        learning_rate=1e-3,
        gradient_steps=4,
        learning_starts=1000,
        seed=0,
        policy_kwargs=dict(net_arch=[32, 32]),
    )
    before = integral_return(model, h)
    model.learn(6000)
    after = integral_return(model, h)
    # J* = 0. Seen with these settings: the untrained policy scores -2.6 (seed 0), and after
    # 6000 steps seeds 0-4 score -0.06, -0.12, -0.07, -0.31, -0.08.
    assert before < -1.0
    assert after > -1.0
    assert after > before + 1.0


def pendulum_final_return(seed: int, **kwargs) -> float:
    """Mean integral return of the last 16 training episodes of CT-DDPG on Pendulum (h = 0.05, 16k steps)."""
    env = make_vec_env("sb3_ct/Pendulum-v1", n_envs=8, seed=seed)
    model = CTDDPG(
        "MlpPolicy",
        env,
        learning_rate=3e-3,
        learning_starts=2000,
        policy_kwargs=dict(net_arch=[64, 64]),
        seed=seed,
        **kwargs,
    )
    model.learn(16_000)
    returns = [episode["integral_return"] for episode in model.ep_integral_buffer]
    return float(np.mean(returns[-16:]))


def test_ctddpg_learns_pendulum_on_every_seed():
    # A regression to all-or-nothing seeds fails here: with the paper's actor (critic_warmup_steps=0,
    # pre_tanh_penalty=0) seed 1 saturates and stays at -8.47 (docs/results.md). Seen with the
    # defaults: -5.14, -5.45, -4.97.
    finals = [pendulum_final_return(seed) for seed in (0, 1, 2)]
    assert min(finals) > -6.0, finals
