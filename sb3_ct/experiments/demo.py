"""
The package's main job in one command: train CT-DDPG on the paper's model-agnostic LQ problem.

    python -m sb3_ct.experiments.demo --output-dir demo_output

It trains with a progress bar, prints the integral return of the learned policy against the exact
optimum ``J* = 0``, and writes the model (``ctddpg_lq.zip``), the episode table (``episodes.csv``)
and the learning curve (``learning_curve.png``).
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

import pandas as pd
import torch as th
from stable_baselines3.common.env_util import make_vec_env

from sb3_ct import CTDDPG
from sb3_ct.common.callbacks import IntegralReturnCallback
from sb3_ct.common.evaluation import evaluate_integral_return
from sb3_ct.envs import LQVecEnv
from sb3_ct.envs.lq import MODEL_AGNOSTIC, LQProblem


def plot_learning_curve(episodes: pd.DataFrame, j_star: float, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    smooth = episodes["integral_return"].rolling(20, min_periods=1).mean()
    ax.plot(episodes["timesteps"], episodes["integral_return"], alpha=0.25, lw=0.8, label="episode")
    ax.plot(episodes["timesteps"], smooth, lw=2, label="moving average (20)")
    ax.axhline(j_star, color="k", ls="--", lw=1, label=f"exact optimum J* = {j_star:.3g}")
    ax.set_xlabel("env steps")
    ax.set_ylabel("integral return")
    ax.set_ylim(bottom=max(episodes["integral_return"].min(), j_star - 10))
    ax.set_title(title)
    ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--output-dir", type=Path, default=Path("demo_output"))
    parser.add_argument("--timesteps", type=int, default=16_000)
    parser.add_argument("--h", type=float, default=0.01, help="step size in seconds")
    parser.add_argument("--n-envs", type=int, default=8)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-progress-bar", action="store_true")
    parser.add_argument(
        "--num-threads", type=int, default=1, help="torch threads (default 1: the small networks run fastest on one)"
    )
    args = parser.parse_args(argv)
    if args.num_threads > 0:
        th.set_num_threads(args.num_threads)

    args.output_dir.mkdir(parents=True, exist_ok=True)
    env = make_vec_env("sb3_ct/ModelAgnosticLQ-v0", n_envs=args.n_envs, seed=args.seed, env_kwargs=dict(h=args.h))
    model = CTDDPG(
        "MlpPolicy",
        env,
        learning_rate=1e-3,
        gradient_steps=4,
        learning_starts=1000,
        seed=args.seed,
        # smooth networks, as the LQ entries of zoo_configs/ (a ReLU advantage is piecewise linear in the action)
        policy_kwargs=dict(net_arch=[32, 32], activation_fn=th.nn.SiLU),
    )
    recorder = IntegralReturnCallback()
    model.learn(args.timesteps, callback=recorder, progress_bar=not args.no_progress_bar)

    j_star = round(LQProblem(**MODEL_AGNOSTIC).optimal_value(), 10) + 0.0  # + 0.0 turns -0.0 into 0.0
    evaluation_paths = LQVecEnv(num_envs=2000, h=args.h, seed=12345, **MODEL_AGNOSTIC)
    mean, std = evaluate_integral_return(model, evaluation_paths, n_eval_episodes=evaluation_paths.num_envs)
    standard_error = std / math.sqrt(evaluation_paths.num_envs)
    model_path = args.output_dir / "ctddpg_lq.zip"
    model.save(model_path)
    episodes = pd.DataFrame(recorder.episodes)
    episodes.to_csv(args.output_dir / "episodes.csv", index=False)
    curve_path = args.output_dir / "learning_curve.png"
    plot_learning_curve(episodes, j_star, curve_path, f"CT-DDPG, model-agnostic LQ, h = {args.h}")

    print(f"Integral return of the learned policy: {mean:.4f} +- {standard_error:.4f} (exact optimum J* = {j_star:.4f})")
    print(f"Model: {os.fspath(model_path)}")
    print(f"Learning curve: {os.fspath(curve_path)}")


if __name__ == "__main__":
    main()
