"""
Throughput of CT-DDPG against SB3's DDPG, measured side by side in one process.

    python benchmarks/throughput.py [--env sb3_ct/HalfCheetah-v5] [--hidden 400] [--threads 1 2]

Prints:
- env steps per second while collecting (policy inference + env step + buffer write), both algorithms;
- seconds per gradient step at batch 256 (CT-DDPG with L drawn from [2, 10], each advantage estimator, and the
  default ``"window_start"`` also with 2 of each window's later steps drawn for its target), and its ratio to DDPG's;
- milliseconds to sample 256 windows of 10 from a SequenceReplayBuffer of 1M transitions;
- path-steps per second of LQVecEnv with N = 256 paths at h = 1e-5.

Timings are medians over repeats; the machine is shared, so only the ratios measured here together mean much.
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import DDPG
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.preprocessing import get_action_dim

import sb3_ct  # noqa: F401
from sb3_ct import CTDDPG, SequenceReplayBuffer
from sb3_ct.common.martingale import ADVANTAGE_GRADIENTS
from sb3_ct.envs import LQVecEnv
from sb3_ct.envs.lq import MODEL_AGNOSTIC


def median_time(function, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def make_models(env_id: str, hidden: int, fill_steps: int):
    """
    SB3's DDPG and CT-DDPG with each of its advantage estimators (``advantage_gradient``), same networks; the
    default ``"window_start"`` also with 2 of a window's later steps drawn for its target (Pendulum's entry).
    """
    common: dict[str, Any] = dict(batch_size=256, learning_starts=fill_steps + 1, seed=0, buffer_size=100_000)
    # no critic warm-up: every timed step has its actor step, as after the first 500 of a run (with the
    # warm-up the few hundred steps timed here were all critic-only, about four fifths of a full step's cost)
    ct_common: dict[str, Any] = dict(common, critic_warmup_steps=0)
    settings: dict[str, dict[str, Any]] = {estimator: dict(advantage_gradient=estimator) for estimator in ADVANTAGE_GRADIENTS}
    settings["window_start, 2 later steps"] = dict(advantage_gradient="window_start", later_step_samples=2)
    models: dict[str, CTDDPG | DDPG] = {}
    for name, estimator_settings in settings.items():
        models[f"CTDDPG {name}"] = CTDDPG(
            "MlpPolicy",
            env_id,
            policy_kwargs=dict(net_arch=[hidden, hidden]),
            window_length=(2, 10),
            **estimator_settings,
            **ct_common,
        )
    n_actions = get_action_dim(models["CTDDPG window_start"].action_space)
    models["DDPG"] = DDPG(
        "MlpPolicy",
        env_id,
        policy_kwargs=dict(net_arch=[hidden, hidden]),
        action_noise=NormalActionNoise(np.zeros(n_actions), 0.1 * np.ones(n_actions)),
        **common,
    )
    return models


def benchmark_algorithms(env_id: str, hidden: int, fill_steps: int, gradient_steps: int, repeats: int) -> None:
    models = make_models(env_id, hidden, fill_steps)
    collect_rate = {}
    for name, model in models.items():
        # learning_starts > fill_steps: pure collection, no gradient step
        seconds = median_time(lambda m=model: m.learn(fill_steps, reset_num_timesteps=False), 1)
        collect_rate[name] = fill_steps / seconds
    step_time: dict[str, list[float]] = {name: [] for name in models}
    for repeat in range(repeats):  # interleaved, so both see the same machine load
        for name, model in models.items():
            model.train(gradient_steps=2, batch_size=256)  # warm-up
            np.random.seed(repeat)  # the same window lengths for every version of the code
            step_time[name].append(median_time(lambda m=model: m.train(gradient_steps=gradient_steps, batch_size=256), 1))
    per_step = {name: statistics.median(times) / gradient_steps for name, times in step_time.items()}
    print(f"\n== {env_id}, hidden {hidden}, batch 256, CT-DDPG L ~ U[2, 10], torch threads {th.get_num_threads()} ==")
    print(f"{'':36s}{'env steps/s':>14s}{'ms / gradient step':>22s}{'x DDPG':>10s}")
    for name in models:
        ratio = per_step[name] / per_step["DDPG"]
        print(f"{name:36s}{collect_rate[name]:14.0f}{per_step[name] * 1e3:22.2f}{ratio:10.2f}")
    print("target: the default estimator (window_start) <= 3x DDPG's gradient step (stretch 2.5x)")


def benchmark_window_sampling(n_transitions: int, obs_dim: int, repeats: int) -> None:
    observation_space = spaces.Box(-np.inf, np.inf, shape=(obs_dim,), dtype=np.float32)
    action_space = spaces.Box(-1, 1, shape=(6,), dtype=np.float32)
    n_envs = 8
    buffer = SequenceReplayBuffer(n_transitions, observation_space, action_space, device="cpu", n_envs=n_envs)
    rng = np.random.default_rng(0)
    size = buffer.buffer_size
    buffer.observations[:] = rng.standard_normal(buffer.observations.shape, dtype=np.float32)
    buffer.next_observations[:] = buffer.observations
    buffer.dones[999::1000] = 1.0
    buffer.timeouts[999::1000] = 1.0
    buffer.pos, buffer.full = 0, True
    assert size * n_envs == n_transitions
    buffer.sample_windows(256, 10)
    seconds = median_time(lambda: buffer.sample_windows(256, 10), repeats)
    print(f"\n== SequenceReplayBuffer, {n_transitions:,} transitions, obs dim {obs_dim} ==")
    print(f"sample 256 windows of 10: {seconds * 1e3:.3f} ms (target < 1 ms)")


def benchmark_lq_vec_env(n_paths: int, h: float, n_steps: int) -> None:
    env = LQVecEnv(num_envs=n_paths, h=h, seed=0, **MODEL_AGNOSTIC)
    env.reset()
    actions = np.zeros((n_paths, 1), dtype=np.float32)

    def run():
        for _ in range(n_steps):
            env.step(actions)

    seconds = median_time(run, 3)
    rate = n_paths * n_steps / seconds
    print(f"\n== LQVecEnv, N = {n_paths}, h = {h} ==")
    print(f"{rate / 1e6:.2f}M path-steps per second (target >= 1M)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="sb3_ct/HalfCheetah-v5")
    parser.add_argument("--hidden", type=int, default=400)
    parser.add_argument("--fill-steps", type=int, default=3000)
    parser.add_argument("--gradient-steps", type=int, default=50)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument(
        "--threads", type=int, nargs="+", default=[1, 2], help="torch thread counts to measure the algorithms with"
    )
    parser.add_argument("--buffer-transitions", type=int, default=1_000_000)
    args = parser.parse_args()
    for threads in args.threads:
        th.set_num_threads(threads)
        benchmark_algorithms(args.env, args.hidden, args.fill_steps, args.gradient_steps, args.repeats)
    th.set_num_threads(1)
    benchmark_window_sampling(args.buffer_transitions, obs_dim=20, repeats=50)
    benchmark_lq_vec_env(256, 1e-5, 2000)


if __name__ == "__main__":
    main()
