"""
Noise-to-signal ratio (NSR) of the value network's stochastic gradient as h shrinks (paper Figure 5).

    python benchmarks/nsr.py [--seeds 0 1 2] [--step-sizes 0.05 0.02 0.01 0.005 0.002 0.001 0.0005] [--output results/nsr]
    python benchmarks/nsr.py --mode training [--seconds 100] [--step-sizes 0.05 0.01 0.002]

``--mode snapshot`` (default) measures what Theorems 4.2 and 4.3 are about, the gradient at one network with the
same ``V`` on both sides of the residual: CT-DDPG is trained on the Pendulum with Brownian force noise at
``--train-h`` (0.01) and frozen at three points of its training (a quarter, half, all of it). For every
snapshot and step size ``h``, the snapshot's policy (with its exploration noise) collects ``--collect-seconds``
of physical time per env at that ``h`` without learning, and for each estimator, with one fixed window length
per estimate and the target synced to the online value network, ``--n-batches`` minibatch semi-gradients
(256 windows each) give NSR = mean squared deviation / squared norm of their mean. Estimators: ``L = 1``
(DAU's one-step target), ``L = 6`` steps (the mean of the paper's ``L ~ U[2, 10]``) and ``L h = 0.1`` s (Theorem
4.3's regime). The networks are the same for all three, so only the estimator differs. Writes ``nsr.csv``
and ``nsr.png`` (NSR against ``h``, a panel per snapshot, mean and spread of ``log10 NSR`` over seeds).

``--mode training`` is the earlier measurement during training, against the lagged Polyak target, with ``L``
drawn per minibatch: DAU, CT-DDPG with ``L ~ U[2, 10]`` and with ``window_time`` trained at each ``h`` for the same
physical time per env and one gradient step per 0.05 s of physical time; ``GradientNoiseRatioCallback``
estimates the NSR every ``--estimates-every`` physical seconds (``nsr_history.csv``, ``nsr_history.png``). Its
signal is mostly how far the network trails its target, which does not shrink with ``h``.
"""

from __future__ import annotations

import argparse
import copy
import time
from pathlib import Path
from typing import Any

import pandas as pd
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env

from sb3_ct import CTDDPG, DAU
from sb3_ct.common.callbacks import (
    GradientNoiseRatioCallback,
    gradient_signal_and_noise,
    noise_to_signal_ratio,
    value_gradient_samples,
)
from sb3_ct.common.timing import steps_of_duration
from sb3_ct.experiments.plotting import plot_nsr, plot_nsr_by_step_size

NATIVE_H = 0.05
N_ENVS = 8
SNAPSHOT_FRACTIONS = (0.25, 0.5, 1.0)


def pendulum(h: float, sigma: float, seed: int):
    return make_vec_env(
        "sb3_ct/Pendulum-v1", n_envs=N_ENVS, seed=seed, env_kwargs=dict(h=h, sigma=sigma, noise_scaling="brownian")
    )


class Snapshots(BaseCallback):
    """Copies of the policy's networks at the given fractions of the training steps."""

    def __init__(self, total_timesteps: int, fractions: tuple[float, ...] = SNAPSHOT_FRACTIONS):
        super().__init__()
        self.due = [round(fraction * total_timesteps) for fraction in fractions]
        self.states: list[dict] = []

    def _on_step(self) -> bool:
        if self.due and self.num_timesteps >= self.due[0]:
            self.due.pop(0)
            self.states.append(copy.deepcopy(self.model.policy.state_dict()))
        return True

    def _on_training_end(self) -> None:
        if self.due:  # the last fraction is the end of training
            self.states.append(copy.deepcopy(self.model.policy.state_dict()))


def estimators(h: float) -> dict[str, int]:
    return {"DAU (L = 1)": 1, "CT-DDPG, L = 6": 6, "CT-DDPG, L h = 0.1 s": steps_of_duration(0.1, h)}


def snapshot_nsr(seed: int, args: argparse.Namespace) -> list[dict]:
    """Train at ``--train-h``, then measure every estimator at every ``h`` on each frozen snapshot."""
    # every later step of a window evaluated, pinned (CT-DDPG's default, the paper's estimator, and how
    # docs/results.md's figures were made): a draw, as Pendulum's zoo entry has, adds its own variance to the ratio
    kwargs: dict[str, Any] = dict(
        learning_rate=3e-3, batch_size=256, policy_kwargs=dict(net_arch=[64, 64]), later_step_samples=None, seed=seed
    )
    train_h = args.train_h
    model = CTDDPG(
        "MlpPolicy",
        pendulum(train_h, args.sigma, seed),
        learning_starts=round(12.5 / train_h) * N_ENVS,
        train_freq=steps_of_duration(NATIVE_H, train_h),
        **kwargs,
    )
    total = round(args.train_seconds / train_h) * N_ENVS
    snapshots = Snapshots(total)
    model.learn(total, callback=snapshots)
    rows = []
    for h in args.step_sizes:
        # gradient_steps=0: the snapshot's policy and its exploration noise collect data, nothing learns
        probe = CTDDPG("MlpPolicy", pendulum(h, args.sigma, seed + 1000), learning_starts=0, gradient_steps=0, **kwargs)
        for index, state in enumerate(snapshots.states):
            probe.policy.load_state_dict(state)
            probe.replay_buffer.reset()
            probe.learn(round(args.collect_seconds / h) * N_ENVS)
            for estimator, window_length in estimators(h).items():
                gradients = value_gradient_samples(probe, args.n_batches, 256, window_length=window_length, synced_target=True)
                signal, noise = gradient_signal_and_noise(gradients)
                rows.append(
                    dict(
                        seed=seed,
                        snapshot=index,
                        training_fraction=SNAPSHOT_FRACTIONS[index],
                        h=h,
                        estimator=estimator,
                        window_length=window_length,
                        nsr=noise_to_signal_ratio(gradients),
                        mean_gradient_norm=signal**0.5,
                        noise=noise,
                    )
                )
            print(
                f"seed {seed} snapshot {index} h={h:g}: " + ", ".join(f"{r['estimator']} {r['nsr']:.3g}" for r in rows[-3:]),
                flush=True,
            )
    return rows


def train_one(name: str, h: float, args: argparse.Namespace) -> pd.DataFrame:
    """Train one algorithm at one step size and return its NSR history (``--mode training``)."""
    env = pendulum(h, args.sigma, args.seed)
    common = dict(
        learning_rate=3e-3,
        batch_size=256,
        learning_starts=1000,
        train_freq=steps_of_duration(NATIVE_H, h),
        policy_kwargs=dict(net_arch=[64, 64]),
        seed=args.seed,
    )
    if name == "DAU":
        model: CTDDPG = DAU("MlpPolicy", env, **common)
    elif name == "CT-DDPG, L~U[2,10]":
        model = CTDDPG("MlpPolicy", env, window_length=(2, 10), later_step_samples=None, **common)
    else:  # every later step evaluated, as in snapshot mode
        model = CTDDPG("MlpPolicy", env, window_time=args.window_time, later_step_samples=None, **common)
    vector_steps_per_estimate = steps_of_duration(args.estimates_every, h)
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
    parser.add_argument("--mode", choices=["snapshot", "training"], default="snapshot")
    parser.add_argument("--step-sizes", type=float, nargs="+", default=None, help="h values (default: per mode)")
    parser.add_argument("--sigma", type=float, default=1.0, help="Brownian force noise of the Pendulum")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="snapshot mode")
    parser.add_argument("--train-h", type=float, default=0.01, help="snapshot mode: the step size trained at")
    parser.add_argument("--train-seconds", type=float, default=100.0, help="snapshot mode: physical seconds per env")
    parser.add_argument("--collect-seconds", type=float, default=20.0, help="snapshot mode: data per env and h")
    parser.add_argument("--n-batches", type=int, default=32, help="snapshot mode: minibatch gradients per estimate")
    parser.add_argument("--seconds", type=float, default=100.0, help="training mode: physical seconds per env")
    parser.add_argument("--window-time", type=float, default=0.1, help="training mode: the fixed-duration window")
    parser.add_argument("--estimates-every", type=float, default=2.0, help="training mode: seconds between estimates")
    parser.add_argument("--seed", type=int, default=0, help="training mode")
    parser.add_argument("--output", type=Path, default=Path("results/nsr"))
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    args.output.mkdir(parents=True, exist_ok=True)
    if args.mode == "snapshot":
        args.step_sizes = args.step_sizes or [0.05, 0.02, 0.01, 0.005, 0.002, 0.001, 0.0005]
        table = pd.DataFrame([row for seed in args.seeds for row in snapshot_nsr(seed, args)])
        table.to_csv(args.output / "nsr.csv", index=False)
        plot_nsr_by_step_size(table, args.output / "nsr.png")
        print("\nNSR of the value gradient at frozen snapshots, target synced (median over seeds)")
        for fraction, snapshot in table.groupby("training_fraction"):
            print(f"\nsnapshot after {fraction:.0%} of training (rows: estimator, columns: h)")
            summary = snapshot.groupby(["estimator", "h"], sort=False)["nsr"].median().unstack("h")
            print(summary.to_string(float_format=lambda value: f"{value:.3g}"))
        return
    args.step_sizes = args.step_sizes or [0.05, 0.01, 0.002]
    names = ("DAU", "CT-DDPG, L~U[2,10]", f"CT-DDPG, Lh={args.window_time:g}s")
    history = pd.concat([train_one(name, h, args) for h in args.step_sizes for name in names], ignore_index=True)
    history.to_csv(args.output / "nsr_history.csv", index=False)
    plot_nsr(history, args.output / "nsr_history.png", x="seconds")
    late = history[history["seconds"] >= args.seconds / 2]
    table = late.groupby(["algorithm", "h"], sort=False)["nsr_sample"].median().unstack("h")
    print("\nMedian NSR of the value gradient over the second half of training (rows: algorithm, columns: h)")
    print(table.to_string(float_format=lambda value: f"{value:.3g}"))


if __name__ == "__main__":
    main()
