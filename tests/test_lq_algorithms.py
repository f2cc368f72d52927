"""The model-aware LQ policy class and Jia & Zhou's q-learning baseline."""

import numpy as np
import pytest
import torch as th

from sb3_ct import CTDDPG
from sb3_ct.ctddpg.lq_policies import LinearQuadraticPolicy
from sb3_ct.envs import LQVecEnv
from sb3_ct.envs.lq import MODEL_AWARE
from sb3_ct.qlearning import QLearningLQ

TRUE_GAIN = MODEL_AWARE["B"] / MODEL_AWARE["D"] ** 2  # 2.5


def test_linear_quadratic_policy_forms():
    env = LQVecEnv(num_envs=4, h=0.01, seed=0, **MODEL_AWARE)
    model = CTDDPG(LinearQuadraticPolicy, env, policy_kwargs=dict(target=1.0, gain_init=2.0), learning_starts=10)
    obs = th.tensor([[0.0, 1.0, 0.0, 1.0], [0.5, 1.0, 0.0, 0.5], [3.0, 1.0, 0.0, 0.0]])
    # actor: -gain (x - w), scaled into [-1, 1] by the box [-5, 5]
    actions, _ = model.predict(obs.numpy(), deterministic=True)
    np.testing.assert_allclose(actions[:, 0], [2.0, 1.0, -4.0], atol=1e-6)
    # advantage rate is maximal at a = -psi2 (x - w) and re-centred to 0 at the policy's action
    with th.no_grad():
        model.critic.advantage.gain.fill_(2.0)
        qbar = model.critic.advantage_rate(obs, model.actor(obs))
    th.testing.assert_close(qbar, th.zeros(3))
    assert sum(p.numel() for p in model.policy.parameters()) == 1 + 3 + 3 + 3  # actor, qbar, V, V_target


def test_ctddpg_trains_the_linear_quadratic_policy(tmp_path):
    env = LQVecEnv(num_envs=16, h=1e-2, seed=0, **MODEL_AWARE)
    model = CTDDPG(
        LinearQuadraticPolicy,
        env,
        learning_rate=3e-3,
        window_length=10,
        discount_rate=0.0,
        terminal_weight=1.0,
        learning_starts=160,
        critic_warmup_steps=50,
        policy_kwargs=dict(target=1.0),
        seed=0,
    )
    model.learn(3000)
    assert model.actor.gain.item() != 0.0
    model.save(tmp_path / "lq")
    loaded = CTDDPG.load(tmp_path / "lq")
    assert loaded.actor.gain.item() == pytest.approx(model.actor.gain.item())


def test_q_learning_recovers_the_model_aware_gain():
    env = LQVecEnv(num_envs=512, h=1e-2, seed=0, **MODEL_AWARE)
    model = QLearningLQ(env, value_learning_rate=0.5, q_learning_rate=10.0, seed=0)
    model.learn(200)
    # seen: 2.40 for seed 0 (seeds 1-3 after 150 episodes: 2.42, 2.28, 2.47)
    assert model.gain == pytest.approx(TRUE_GAIN, rel=0.10)
    assert model.exact_value() == pytest.approx(env.problem.optimal_value(), abs=5e-3)


def test_q_learning_rejects_other_envs():
    with pytest.raises(TypeError, match="LQVecEnv"):
        QLearningLQ(object())


def test_one_step_q_learning_adds_up_to_the_episode_update():
    """With per-update rates ``alpha h`` the online one-step updates of an episode sum to the episode-wise one."""
    h, alpha = 0.01, 1e-6  # rates this small leave the policy (and so the paths) the same to first order
    changes = {}
    for update, rate in (("episode", alpha), ("step", alpha * h)):
        env = LQVecEnv(num_envs=64, h=h, seed=3, **MODEL_AWARE)
        model = QLearningLQ(
            env, value_learning_rate=rate, q_learning_rate=rate, psi_init=(0.0, 1.0, 0.0), update=update, seed=3
        )
        theta, psi = model.theta.copy(), model.psi.copy()
        model.learn(1)
        changes[update] = np.concatenate([model.theta - theta, model.psi - psi])
    assert np.all(np.abs(changes["episode"]) > 0)
    np.testing.assert_allclose(changes["step"], changes["episode"], rtol=1e-3)
    with pytest.raises(ValueError, match="update"):
        QLearningLQ(LQVecEnv(num_envs=2, h=h, **MODEL_AWARE), update="batch")


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # numpy overflows on the way, before the check
def test_one_step_q_learning_with_an_episode_rate_per_update_diverges_with_a_clear_error():
    env = LQVecEnv(num_envs=16, h=1e-3, seed=0, **MODEL_AWARE)
    model = QLearningLQ(env, value_learning_rate=0.5, q_learning_rate=10.0, update="step", seed=0)
    with pytest.raises(FloatingPointError, match="lower the learning rates"):
        model.learn(20)
