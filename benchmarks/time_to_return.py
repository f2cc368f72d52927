"""
Time to a good policy: CT-DDPG (its defaults) against SB3's DDPG and n-step DDPG, run side by side.

    python benchmarks/time_to_return.py [--seeds 0 1 2] [--n-jobs 2] [--output results/time_to_return]

Pendulum at ``h = 0.01`` with a ``brownian`` force noise (``sigma = 1``), 400 physical seconds per env, the
settings of ``sweeps/robustness.yml`` at that step size; every run is a sweep cell (one torch thread per
process, ``--n-jobs`` of them at a time, so all algorithms share the machine alike). Prints, per algorithm,
how many seeds reach a moving-average integral return of ``--threshold`` (-5.0), and the median wall seconds
and physical seconds of experience (env steps over all envs times ``h``) until they first do, with their
ratio to n-step DDPG's. The raw episodes go to ``<output>/results.csv``; a rerun skips finished cells.

The wall time to a threshold is noisy on a shared machine (the cells that happen to run together share its
cores): the same command has given CT-DDPG 0.92x to 1.92x n-step DDPG's wall time with the same learning curves.
So the script then times each algorithm's seed-0 model side by side in this process, ``--repeats`` rounds of
``model.learn(--interleaved-steps)`` in turn (default 112,000 env steps: the 1120 s of experience both need), and
prints the median wall seconds and their ratio: the wall-time ratio at equal experience, measured alike.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from sb3_ct.experiments.plotting import robustness
from sb3_ct.experiments.sweep import Cell, SweepSpec, build_cell, collect, run_local

BASELINE = "ddpg_nstep"


def spec(seeds: list[int]) -> SweepSpec:
    return SweepSpec.from_dict(
        {
            "name": "time_to_return",
            "tasks": ["sb3_ct/Pendulum-v1"],
            "step_sizes": ["x0.2"],  # h = 0.01 s
            "noise_levels": [1.0],
            "noise_scaling": "brownian",
            "algorithms": ["ctddpg", "ddpg", BASELINE],
            "seeds": seeds,
            "budget": {"seconds": 400},
            "n_step": 5,
            "step_size_hyperparams": {"x0.2": {"train_freq": 5, "learning_starts": 10000}},
        },
        source="benchmarks/time_to_return.py",
    )


def side_by_side_wall_seconds(spec: SweepSpec, output: Path, env_steps: int, repeats: int) -> dict[str, float]:
    """Median wall seconds of ``model.learn(env_steps)`` of each algorithm's first cell, the algorithms timed in turn."""
    first: dict[str, Cell] = {}
    for cell in spec.cells:
        first.setdefault(cell.algorithm, cell)
    seconds: dict[str, list[float]] = {algorithm: [] for algorithm in first}
    for _ in range(repeats):
        for algorithm, cell in first.items():
            model, _, _ = build_cell(cell, spec, output / "side_by_side")
            start = time.perf_counter()
            model.learn(env_steps)
            seconds[algorithm].append(time.perf_counter() - start)
    return {algorithm: statistics.median(values) for algorithm, values in seconds.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--n-jobs", type=int, default=2)
    parser.add_argument("--threshold", type=float, default=-5.0)
    parser.add_argument("--output", type=Path, default=Path("results/time_to_return"))
    parser.add_argument("--interleaved-steps", type=int, default=112_000, help="env steps of the side-by-side timing")
    parser.add_argument("--repeats", type=int, default=2, help="rounds of the side-by-side timing (0: none)")
    args = parser.parse_args()
    args.output.mkdir(parents=True, exist_ok=True)
    run_local(spec(args.seeds), args.output, args.n_jobs)
    table = collect(args.output)
    summary = robustness(table, args.threshold).set_index("algorithm")
    baseline = summary.loc[BASELINE]
    print(f"\nPendulum, h = 0.01, brownian noise sigma = 1, seeds {args.seeds}: time to a moving average of {args.threshold}")
    print(f"{'':12s}{'reached':>9s}{'wall s':>9s}{'x n-step':>10s}{'physical s':>12s}{'x n-step':>10s}{'final':>8s}")
    for algorithm, row in summary.iterrows():
        print(
            f"{algorithm:12s}{int(row['reached']):>5d}/{int(row['n']):<3d}{row['wall_seconds']:9.0f}"
            f"{row['wall_seconds'] / baseline['wall_seconds']:10.2f}{row['experience_seconds']:12.0f}"
            f"{row['experience_seconds'] / baseline['experience_seconds']:10.2f}{row['mean']:8.2f}"
        )
    if args.repeats > 0:
        seconds = side_by_side_wall_seconds(spec(args.seeds[:1]), args.output, args.interleaved_steps, args.repeats)
        print(f"\nside by side in one process, median of {args.repeats}: wall seconds of {args.interleaved_steps} env steps")
        for algorithm, value in seconds.items():
            print(f"{algorithm:12s}{value:9.1f}{value / seconds[BASELINE]:10.2f}")
    print("target: CT-DDPG's wall seconds no more than n-step DDPG's (stretch: half), every seed reaching it")


if __name__ == "__main__":
    main()
