"""
How closely any estimator can recover the model-aware LQ problem's gain from a given amount of data.

    python benchmarks/model_aware_gain_floor.py --replicates 200 --output docs/figures/model_aware_gain_floor.csv

On the model-aware problem (``dX = B a dt + D a dW``, true gain ``B / D^2 = 2.5``) every step of ``h`` carries the same
information about ``B`` whatever the action: ``dX / a = B dt + D dW``. With the diffusion known (its quadratic
variation gives ``D`` as ``h -> 0``), the Cramér-Rao bound on an unbiased estimate of the gain from ``P`` physical
seconds of data is ``sd >= 1 / (D sqrt(P))``, whatever the exploration: 0.11 for the 2,048 seconds of
``benchmarks/model_aware_gain.py``'s 128,000 vector steps (16 paths, ``h = 1e-3``).

A Monte-Carlo check simulates ``--replicates`` data sets of that benchmark's behaviour (16 paths, actions
``2.5 (w - x)`` plus Gaussian noise of ``--exploration-std`` env units, clipped to the action bound) and estimates the
gain on each by maximum likelihood (``B`` from ``dX / a``, ``D^2`` from the quadratic variation), at each budget of
``--episodes-per-path``; its sd is the bound's, and ``within_5pct`` is the share of data sets on which even this
estimator lands within 5 % of 2.5. A critic that learns ``V`` and the advantage from the same data can do no
better, short of a bias. (A fit given the exact ``V`` is no such floor: the exact ``V`` carries the answer, its
time slope is ``-B^2 / D^2``.)
"""

from __future__ import annotations

import argparse
import math

import numpy as np
import pandas as pd

from sb3_ct.envs.lq import MODEL_AWARE, LQProblem

PROBLEM = LQProblem(**MODEL_AWARE)
B, D, W = PROBLEM.B, PROBLEM.D, PROBLEM.w
TRUE_GAIN = B / D**2
PATHS = 16


def cramer_rao_sd(physical_seconds: float) -> float:
    """Lower bound on the sd of an unbiased estimate of ``B / D^2`` from this much data (``D`` known)."""
    return 1.0 / (D * math.sqrt(physical_seconds))


def maximum_likelihood_gains(
    rng: np.random.Generator, replicates: int, episodes: list[int], h: float, exploration_std: float, action_bound: float
) -> dict[int, np.ndarray]:
    """The gain's maximum-likelihood estimate on each of ``replicates`` data sets, after each number of ``episodes``."""
    steps_per_episode = round(PROBLEM.T / h)
    ratio_sum = np.zeros(replicates)  # sum of dX / a = B h + D sqrt(h) xi
    ratio_sq_sum = np.zeros(replicates)
    gains = {}
    for episode in range(1, max(episodes) + 1):
        x = rng.uniform(PROBLEM.x_low, PROBLEM.x_high, (replicates, PATHS))
        for _ in range(steps_per_episode):
            noise = exploration_std * rng.standard_normal(x.shape)
            action = np.clip(TRUE_GAIN * (W - x) + noise, -action_bound, action_bound)
            next_x = PROBLEM.euler_step(x, action, h, rng.standard_normal(x.shape))
            ratio = (next_x - x) / action  # an action of exactly 0 has probability 0
            ratio_sum += ratio.sum(axis=1)
            ratio_sq_sum += (ratio**2).sum(axis=1)
            x = next_x
        if episode in episodes:
            steps = episode * steps_per_episode * PATHS
            b_hat = ratio_sum / (steps * h)
            d2_hat = ratio_sq_sum / (steps * h) - b_hat**2 * h
            gains[episode] = b_hat / d2_hat
    return gains


def simulate(args: argparse.Namespace) -> pd.DataFrame:
    rng = np.random.default_rng(args.seed)
    all_gains = maximum_likelihood_gains(
        rng, args.replicates, args.episodes_per_path, args.h, args.exploration_std, args.action_bound
    )
    rows = []
    for episodes, gains in all_gains.items():
        physical_seconds = episodes * PATHS * PROBLEM.T
        rows.append(
            dict(
                episodes_per_path=episodes,
                physical_seconds=physical_seconds,
                replicates=args.replicates,
                mean=float(gains.mean()),
                sd=float(gains.std(ddof=1)),
                cramer_rao_sd=cramer_rao_sd(physical_seconds),
                within_5pct=float((np.abs(gains - TRUE_GAIN) <= 0.05 * TRUE_GAIN).mean()),
            )
        )
    return pd.DataFrame(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--h", type=float, default=1e-3)
    parser.add_argument(
        "--episodes-per-path",
        type=int,
        nargs="+",
        default=[32, 128, 256, 512],
        help="budgets to report, in episodes of each of the 16 paths (128 = model_aware_gain.py's 128,000 steps)",
    )
    parser.add_argument("--exploration-std", type=float, default=2.0, help="in env units (0.4 of the scaled box of 5)")
    parser.add_argument("--action-bound", type=float, default=5.0)
    parser.add_argument("--replicates", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--output", default=None)
    args = parser.parse_args()
    if min(args.episodes_per_path) < 1:
        raise ValueError(f"--episodes-per-path must be positive, got {args.episodes_per_path}.")
    table = simulate(args)
    print(table.to_string(index=False, float_format=lambda v: f"{v:.4f}"))
    if args.output:
        table.to_csv(args.output, index=False)


if __name__ == "__main__":
    main()
