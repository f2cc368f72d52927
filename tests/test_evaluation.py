"""Evaluation in continuous time: evaluate_integral_return and IntegralReturnEvalCallback."""

import math
import warnings

import numpy as np
import pytest
from stable_baselines3 import DDPG
from stable_baselines3.common.env_util import make_vec_env

from sb3_ct import CTDDPG
from sb3_ct.common.evaluation import IntegralReturnEvalCallback, evaluate_integral_return, integral_return_rates
from sb3_ct.envs import LQProblem, LQVecEnv

GENERAL_LQ = dict(A=0.3, B=0.5, C=0.2, D=0.3, Q=1.0, R=0.5, S=0.1, G=1.0, w=0.5, T=1.0, beta=0.7)


class LinearFeedback:
    """``a = -gain x`` with SB3's ``predict``."""

    def __init__(self, gain: float):
        self.gain = gain

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return -self.gain * obs[:, :1], None


class AngularDamping:
    """A fixed Pendulum controller, ``torque = -0.5 theta_dot``."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.clip(-0.5 * obs[:, 2:3], -2.0, 2.0), None


def test_integral_return_matches_the_exact_value_of_a_linear_policy():
    problem = LQProblem(**GENERAL_LQ)
    h, n_paths = 0.05, 4000
    paths = LQVecEnv(num_envs=n_paths, h=h, seed=5, **GENERAL_LQ)
    episodes = evaluate_integral_return(
        LinearFeedback(0.8), paths, n_paths, discount_rate=problem.beta, return_episode_returns=True
    )
    assert len(episodes) == n_paths and all(episode["length"] == 20 for episode in episodes)
    returns = np.array([episode["integral_return"] for episode in episodes])
    exact = problem.euler_linear_policy_value(-0.8, h=h)  # discounted, terminal payoff included, no Monte-Carlo
    assert abs(returns.mean() - exact) < 4 * returns.std() / math.sqrt(n_paths)
    # undiscounted and discounted differ on this problem (beta = 0.7), and the plain sum is the rates' sum
    undiscounted = np.array([episode["undiscounted_return"] for episode in episodes])
    assert abs(undiscounted.mean() - returns.mean()) > 0.05
    plain = np.array([episode["plain_return"] for episode in episodes])
    payoffs = undiscounted - plain * h  # g(x_T) = -G (x_T - w)^2
    assert (payoffs <= 1e-9).all() and (payoffs < -1e-3).any()


def test_terminal_payoff_counts_where_it_is_the_only_reward():
    # model-aware LQ: no running reward, so SB3's evaluate_policy scores every policy 0
    paths = LQVecEnv(num_envs=200, h=0.01, seed=0, A=0.0, B=0.1, C=0.0, D=0.2, Q=0.0, R=0.0, S=0.0, G=1.0, w=1.0)
    episodes = evaluate_integral_return(LinearFeedback(0.0), paths, 200, discount_rate=0.0, return_episode_returns=True)
    assert all(episode["plain_return"] == 0.0 for episode in episodes)
    mean = np.mean([episode["integral_return"] for episode in episodes])
    exact = LQProblem(w=1.0).euler_linear_policy_value(0.0, h=0.01)
    assert mean < 0 and mean == pytest.approx(exact, abs=0.05)


def test_the_same_pendulum_policy_scores_the_same_at_every_step_size():
    scores, plain = {}, {}
    for h in (0.05, 0.01):
        env = make_vec_env("sb3_ct/Pendulum-v1", n_envs=10, seed=3, env_kwargs=dict(h=h))
        episodes = evaluate_integral_return(AngularDamping(), env, 80, discount_rate=0.8, return_episode_returns=True)
        returns = np.array([episode["integral_return"] for episode in episodes])
        scores[h] = (returns.mean(), returns.std() / math.sqrt(len(returns)))
        plain[h] = np.mean([episode["plain_return"] for episode in episodes])
    (mean_coarse, se_coarse), (mean_fine, se_fine) = scores[0.05], scores[0.01]
    assert abs(mean_coarse - mean_fine) < 3 * math.hypot(se_coarse, se_fine)
    assert plain[0.01] / plain[0.05] > 3  # SB3's score: about 5x lower at h = 0.01


def test_episodes_are_divided_among_the_envs():
    paths = LQVecEnv(num_envs=4, h=0.1, seed=0)
    episodes = evaluate_integral_return(LinearFeedback(0.0), paths, 10, discount_rate=0.0, return_episode_returns=True)
    assert len(episodes) == 10
    mean, _ = evaluate_integral_return(LinearFeedback(0.0), LQVecEnv(num_envs=4, h=0.1, seed=0), 10, discount_rate=0.0)
    assert mean == pytest.approx(np.mean([episode["integral_return"] for episode in episodes]))


def test_rates_come_from_the_eval_env_and_the_model():
    coarse = make_vec_env("sb3_ct/Pendulum-v1", n_envs=1, env_kwargs=dict(h=0.05))
    fine = make_vec_env("sb3_ct/Pendulum-v1", n_envs=1, env_kwargs=dict(h=0.01))
    model = CTDDPG("MlpPolicy", coarse, discount_rate=0.6)
    assert integral_return_rates(model, fine) == (pytest.approx(0.01), pytest.approx(0.6))
    # SB3's per-step gamma, at the step size of its training env
    ddpg = DDPG("MlpPolicy", fine, gamma=0.99)
    assert integral_return_rates(ddpg, coarse) == (pytest.approx(0.05), pytest.approx(-math.log(0.99) / 0.01))
    with pytest.raises(ValueError, match="discount_rate"):
        integral_return_rates(LinearFeedback(1.0), fine)
    # an eval env that states its own discount rate (the LQ envs' beta, of their exact values) is scored with it
    lq = make_vec_env("sb3_ct/LQ-v0", n_envs=1, env_kwargs=dict(h=0.05, beta=0.3))
    assert integral_return_rates(model, lq) == (pytest.approx(0.05), pytest.approx(0.3))
    assert integral_return_rates(ddpg, lq) == (pytest.approx(0.05), pytest.approx(0.3))
    assert integral_return_rates(LinearFeedback(1.0), lq)[1] == pytest.approx(0.3)
    assert integral_return_rates(model, lq, discount_rate=0.0)[1] == 0.0  # an explicit rate still wins
    no_dt = make_vec_env("MountainCarContinuous-v0", n_envs=1)
    with pytest.raises(ValueError, match="pass dt="):
        integral_return_rates(LinearFeedback(1.0), no_dt, discount_rate=0.0)


def test_eval_callback_keeps_the_best_model_by_integral_return(tmp_path):
    env = make_vec_env("sb3_ct/Pendulum-v1", n_envs=2, seed=0, env_kwargs=dict(h=0.05))
    eval_env = make_vec_env("sb3_ct/Pendulum-v1", n_envs=1, seed=1, env_kwargs=dict(h=0.05))
    model = CTDDPG("MlpPolicy", env, learning_starts=100, batch_size=32, policy_kwargs=dict(net_arch=[16]), seed=0)
    callback = IntegralReturnEvalCallback(
        eval_env, n_eval_episodes=2, eval_freq=200, log_path=str(tmp_path), best_model_save_path=str(tmp_path), verbose=0
    )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model.learn(1200, callback=callback)
    assert not [w for w in caught if "not of the same type" in str(w.message)]  # the recorder is not a mismatch
    results = np.load(tmp_path / "evaluations.npz")
    assert list(results["timesteps"]) == [400, 800, 1200]
    means = results["results"].mean(axis=1)
    assert callback.best_mean_reward == pytest.approx(means.max())
    assert callback.last_mean_reward == pytest.approx(means[-1])
    assert (-30 < means).all() and (means < 0).all()  # integral returns, not sums of rates (about -1000 here)
    assert (results["plain_results"] < 20 * results["results"]).all()
    assert (tmp_path / "best_model.zip").is_file()
    best = CTDDPG.load(tmp_path / "best_model.zip", buffer_size=1)
    assert best.num_timesteps in results["timesteps"][means == means.max()]


def test_an_eval_env_with_other_spaces_than_the_models_is_refused():
    # predict scales actions into the model's box: on an env of other bounds it would score another policy
    model = CTDDPG("MlpPolicy", make_vec_env("sb3_ct/ModelAgnosticLQ-v0", n_envs=1, env_kwargs=dict(h=0.1)))
    wider = make_vec_env("sb3_ct/ModelAgnosticLQ-v0", n_envs=1, env_kwargs=dict(h=0.1, action_bound=10.0))
    with pytest.raises(ValueError, match=r"trained on the action space Box\(-5\.0, 5\.0.*action_bound"):
        evaluate_integral_return(model, wider, 1)
    other_time = make_vec_env("sb3_ct/ModelAgnosticLQ-v0", n_envs=1, env_kwargs=dict(h=0.1, time_features="fraction"))
    with pytest.raises(ValueError, match="observation space"):
        evaluate_integral_return(model, other_time, 1)
    with pytest.raises(ValueError, match="action space"):
        model.learn(10, callback=IntegralReturnEvalCallback(wider, eval_freq=5))


def test_eval_callback_syncs_vecnormalize_under_the_integral_return_recorder():
    # the package's algorithms wrap their training env in the recorder; SB3's sync walks both wrapper chains side
    # by side, and the eval env has no recorder: the callback syncs the chain below it
    from stable_baselines3.common.vec_env import VecNormalize

    env = VecNormalize(make_vec_env("sb3_ct/Pendulum-v1", n_envs=1, seed=0, env_kwargs=dict(h=0.05)), norm_reward=False)
    eval_env = VecNormalize(
        make_vec_env("sb3_ct/Pendulum-v1", n_envs=1, seed=1, env_kwargs=dict(h=0.05)), training=False, norm_reward=False
    )
    model = CTDDPG("MlpPolicy", env, learning_starts=50, batch_size=16, policy_kwargs=dict(net_arch=[8]), seed=0)
    callback = IntegralReturnEvalCallback(eval_env, n_eval_episodes=1, eval_freq=100, verbose=0)
    model.learn(200, callback=callback)
    assert len(callback.evaluations_results) == 0 and callback.last_mean_reward < 0  # evaluated, without a log path
    assert eval_env.obs_rms.count == env.obs_rms.count > 1  # the eval env normalizes with the training statistics
    np.testing.assert_allclose(eval_env.obs_rms.mean, env.obs_rms.mean)
