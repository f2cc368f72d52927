"""
Noise-to-signal ratio of the value network's stochastic gradient during training (paper Figure 5).

    python benchmarks/nsr.py [--seconds 100] [--step-sizes 0.05 0.01 0.002] [--output results/nsr]

Trains DAU (``L = 1``), CT-DDPG with the paper's ``L ~ U[2, 10]`` and CT-DDPG with a window of fixed
duration (``window_time``, ``L h`` held fixed: Theorem 4.3's regime) on the Pendulum with Brownian force
noise at each step size, for the same physical time per env (so every ``h`` sees as many episodes) and
one gradient step per 0.05 s of physical time (``train_freq = 0.05 / h``), so every ``h`` gets as many
updates and the runs differ only in how finely the same time is cut. ``GradientNoiseRatioCallback``
estimates the NSR (variance over squared norm of the minibatch semi-gradient w.r.t. the value
parameters, 16 minibatches) every ``--estimates-every`` physical seconds. Writes ``nsr_history.csv`` and
``nsr.png`` to ``--output`` and prints the median NSR of the second half of training for each run.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import pandas as pd
import torch as th
from stable_baselines3.common.env_util import make_vec_env

from sb3_ct import CTDDPG, DAU
from sb3_ct.common.callbacks import GradientNoiseRatioCallback
from sb3_ct.experiments.plotting import plot_nsr

NATIVE_H = 0.05
N_ENVS = 8


def train_one(name: str, h: float, args: argparse.Namespace) -> pd.DataFrame:
    """Train one algorithm at one step size and return its NSR history."""
    env = make_vec_env(
        "sb3_ct/Pendulum-v1", n_envs=N_ENVS, seed=args.seed, env_kwargs=dict(h=h, sigma=args.sigma, noise_scaling="brownian")
    )
    common = dict(
        learning_rate=3e-3,
        batch_size=256,
        learning_starts=1000,
        train_freq=max(1, round(NATIVE_H / h)),
        policy_kwargs=dict(net_arch=[64, 64]),
        seed=args.seed,
    )
    if name == "DAU":
        model: CTDDPG = DAU("MlpPolicy", env, **common)
    elif name == "CT-DDPG, L~U[2,10]":
        model = CTDDPG("MlpPolicy", env, window_length=(2, 10), **common)
    else:
        model = CTDDPG("MlpPolicy", env, window_time=args.window_time, **common)
    vector_steps_per_estimate = max(1, round(args.estimates_every / h))
    callback = GradientNoiseRatioCallback(log_freq=vector_steps_per_estimate, n_batches=16)
    start = time.perf_counter()
    model.learn(round(args.seconds / h) * N_ENVS, callback=callback)
    print(f"{name:>24} h={h:g}: {len(callback.history)} estimates in {time.perf_counter() - start:.0f} s", flush=True)
    history = pd.DataFrame(callback.history, columns=["timesteps", "nsr_sample", "nsr"])
    history["seconds"] = history["timesteps"] / N_ENVS * h  # physical time per env
    history["algorithm"], history["h"] = name, h
    return history


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=100.0, help="physical seconds of training per env")
    parser.add_argument("--step-sizes", type=float, nargs="+", default=[0.05, 0.01, 0.002])
    parser.add_argument("--sigma", type=float, default=1.0, help="Brownian force noise of the Pendulum")
    parser.add_argument("--window-time", type=float, default=0.1, help="window duration of the fixed-duration CT-DDPG")
    parser.add_argument("--estimates-every", type=float, default=2.0, help="physical seconds between NSR estimates")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--output", type=Path, default=Path("results/nsr"))
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    names = ("DAU", "CT-DDPG, L~U[2,10]", f"CT-DDPG, Lh={args.window_time:g}s")
    history = pd.concat([train_one(name, h, args) for h in args.step_sizes for name in names], ignore_index=True)
    args.output.mkdir(parents=True, exist_ok=True)
    history.to_csv(args.output / "nsr_history.csv", index=False)
    plot_nsr(history, args.output / "nsr.png", x="seconds")
    late = history[history["seconds"] >= args.seconds / 2]
    table = late.groupby(["algorithm", "h"], sort=False)["nsr_sample"].median().unstack("h")
    print("\nMedian NSR of the value gradient over the second half of training (rows: algorithm, columns: h)")
    print(table.to_string(float_format=lambda value: f"{value:.3g}"))


if __name__ == "__main__":
    main()
