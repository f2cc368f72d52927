import copy
import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecNormalize

import sb3_ct
from sb3_ct import CTDDPG, CTSPG, DAU
from sb3_ct.common.policies import make_optimizer
from sb3_ct.envs import LQVecEnv
from sb3_ct.envs.lq import MODEL_AGNOSTIC

ALGORITHMS = [CTDDPG, DAU, CTSPG]


@pytest.mark.parametrize("algorithm", ALGORITHMS)
@pytest.mark.parametrize("n_envs", [1, 4])
def test_runs_on_lq(algorithm, n_envs, tiny_kwargs):
    env = make_vec_env("sb3_ct/ModelAgnosticLQ-v0", n_envs=n_envs, env_kwargs=dict(h=0.05))
    model = algorithm("MlpPolicy", env, **tiny_kwargs)
    model.learn(400)
    assert model.dt == 0.05
    assert model.num_timesteps >= 400
    assert model.replay_buffer.n_episode_ends > 0
    assert model.logger.name_to_value  # something was logged
    assert len(model.ep_integral_buffer) > 0


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_runs_on_pendulum_with_defaults(algorithm):
    model = algorithm("MlpPolicy", "sb3_ct/Pendulum-v1", learning_starts=20, batch_size=16, policy_kwargs=dict(net_arch=[8]))
    model.learn(60)
    action, _ = model.predict(model.env.observation_space.sample())
    assert action.shape == (1,)


def test_ctddpg_on_vectorized_lq_vecnormalize_and_window_time(tiny_kwargs):
    env = VecNormalize(LQVecEnv(num_envs=8, h=0.02, seed=0, **MODEL_AGNOSTIC), gamma=0.98)
    model = CTDDPG("MlpPolicy", env, window_time=0.1, **tiny_kwargs)
    model.learn(800)
    assert model.draw_window_length() == 5


SATURATION_KEYS = ["train/actions_at_bound", "train/pre_tanh_abs_mean"]


@pytest.mark.parametrize(
    "algorithm,extra_keys",
    [
        (CTDDPG, ["train/critic_loss", *SATURATION_KEYS]),
        (DAU, SATURATION_KEYS),
        (CTSPG, ["train/consistency_penalty", "train/entropy"]),
    ],
)
def test_logged_keys(algorithm, extra_keys, tiny_kwargs, tmp_path):
    from stable_baselines3.common.logger import configure

    env = make_vec_env("sb3_ct/ModelAgnosticLQ-v0", n_envs=2, env_kwargs=dict(h=0.05))
    model = algorithm("MlpPolicy", env, critic_warmup_steps=10, **tiny_kwargs)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(400, log_interval=1)
    header = (tmp_path / "progress.csv").read_text().splitlines()[0].split(",")
    for key in (
        "train/martingale_loss",
        "train/terminal_loss",
        "train/actor_loss",
        "train/window_length",
        "rollout/ep_integral_return_mean",
        "rollout/ep_undiscounted_return_mean",
        *extra_keys,
    ):
        assert key in header


def test_window_length_draws(tiny_kwargs):
    env = make_vec_env("sb3_ct/ModelAgnosticLQ-v0", n_envs=1, env_kwargs=dict(h=0.05))
    model = CTDDPG("MlpPolicy", env, window_length=(2, 4), **tiny_kwargs)
    draws = {model.draw_window_length() for _ in range(200)}
    assert draws == {2, 3, 4}
    model = CTDDPG("MlpPolicy", env, window_length=7, **tiny_kwargs)
    assert model.draw_window_length() == 7


def test_window_time_range_is_in_physical_time(tiny_kwargs):
    lengths = {}
    for h in (0.05, 0.01, 0.002):
        env = make_vec_env("sb3_ct/Pendulum-v1", n_envs=1, env_kwargs=dict(h=h))
        model = CTDDPG("MlpPolicy", env, window_time=(0.02, 0.1), **tiny_kwargs)
        lengths[h] = {model.draw_window_length() for _ in range(2000)}
    # 0.02-0.1 s: never below one step at h = 0.05, the paper's 2-10 steps at h = 0.01
    assert lengths == {0.05: {1, 2}, 0.01: set(range(2, 11)), 0.002: set(range(10, 51))}
    # the range follows the env's step size
    model.replay_buffer.reset()
    model.set_env(make_vec_env("sb3_ct/Pendulum-v1", n_envs=1, env_kwargs=dict(h=0.01)))
    assert {model.draw_window_length() for _ in range(500)} == set(range(2, 11))
    with pytest.raises(ValueError, match="low <= high"):
        CTDDPG("MlpPolicy", env, window_time=(0.1, 0.02), **tiny_kwargs)


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_train_time_keeps_the_updates_per_second_of_experience(algorithm, tiny_kwargs):
    updates = {}
    for h in (0.01, 0.002):
        env = make_vec_env("sb3_ct/Pendulum-v1", n_envs=1, env_kwargs=dict(h=h))
        model = algorithm("MlpPolicy", env, train_time=0.01, gradient_steps=2, **tiny_kwargs)
        assert model.train_freq.frequency == round(0.01 / h)
        model.learn(tiny_kwargs["learning_starts"] + round(2.0 / h))  # 2 s of experience after learning_starts
        updates[h] = model._n_updates
    # one update of 2 gradient steps per 0.01 s at either h (the last rollout may end past learning_starts' step)
    assert updates[0.01] == pytest.approx(400, abs=2)
    assert updates[0.002] == pytest.approx(400, abs=2)
    # at least one step between updates where train_time is shorter than h
    model = algorithm("MlpPolicy", make_vec_env("sb3_ct/Pendulum-v1", env_kwargs=dict(h=0.05)), train_time=0.01, **tiny_kwargs)
    assert model.train_freq.frequency == 1
    for bad in (0, -0.1, float("nan")):
        with pytest.raises(ValueError, match="train_time is the physical time"):
            algorithm("MlpPolicy", env, train_time=bad, **tiny_kwargs)


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_buffer_time_holds_the_same_experience_at_any_h(algorithm, tiny_kwargs, tmp_path):
    def pendulum(h: float):
        return make_vec_env("sb3_ct/Pendulum-v1", n_envs=2, env_kwargs=dict(h=h))

    for h in (0.01, 0.002):
        model = algorithm("MlpPolicy", pendulum(h), buffer_time=3.0, **tiny_kwargs)
        # 3 s of experience over the 2 envs: round(3 / h) transitions in all, half of them per env
        assert model.replay_buffer.buffer_size == round(3.0 / h) // 2
    model.learn(2 * round(3.0 / 0.002))  # past the capacity: the oldest transitions go
    assert model.replay_buffer.full and model.replay_buffer.size() == 750
    # an empty buffer follows a new h, on set_env and on load
    model.replay_buffer.reset()
    model.set_env(pendulum(0.01))
    assert model.replay_buffer.buffer_size == 150
    model.save(tmp_path / "model")
    assert algorithm.load(tmp_path / "model", env=pendulum(0.005)).replay_buffer.buffer_size == 300
    # buffer_size=1 to predict only (sb3-ct-enjoy) wins over the saved buffer_time
    assert algorithm.load(tmp_path / "model", env=pendulum(0.005), buffer_size=1).replay_buffer.buffer_size == 1
    for bad in (0, -1.0, float("inf")):
        with pytest.raises(ValueError, match="buffer_time is the replay buffer's capacity"):
            algorithm("MlpPolicy", pendulum(0.01), buffer_time=bad, **tiny_kwargs)


def test_integral_return_matches_the_env():
    # 4 steps of h=0.25 with constant reward rate -1 and terminal payoff -G (x_T - w)^2
    env = make_vec_env(
        "sb3_ct/LQ-v0",
        n_envs=1,
        env_kwargs=dict(h=0.25, A=0, B=0, C=0, D=0, Q=1, R=0, S=0, G=2.0, w=0.0, x_low=1.0, x_high=1.0, beta=0.5),
    )
    # the discount rate is the env's beta (no discount_rate given), and the recorder scores with it
    model = CTDDPG("MlpPolicy", env, learning_starts=100, policy_kwargs=dict(net_arch=[8]))
    assert model.discount_rate == 0.5
    model.learn(4)
    episode = model.ep_integral_buffer[0]
    discounted, undiscounted = episode["integral_return"], episode["undiscounted_return"]
    assert episode["timesteps"] == 4
    times = np.arange(4) * 0.25
    assert undiscounted == pytest.approx(-1.0 - 2.0)
    assert discounted == pytest.approx(np.sum(-np.exp(-0.5 * times) * 0.25) - 2.0 * np.exp(-0.5))


class DictObsEnv(gym.Env):
    observation_space = spaces.Dict({"x": spaces.Box(-1, 1, (1,))})
    action_space = spaces.Box(-1, 1, (1,))
    dt = 0.1


class NoDtEnv(gym.Env):
    observation_space = spaces.Box(-1, 1, (1,))
    action_space = spaces.Box(-1, 1, (1,))

    def reset(self, *, seed=None, options=None):
        return np.zeros(1, dtype=np.float32), {}


def test_bad_input_errors_say_what_to_do():
    with pytest.raises(ValueError, match="Box\\) action space"):
        CTDDPG("MlpPolicy", "CartPole-v1")
    with pytest.raises(ValueError, match="FlattenObservation"):
        CTDDPG("MlpPolicy", DictObsEnv())
    with pytest.raises(ValueError, match=r"dt=0\.05"):
        CTDDPG("MlpPolicy", NoDtEnv())
    env = make_vec_env("sb3_ct/ModelAgnosticLQ-v0", n_envs=1, env_kwargs=dict(h=0.05))
    with pytest.raises(ValueError, match="window_length must be >= 1"):
        CTDDPG("MlpPolicy", env, window_length=0)
    with pytest.raises(ValueError, match="window_length must be >= 1"):
        CTDDPG("MlpPolicy", env, window_length=(5, 2))
    with pytest.raises(ValueError, match="window_time"):
        CTDDPG("MlpPolicy", env, window_time=0.01)
    with pytest.raises(ValueError, match="advantage_gradient"):
        CTDDPG("MlpPolicy", env, advantage_gradient="all")
    with pytest.raises(ValueError, match="discount_rate"):
        CTDDPG("MlpPolicy", env, discount_rate=-0.1)
    with pytest.raises(ValueError, match="positive"):
        CTDDPG("MlpPolicy", env, dt=0.0)
    with pytest.raises(ValueError, match="SequenceReplayBuffer"):
        from stable_baselines3.common.buffers import ReplayBuffer

        CTDDPG("MlpPolicy", env, replay_buffer_class=ReplayBuffer)
    for algorithm in (CTDDPG, DAU, CTSPG):  # the discount is a rate here: the message converts SB3's gamma
        with pytest.raises(TypeError, match=r"takes no gamma.*gamma=0\.99 at h=0\.01 s is discount_rate=1\.005"):
            algorithm("MlpPolicy", env, gamma=0.99, dt=0.01)


def test_explicit_dt_overrides_env():
    env = make_vec_env("sb3_ct/ModelAgnosticLQ-v0", n_envs=1, env_kwargs=dict(h=0.05))
    with pytest.warns(UserWarning, match="the env's step size is dt=0.05"):
        assert CTDDPG("MlpPolicy", env, dt=0.1, policy_kwargs=dict(net_arch=[8])).dt == 0.1
    assert CTDDPG("MlpPolicy", NoDtEnv(), dt=0.1, policy_kwargs=dict(net_arch=[8])).dt == 0.1


def test_package_exports():
    assert sb3_ct.__version__
    assert sb3_ct.SequenceReplayBuffer is not None


def test_integral_return_callback_keeps_every_episode_and_ignores_vecnormalize(tiny_kwargs):
    from sb3_ct.common.callbacks import IntegralReturnCallback

    # 256 paths of 5 steps end together: all 256 x 2 episodes are recorded, none dropped
    raw = LQVecEnv(num_envs=256, h=0.2, seed=0, **MODEL_AGNOSTIC)
    model = CTDDPG("MlpPolicy", VecNormalize(raw, gamma=0.9), **tiny_kwargs)
    recorder = IntegralReturnCallback()
    model.learn(256 * 10, callback=recorder)
    assert len(recorder.episodes) == 512 == model.n_integral_episodes
    assert [episode["episode"] for episode in recorder.episodes] == list(range(1, 513))
    # the scores are of the env's own rewards, not the normalized ones the algorithm trains on
    plain = np.array([episode["plain_return"] for episode in recorder.episodes])
    undiscounted = np.array([episode["undiscounted_return"] for episode in recorder.episodes])
    assert np.all(plain < 0) and np.all(undiscounted < 0)
    assert {episode["length"] for episode in recorder.episodes} == {5}
    logged = model.ep_integral_buffer[-1]
    assert logged["integral_return"] == recorder.episodes[-1]["integral_return"]


def test_integral_return_callback_scores_sb3_algorithms_the_same_way():
    from stable_baselines3 import DDPG

    from sb3_ct.common.callbacks import IntegralReturnCallback
    from sb3_ct.common.integral_return import VecIntegralReturn

    env = make_vec_env("sb3_ct/ModelAgnosticLQ-v0", n_envs=2, env_kwargs=dict(h=0.05))
    with pytest.raises(TypeError, match="wrap it first"):
        DDPG("MlpPolicy", env, learning_starts=10).learn(10, callback=IntegralReturnCallback())
    model = DDPG("MlpPolicy", VecIntegralReturn(env, dt=0.05, discount_rate=0.0), learning_starts=10)
    recorder = IntegralReturnCallback()
    model.learn(100, callback=recorder)
    assert len(recorder.episodes) == 4  # 100 steps = 50 per env: 2 episodes of 20 steps each
    episode = recorder.episodes[0]
    assert episode["undiscounted_return"] == pytest.approx(episode["integral_return"])  # discount_rate 0


@pytest.mark.parametrize("algorithm", [CTDDPG, DAU, CTSPG])
def test_adam_is_fused_unless_the_user_chooses_its_implementation(algorithm):
    model = algorithm("MlpPolicy", "sb3_ct/Pendulum-v1", policy_kwargs=dict(net_arch=[8]))
    assert model.actor.optimizer.defaults["fused"] and model.critic.optimizer.defaults["fused"]
    foreach = dict(net_arch=[8], optimizer_kwargs=dict(foreach=True))
    chosen = algorithm("MlpPolicy", "sb3_ct/Pendulum-v1", policy_kwargs=foreach)
    assert chosen.actor.optimizer.defaults["foreach"] and not chosen.actor.optimizer.defaults["fused"]
    other = algorithm("MlpPolicy", "sb3_ct/Pendulum-v1", policy_kwargs=dict(net_arch=[8], optimizer_class=th.optim.RMSprop))
    assert isinstance(other.critic.optimizer, th.optim.RMSprop)


def test_fused_adam_makes_the_default_update():
    th.manual_seed(0)
    net = th.nn.Sequential(th.nn.Linear(3, 16), th.nn.ReLU(), th.nn.Linear(16, 1))
    twin, initial = copy.deepcopy(net), copy.deepcopy(net)
    fused = make_optimizer(th.optim.Adam, net.parameters(), 1e-2, {})
    default = th.optim.Adam(twin.parameters(), lr=1e-2)
    assert fused.defaults["fused"]
    inputs = th.randn(64, 3)
    for _ in range(5):
        for network, optimizer in ((net, fused), (twin, default)):
            optimizer.zero_grad()
            (network(inputs) ** 2).mean().backward()
            optimizer.step()
    for parameter, reference in zip(net.parameters(), twin.parameters(), strict=True):
        assert th.allclose(parameter, reference, atol=1e-6)
    assert not th.allclose(net[0].weight, initial[0].weight, atol=1e-3)  # the updates moved the weights


def test_demo_writes_its_model_table_and_curve(tmp_path, capsys):
    from sb3_ct.experiments import demo

    demo.main(["--output-dir", str(tmp_path), "--timesteps", "2000", "--no-progress-bar"])
    assert {"ctddpg_lq.zip", "episodes.csv", "learning_curve.png"} <= {path.name for path in tmp_path.iterdir()}
    out = capsys.readouterr().out
    assert "exact optimum J* = 0.0000" in out
    # pinned: a change of a default, of the noise's draws or of the optimizer moves it (the discount's following the
    # env's stated rate moved the full demo from -0.0017 to -0.0110, and this run from -1.93 to -3.09)
    learned = float(out.split("learned policy: ")[1].split()[0])
    assert learned == pytest.approx(-3.0885, abs=0.005)
    assert isinstance(CTDDPG.load(tmp_path / "ctddpg_lq.zip").actor.mu[1], th.nn.SiLU)


def test_the_discount_rate_follows_the_env_that_states_one(tmp_path):
    kwargs = dict(learning_starts=20, batch_size=16, policy_kwargs=dict(net_arch=[8]))
    lq = gym.make("sb3_ct/LQ-v0", beta=0.5, h=0.1)
    model = CTDDPG("MlpPolicy", lq, **kwargs)
    assert model.discount_rate == 0.5 and model.gamma == pytest.approx(np.exp(-0.5 * 0.1))
    assert CTDDPG("MlpPolicy", gym.make("sb3_ct/Pendulum-v1"), **kwargs).discount_rate == 0.8  # states none: the paper's
    assert DAU("MlpPolicy", lq, discount_rate=0.5, **kwargs).discount_rate == 0.5  # the same rate, given: fine
    for algorithm in ALGORITHMS:  # another rate than the env's is another objective: refused, naming both
        with pytest.raises(ValueError, match=r"discount_rate=0\.8, but the env states its own discount rate 0\.5"):
            algorithm("MlpPolicy", lq, discount_rate=0.8, **kwargs)
    # set_env and load follow a new env's rate, as they follow its h
    model.set_env(gym.make("sb3_ct/LQ-v0", beta=0.2, h=0.1))
    assert model.discount_rate == 0.2 and model.gamma == pytest.approx(np.exp(-0.2 * 0.1))
    model.save(tmp_path / "model")
    loaded = CTDDPG.load(tmp_path / "model", env=gym.make("sb3_ct/LQ-v0", beta=1.0, h=0.05))
    assert loaded.discount_rate == 1.0 and loaded.gamma == pytest.approx(np.exp(-1.0 * 0.05))
    loaded.learn(40)
    assert loaded.get_env().discount_rate == 1.0  # the integral returns are recorded with it
    # an explicit rate stays, and a new env that states another is refused
    explicit = CTDDPG("MlpPolicy", lq, discount_rate=0.5, **kwargs)
    with pytest.raises(ValueError, match=r"discount_rate=0\.5, but the env states its own discount rate 0\.2"):
        explicit.set_env(gym.make("sb3_ct/LQ-v0", beta=0.2, h=0.1))
    explicit.save(tmp_path / "explicit")
    with pytest.raises(ValueError, match=r"discount rate 0\.2"):
        CTDDPG.load(tmp_path / "explicit", env=gym.make("sb3_ct/LQ-v0", beta=0.2, h=0.1))
    assert CTDDPG.load(tmp_path / "explicit", env=gym.make("sb3_ct/LQ-v0", beta=0.2), discount_rate=0.2).discount_rate == 0.2


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_a_run_that_ends_before_the_actors_first_update_warns(algorithm):
    kwargs = dict(batch_size=16, policy_kwargs=dict(net_arch=[8]), critic_warmup_steps=500)
    model = algorithm("MlpPolicy", "sb3_ct/Pendulum-v1", learning_starts=100, **kwargs)
    parameters = [p.detach().clone() for p in model.actor.parameters()]
    with pytest.warns(UserWarning, match=r"before the actor's first update.*ran 300 gradient steps.*critic_warmup_steps=500"):
        model.learn(400)
    assert model.actor_updates == 0
    assert all(th.equal(p, q) for p, q in zip(parameters, model.actor.parameters(), strict=True))  # the initial policy
    # no gradient step at all (learning_starts beyond the run) says so
    idle = algorithm("MlpPolicy", "sb3_ct/Pendulum-v1", learning_starts=1000, **kwargs)
    with pytest.warns(UserWarning, match=r"ran no gradient step in 200 timesteps \(learning_starts=1000"):
        idle.learn(200)
    # no gradient step per update, with no warm-up at all
    idle = algorithm("MlpPolicy", "sb3_ct/Pendulum-v1", learning_starts=20, batch_size=16, critic_warmup_steps=0,
                     gradient_steps=0, policy_kwargs=dict(net_arch=[8]))
    with pytest.warns(UserWarning, match=r"ran no gradient step in 200 timesteps .*gradient_steps >= 1 \(0 makes no update"):
        idle.learn(200)
    # once the actor has moved, nothing is said
    model.critic_warmup_steps = 0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        model.learn(30, reset_num_timesteps=False)
    assert model.actor_updates > 0
