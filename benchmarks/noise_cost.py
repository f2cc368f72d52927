"""
What a force noise costs a trained policy: the deterministic policy of a saved model scored on its task at a chosen
``h`` and several noise levels, to choose the ``sigma`` of the robotic sweep's noisy setting (docs/results.md).

    python benchmarks/noise_cost.py results/mujoco_cpu/runs/td3_sb3_ct-HalfCheetah-v5_h0.05_sigma0_seed0/model.zip \
        --algo td3 --env sb3_ct/HalfCheetah-v5 --h 0.01 --sigmas 0 0.5 1 2 4 --episodes 4

Prints, per ``sigma``, the undiscounted integral return (mean and std over episodes) and its share of the
noiseless return. The noise is ``--noise-scaling`` (default ``brownian``: ``sigma^2`` per second at any ``h``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np
import pandas as pd

import sb3_ct  # noqa: F401  (registers the envs)
from sb3_ct.common.evaluation import evaluate_integral_return
from sb3_ct.zoo.registration import ALGORITHMS


def load(path: Path, algo: str):
    if algo in ALGORITHMS:
        return ALGORITHMS[algo].load(path)
    import stable_baselines3

    return getattr(stable_baselines3, algo.upper()).load(path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("model", type=Path)
    parser.add_argument("--algo", required=True, help="ctddpg, dau, ctspg, or an SB3 algorithm (td3, ddpg, sac)")
    parser.add_argument("--env", required=True)
    parser.add_argument("--h", type=float, default=None, help="step size in seconds (default: the task's)")
    parser.add_argument("--sigmas", type=float, nargs="+", default=[0.0, 0.5, 1.0, 2.0, 4.0])
    parser.add_argument("--noise-scaling", default="brownian", choices=["brownian", "per_step"])
    parser.add_argument("--episodes", type=int, default=4)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    model = load(args.model, args.algo)
    rows = []
    for sigma in args.sigmas:
        kwargs = dict(sigma=sigma, noise_scaling=args.noise_scaling, **({} if args.h is None else dict(h=args.h)))
        env = gym.make(args.env, **kwargs)
        env.reset(seed=args.seed)
        episodes = evaluate_integral_return(model, env, n_eval_episodes=args.episodes, return_episode_returns=True)
        returns = np.array([episode["undiscounted_return"] for episode in episodes])
        rows.append(dict(sigma=sigma, undiscounted_mean=returns.mean(), undiscounted_std=returns.std()))
        env.close()
    table = pd.DataFrame(rows)
    table["share_of_noiseless"] = table["undiscounted_mean"] / table["undiscounted_mean"].iloc[0]
    print(table.to_string(index=False, float_format=lambda value: f"{value:.3f}"))


if __name__ == "__main__":
    main()
