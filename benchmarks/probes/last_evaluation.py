"""
Is a sweep cell's last evaluation honest? Train one cell of a sweep file as the sweep does (same entry, overrides,
evaluations), for a chosen budget, save the model at every evaluation (and every ``--fine-every`` seconds over the
last ``--fine-span`` seconds), then score each checkpoint afresh on a new env with the cell's noise.

    python benchmarks/probes/last_evaluation.py sweeps/mujoco_learning_rate.yml --algorithm ddpg --h 0.01 \
        --sigma 2 --seed 0 --seconds 3300 --output results/last_evaluation

Writes ``<output>/checkpoints.csv``: one row per checkpoint with its env steps, physical seconds, the in-training
evaluation at that step (where there was one) and the fresh score (undiscounted, mean of ``--episodes``).
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import gymnasium as gym
import numpy as np
import pandas as pd
from stable_baselines3.common.callbacks import BaseCallback

import sb3_ct  # noqa: F401  (registers the envs)
from sb3_ct.common.callbacks import IntegralReturnCallback
from sb3_ct.common.evaluation import evaluate_integral_return
from sb3_ct.experiments.sweep import VARIANTS, SweepSpec, build_cell, evaluation_rows, select_cells
from sb3_ct.zoo.registration import ALGORITHMS


def load(path: Path, config: str):
    if config in ALGORITHMS:
        return ALGORITHMS[config].load(path)
    import stable_baselines3

    return getattr(stable_baselines3, config.upper()).load(path)


class Checkpoints(BaseCallback):
    """Save the model every ``every`` steps, and every ``fine_every`` steps from step ``fine_from`` on."""

    def __init__(self, folder: Path, every: int, fine_every: int, fine_from: int):
        super().__init__()
        self.folder, self.every, self.fine_every, self.fine_from = folder, every, fine_every, fine_from
        self.saved: list[int] = []

    def _on_step(self) -> bool:
        steps = self.num_timesteps
        if steps % self.every == 0 or (steps >= self.fine_from and steps % self.fine_every == 0):
            self.model.save(self.folder / f"step_{steps}.zip")
            self.saved.append(steps)
        return True


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("spec", type=Path)
    parser.add_argument("--algorithm", required=True)
    parser.add_argument("--h", type=float, required=True)
    parser.add_argument("--sigma", type=float, required=True)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--seconds", type=float, default=None, help="budget in physical seconds (default: the file's)")
    parser.add_argument("--every", type=float, default=None, help="seconds between evaluations (default: the file's)")
    parser.add_argument("--fine-every", type=float, default=30.0, help="seconds between the extra checkpoints")
    parser.add_argument("--fine-span", type=float, default=600.0, help="the last seconds that get extra checkpoints")
    parser.add_argument("--episodes", type=int, default=4, help="fresh episodes per checkpoint")
    parser.add_argument("--output", type=Path, default=Path("results/last_evaluation"))
    args = parser.parse_args()

    spec = SweepSpec.from_file(args.spec)
    if args.seconds is not None:
        spec = replace(spec, budget={"seconds": args.seconds})
    if args.every is not None:
        spec = replace(spec, evaluation={**spec.evaluation, "every_seconds": args.every})
    only = [f"algorithm={args.algorithm}", f"h={args.h}", f"sigma={args.sigma}", f"seed={args.seed}"]
    spec = select_cells(spec, only)
    if len(spec.cells) != 1:
        raise SystemExit(f"{only} selects {len(spec.cells)} cells of {args.spec}, not one")
    cell = spec.cells[0]
    args.output.mkdir(parents=True, exist_ok=True)
    model, callbacks, total = build_cell(cell, spec, args.output)
    every = round(spec.evaluation["every_seconds"] / cell.h)
    fine_every = round(args.fine_every / cell.h)
    checkpoints = Checkpoints(args.output / "checkpoints", every, fine_every, total - round(args.fine_span / cell.h))
    (args.output / "checkpoints").mkdir(exist_ok=True)
    model.learn(total, callback=[IntegralReturnCallback(), *callbacks, checkpoints])
    evaluations = {row["env_steps"]: row["undiscounted_return"] for row in evaluation_rows(callbacks)}

    config = VARIANTS[cell.algorithm][0] if cell.algorithm in VARIANTS else cell.algorithm
    rows = []
    for steps in checkpoints.saved:
        trained = load(args.output / "checkpoints" / f"step_{steps}.zip", config)
        env = gym.make(cell.task, h=cell.h, sigma=cell.sigma, noise_scaling=spec.noise_scaling)
        env.reset(seed=10_000 + steps)
        episodes = evaluate_integral_return(trained, env, n_eval_episodes=args.episodes, return_episode_returns=True)
        env.close()
        fresh = np.array([episode["undiscounted_return"] for episode in episodes])
        rows.append(
            dict(
                env_steps=steps,
                seconds=steps * cell.h,
                in_training=evaluations.get(steps, np.nan),
                fresh_mean=fresh.mean(),
                fresh_std=fresh.std(),
            )
        )
        print(rows[-1], flush=True)
    table = pd.DataFrame(rows)
    table.to_csv(args.output / "checkpoints.csv", index=False)
    print(table.to_string(index=False, float_format=lambda value: f"{value:.1f}"))


if __name__ == "__main__":
    main()
