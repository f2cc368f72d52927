"""The continuous-time envs: exact LQ solutions, step sizes, noise scales, seeding, registration."""

import math

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.env_checker import check_env

import sb3_ct  # noqa: F401  (registers the IDs)
from sb3_ct.envs import ENV_IDS, LQVecEnv, make_ct_env, time_features
from sb3_ct.envs.lq import MODEL_AGNOSTIC, MODEL_AWARE, LQEnv, LQProblem

REGISTERED = [
    "sb3_ct/LQ-v0",
    "sb3_ct/ModelAwareLQ-v0",
    "sb3_ct/ModelAgnosticLQ-v0",
    "sb3_ct/Pendulum-v1",
    "sb3_ct/HalfCheetah-v5",
    "sb3_ct/Hopper-v5",
    "sb3_ct/Walker2d-v5",
]
MUJOCO_TASKS = ["HalfCheetah-v5", "Hopper-v5", "Walker2d-v5"]
MODEL_AWARE_J_STAR = -0.2596003


def test_the_package_registers_every_id():
    assert list(ENV_IDS) == REGISTERED
    assert all(env_id in gym.registry for env_id in REGISTERED)


# --- exact LQ solution -------------------------------------------------------------------


def test_model_aware_closed_form_agrees_with_general_solver():
    problem = LQProblem(**MODEL_AWARE, T=1.0, beta=0.0, x_low=0.0, x_high=1.0)
    assert problem.optimal_value() == pytest.approx(MODEL_AWARE_J_STAR, abs=1e-7)
    # closed form: -e^{-1/4} E[(X0 - 1)^2] with X0 ~ U[0, 1]
    assert problem.optimal_value() == pytest.approx(-math.exp(-0.25) / 3, abs=1e-9)
    for t in (0.0, 0.3, 0.99):
        for x in (-1.0, 0.2, 1.7):
            assert problem.optimal_action(t, x) == pytest.approx(-2.5 * (x - 1), abs=1e-8)
            assert problem.value(t, x) == pytest.approx(-math.exp(-0.25 * (1 - t)) * (x - 1) ** 2, abs=1e-8)
    assert problem.linear_policy_value(-2.5, 2.5) == pytest.approx(MODEL_AWARE_J_STAR, abs=1e-7)


def test_model_agnostic_optimum_is_minus_x():
    problem = LQProblem(**MODEL_AGNOSTIC)
    assert problem.optimal_value() == pytest.approx(0.0, abs=1e-12)
    assert problem.optimal_action(0.5, 0.7) == pytest.approx(-0.7)


def test_riccati_matches_the_value_of_the_optimal_linear_policy_with_discount():
    problem = LQProblem(A=0.3, B=0.5, C=0.2, D=0.4, Q=1.0, R=0.5, S=0.1, G=2.0, w=0.5, T=2.0, beta=0.8, x_low=-1, x_high=1)

    def gain(t):
        return float(problem.optimal_feedback(t)[0])

    def offset(t):
        return float(problem.optimal_feedback(t)[1])

    assert problem.linear_policy_value(gain, offset) == pytest.approx(problem.optimal_value(), abs=1e-6)


@pytest.mark.parametrize("perturbation", [-0.5, 0.5])
def test_perturbed_gain_has_lower_exact_value(perturbation):
    problem = LQProblem(**MODEL_AWARE)
    optimal = problem.linear_policy_value(-2.5, 2.5)
    perturbed = problem.linear_policy_value(-2.5 + perturbation, 2.5 - perturbation)
    assert perturbed < optimal - 1e-4
    h = 1e-2
    assert problem.euler_linear_policy_value(-2.5 + perturbation, 2.5 - perturbation, h=h) < problem.euler_optimal_value(h)


def test_euler_value_converges_to_continuous_value():
    problem = LQProblem(**MODEL_AGNOSTIC)
    exact = problem.linear_policy_value(-0.5, 0.1)
    errors = [abs(problem.euler_linear_policy_value(-0.5, 0.1, h=h) - exact) for h in (0.1, 0.01, 0.001)]
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < 0.02 * errors[0]  # first order in h


def test_env_return_under_optimal_policy_agrees_with_j_star():
    h, n_episodes = 0.02, 3000
    problem = LQProblem(**MODEL_AWARE)
    env = LQEnv(h=h, **MODEL_AWARE)
    returns = []
    for episode in range(n_episodes):
        obs, _ = env.reset(seed=episode)
        total, done, k = 0.0, False, 0
        while not done:
            action = problem.optimal_action(k * h, obs[0])
            obs, reward, terminated, truncated, info = env.step(np.array([action]))
            total += reward * h
            done = terminated or truncated
            k += 1
        returns.append(total + info["terminal_reward"])
    assert k == 50
    standard_error = np.std(returns) / math.sqrt(n_episodes)
    euler_bias = abs(problem.euler_optimal_value(h) - problem.optimal_value())
    assert abs(np.mean(returns) - MODEL_AWARE_J_STAR) < 3 * standard_error + euler_bias


def test_vectorized_lq_agrees_with_exact_euler_value():
    h, n_paths = 0.01, 20000
    problem = LQProblem(**MODEL_AGNOSTIC)
    env = LQVecEnv(num_envs=n_paths, h=h, seed=0, **MODEL_AGNOSTIC)
    obs = env.reset()
    total = np.zeros(n_paths)
    gain, offset = -0.6, 0.2
    while True:
        obs, reward, done, infos = env.step(gain * obs[:, :1] + offset)
        total += reward * h
        if done[0]:
            break
    total += np.array([info["terminal_reward"] for info in infos])
    assert all(info["TimeLimit.truncated"] for info in infos)
    assert infos[0]["terminal_observation"][1:] == pytest.approx(time_features(1.0, 1.0, "sinusoid+fraction"))
    standard_error = total.std() / math.sqrt(n_paths)
    assert abs(total.mean() - problem.euler_linear_policy_value(gain, offset, h=h)) < 4 * standard_error


def test_lq_env_conventions():
    env = gym.make("sb3_ct/LQ-v0", h=0.25, G=3.0, w=2.0, x_low=1.0, x_high=1.0, B=0.0, D=0.0)
    assert env.unwrapped.dt == 0.25
    assert env.unwrapped.problem.G == 3.0
    obs, _ = env.reset(seed=0)
    assert obs[0] == 1.0
    infos = []
    for _ in range(4):
        obs, _, terminated, truncated, info = env.step(np.zeros(1))
        infos.append(info)
    assert truncated and not terminated
    assert "terminal_reward" not in infos[0]
    assert infos[-1]["terminal_reward"] == pytest.approx(-3.0 * (obs[0] - 2.0) ** 2)
    with pytest.raises(TypeError, match="Unknown LQ kwargs"):
        gym.make("sb3_ct/LQ-v0", q=1.0)
    with pytest.raises(ValueError, match="step size"):
        gym.make("sb3_ct/LQ-v0", h=-1.0)
    with pytest.raises(ValueError, match="finite number"):
        gym.make("sb3_ct/LQ-v0", A="fast")


# --- time features -------------------------------------------------------------------------


def test_time_features():
    paper = time_features(np.array([0.0, 1.0]), 1.0, "sinusoid")
    np.testing.assert_allclose(paper[0], paper[1], atol=1e-12)  # the paper's embedding collides at 0 and T
    default = time_features(np.array([0.0, 1.0]), 1.0, "sinusoid+fraction")
    assert not np.allclose(default[0], default[1])
    assert time_features(0.25, 1.0, "fraction") == pytest.approx([0.75])
    with pytest.raises(ValueError, match="time_features"):
        time_features(0.0, 1.0, "clock")


# --- robotic tasks -------------------------------------------------------------------------


@pytest.mark.parametrize("env_id", REGISTERED)
def test_registered_envs_pass_check_env(env_id):
    env = gym.make(env_id)
    check_env(env.unwrapped if env_id.endswith("LQ-v0") else env, warn=False)
    assert env.unwrapped.dt > 0


@pytest.mark.parametrize("task", ["Pendulum-v1", *MUJOCO_TASKS])
def test_defaults_reproduce_gymnasium(task):
    native = gym.make(task)
    env = make_ct_env(task, time_features=None)
    assert env.unwrapped.dt == pytest.approx(native.unwrapped.dt)
    assert env.get_wrapper_attr("_max_episode_steps") == native.spec.max_episode_steps
    obs, _ = env.reset(seed=3)
    native_obs, _ = native.reset(seed=3)
    np.testing.assert_allclose(obs, native_obs)
    for _ in range(5):
        action = np.full(env.action_space.shape, 0.3, dtype=np.float32)
        obs, reward, *_ = env.step(action)
        native_obs, native_reward, *_ = native.step(action)
    np.testing.assert_allclose(obs, native_obs, rtol=1e-6, atol=1e-8)
    assert reward == pytest.approx(native_reward)
    if task in ("Hopper-v5", "Walker2d-v5"):
        assert env.unwrapped._terminate_when_unhealthy is False


@pytest.mark.parametrize("task", MUJOCO_TASKS)
def test_step_size_changes_the_physics_step(task):
    horizon, physical_time = 1.0, 0.2
    states = {}
    for h in (0.01, 0.005):
        # Hopper's and Walker2d's own step is 0.008 s: h = 0.01 is allowed explicitly
        env = make_ct_env(task, h=h, horizon=horizon, time_features=None, allow_larger_step=True)
        base = env.unwrapped
        assert base.dt == pytest.approx(h)
        assert base.model.opt.timestep == pytest.approx(h / base.frame_skip)
        assert env.get_wrapper_attr("_max_episode_steps") == round(horizon / h)
        env.reset(seed=0)
        for _ in range(round(physical_time / h)):
            env.step(np.full(env.action_space.shape, 0.5, dtype=np.float32))
        states[h] = np.concatenate([base.data.qpos, base.data.qvel])
    scale = 1 + np.abs(states[0.01])
    assert np.max(np.abs(states[0.01] - states[0.005]) / scale) < 0.15


def test_pendulum_step_size():
    env = make_ct_env("Pendulum-v1", h=0.01, time_features="sinusoid")
    assert env.unwrapped.dt == 0.01
    assert env.get_wrapper_attr("_max_episode_steps") == 1000  # 10 s as Gymnasium's 200 x 0.05 s
    assert env.observation_space.shape == (5,)


def pendulum_velocity_increments(h: float, noise_scaling: str, sigma: float = 0.5, n: int = 4000) -> np.ndarray:
    env = make_ct_env("Pendulum-v1", h=h, sigma=sigma, noise_scaling=noise_scaling, time_features=None)
    env.reset(seed=0)
    base = env.unwrapped
    increments = np.empty(n)
    for i in range(n):
        base.state = np.array([1.0, 0.0])  # no damping, no clipping at zero velocity
        env.step(np.zeros(1, dtype=np.float32))
        increments[i] = base.state[1]
    return increments


def test_pendulum_noise_scales():
    sigma = 0.5
    brownian = {h: pendulum_velocity_increments(h, "brownian", sigma).var() / h for h in (0.05, 0.005)}
    per_step = {h: pendulum_velocity_increments(h, "per_step", sigma).var() / h for h in (0.05, 0.005)}
    # brownian: Var / h = sigma^2 for every h
    for value in brownian.values():
        assert value == pytest.approx(sigma**2, rel=0.12)
    # per step: Var / h = sigma^2 h, shrinking in proportion to h
    for h, value in per_step.items():
        assert value == pytest.approx(sigma**2 * h, rel=0.12)
    assert per_step[0.005] / per_step[0.05] == pytest.approx(0.1, rel=0.2)


@pytest.mark.parametrize("task", MUJOCO_TASKS)
@pytest.mark.parametrize("noise_scaling", ["per_step", "brownian"])
def test_mujoco_force_noise(task, noise_scaling):
    sigma, h = 0.7, 0.01
    env = make_ct_env(task, h=h, sigma=sigma, noise_scaling=noise_scaling, time_features=None, allow_larger_step=True)
    env.reset(seed=1)
    base = env.unwrapped
    forces = []
    for _ in range(300):
        env.step(np.zeros(env.action_space.shape, dtype=np.float32))
        forces.append(base.data.qfrc_applied.copy())
    expected = sigma / math.sqrt(h) if noise_scaling == "brownian" else sigma
    assert np.std(forces) == pytest.approx(expected, rel=0.1)
    assert abs(np.mean(forces)) < 0.1 * expected
    env.reset(seed=1)
    assert not base.data.qfrc_applied.any()  # zeroed on reset


@pytest.mark.parametrize("task", MUJOCO_TASKS)
def test_noise_changes_the_trajectory_and_seeding_reproduces_it(task):
    def rollout(sigma, seed):
        env = make_ct_env(task, sigma=sigma, time_features=None)
        obs, _ = env.reset(seed=seed)
        trajectory = [obs]
        for _ in range(20):
            obs, *_ = env.step(np.full(env.action_space.shape, 0.2, dtype=np.float32))
            trajectory.append(obs)
        return np.array(trajectory)

    noisy = rollout(1.0, seed=5)
    np.testing.assert_array_equal(noisy, rollout(1.0, seed=5))
    assert not np.allclose(noisy, rollout(0.0, seed=5))
    assert not np.allclose(noisy, rollout(1.0, seed=6))


def test_pendulum_and_lq_seeding_reproduces_episodes():
    for env_id, kwargs in (("sb3_ct/Pendulum-v1", dict(sigma=1.0)), ("sb3_ct/ModelAgnosticLQ-v0", {})):
        runs = []
        for _ in range(2):
            env = gym.make(env_id, **kwargs)
            obs, _ = env.reset(seed=11)
            trajectory = [obs]
            for _ in range(30):
                obs, *_ = env.step(np.full(env.action_space.shape, 0.1, dtype=np.float32))
                trajectory.append(obs)
            runs.append(np.array(trajectory))
        np.testing.assert_array_equal(runs[0], runs[1])


def test_make_ct_env_other_mujoco_task_and_errors():
    env = make_ct_env("InvertedDoublePendulum-v5", h=0.01, sigma=0.1)
    assert env.unwrapped.dt == pytest.approx(0.01)
    check_env(env, warn=False)
    with pytest.raises(ValueError, match="noise_scaling"):
        make_ct_env("HalfCheetah-v5", noise_scaling="white")
    with pytest.raises(ValueError, match="sigma"):
        make_ct_env("HalfCheetah-v5", sigma=-1.0)
    with pytest.raises(ValueError, match="h must be a positive"):
        make_ct_env("HalfCheetah-v5", h="fast")
    with pytest.raises(ValueError, match="not a MuJoCo task"):
        make_ct_env("MountainCarContinuous-v0")
    with pytest.raises(ValueError, match=r"larger than HalfCheetah-v5's own step 0.05 s.*allow_larger_step=True"):
        make_ct_env("HalfCheetah-v5", h=0.5)
    with pytest.raises(ValueError, match="larger than Pendulum-v1's own step"):
        make_ct_env("Pendulum-v1", h=0.1)
    assert make_ct_env("Pendulum-v1", h=0.1, allow_larger_step=True).unwrapped.dt == 0.1
    with pytest.raises(ValueError, match=r"horizon=... instead of max_episode_steps"):
        make_ct_env("HalfCheetah-v5", max_episode_steps=500)


ALL_MUJOCO_V5 = sorted(
    env_id for env_id, spec in gym.registry.items() if env_id.endswith("-v5") and "mujoco" in str(spec.entry_point)
)


@pytest.mark.parametrize("task", ALL_MUJOCO_V5)
def test_make_ct_env_on_every_mujoco_v5_task(task):
    native_dt = gym.make(task).unwrapped.dt
    env = make_ct_env(task, h=native_dt / 2, sigma=0.1, horizon=20 * native_dt)
    assert env.unwrapped.dt == pytest.approx(native_dt / 2)
    if hasattr(env.unwrapped, "_terminate_when_unhealthy"):
        assert env.unwrapped._terminate_when_unhealthy is False  # runs to the horizon, as in the paper
    env.reset(seed=0)
    steps = 0
    for _ in range(40):
        obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        steps += 1
        assert np.all(np.isfinite(obs)) and np.isfinite(reward)
        if terminated or truncated:
            break
    assert steps <= 40 and (terminated or truncated)
    check_env(env, warn=False)


def test_a_time_limit_that_disagrees_with_the_horizon_is_refused():
    from sb3_ct import CTDDPG

    env = gym.make("sb3_ct/Pendulum-v1", max_episode_steps=500)
    model = CTDDPG("MlpPolicy", env, learning_starts=10, policy_kwargs=dict(net_arch=[8]))
    with pytest.raises(ValueError, match=r"max_episode_steps=500.*horizon=25 for 500 steps"):
        model.learn(20)
    env = gym.make("sb3_ct/Pendulum-v1", horizon=25.0)
    model = CTDDPG("MlpPolicy", env, learning_starts=10, policy_kwargs=dict(net_arch=[8]))
    assert model._episode_steps() == 500


def test_gymnasium_asset_warnings_are_not_printed(capfd):
    import mujoco

    make_ct_env("HalfCheetah-v5")
    output = capfd.readouterr()
    assert "settotalmass" not in output.out + output.err
    assert mujoco.get_mju_user_warning() is None  # the previous handler is back


def test_typos_in_a_robotic_env_kwargs_list_the_valid_ones():
    with pytest.raises(ValueError, match=r"'forward_reward_wieght' \(did you mean 'forward_reward_weight'\?\)") as error:
        make_ct_env("HalfCheetah-v5", forward_reward_wieght=1.0)
    assert "ctrl_cost_weight" in str(error.value) and "horizon" in str(error.value)
    with pytest.raises(ValueError, match=r"'sigmaa' \(did you mean 'sigma'\?\)"):
        gym.make("sb3_ct/Pendulum-v1", sigmaa=1.0)
    # the task's own keywords still pass through
    assert make_ct_env("Pendulum-v1", g=9.0).unwrapped.g == 9.0
    assert make_ct_env("Hopper-v5", ctrl_cost_weight=1e-2).unwrapped._ctrl_cost_weight == 1e-2
