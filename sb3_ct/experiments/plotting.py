"""
Figures of the paper from result tables (matplotlib).

    sb3-ct-plot results/cpu_small/results.csv --output results/cpu_small/figures

- :func:`plot_sweep`: one panel per task x (h, sigma), mean integral return against training
  episodes with a standard-deviation band over seeds, one line per algorithm (Figures 3 and 4);
- :func:`plot_lq_curves`: LQ learning curves with the exact optimum ``J*`` as a line (Figures 1 and 2);
- :func:`plot_nsr`: the value-gradient noise-to-signal ratio against training steps for several ``h``, and
  :func:`plot_nsr_by_step_size`: the same ratio at frozen snapshots against ``h`` (Figure 5);
- :func:`final_performance` and :func:`final_performance_markdown`: the mean over seeds of each run's
  return over its last training episodes, one table per task (``summary.md`` beside the figures);
- :func:`robustness` and :func:`robustness_markdown` (with ``--threshold``): per algorithm and cell, the
  share of seeds whose final return reaches a threshold, and the experience and wall time until the
  moving average of the training returns first reaches it (``robustness.md``);
- :func:`paired_difference` and :func:`paired_difference_markdown` (with ``--baseline``): per algorithm and
  cell, the mean over seeds of its final return minus a baseline's on the same seed (``paired.md``). Runs
  of one seed share the env's seeds (initial states, noise), which move the final return of every
  algorithm alike, so the per-seed difference separates algorithms that the spread over seeds hides.

``--algorithms`` keeps only the named algorithms (a figure of a few of a large sweep's variants).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd

from sb3_ct.experiments.figures import (
    algorithm_colours,
    plot_benchmark,
    plot_final_against_h,
    plot_lq_curves,
    plot_nsr,
    plot_nsr_by_step_size,
    plot_sweep,
)
from sb3_ct.experiments.statistics import (
    final_per_seed,
    final_performance,
    final_performance_markdown,
    first_reach,
    paired_difference,
    paired_difference_markdown,
    robustness,
    robustness_markdown,
    seed_statistics,
    select_algorithms,
    select_kind,
)

__all__ = [
    "algorithm_colours",
    "final_per_seed",
    "final_performance",
    "final_performance_markdown",
    "first_reach",
    "main",
    "paired_difference",
    "paired_difference_markdown",
    "plot_benchmark",
    "plot_final_against_h",
    "plot_lq_curves",
    "plot_nsr",
    "plot_nsr_by_step_size",
    "plot_sweep",
    "robustness",
    "robustness_markdown",
    "seed_statistics",
    "select_algorithms",
    "select_kind",
]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("results", type=Path, help="a sweep's results.csv")
    parser.add_argument("--output", type=Path, default=None, help="folder of the figures (default: beside the table)")
    parser.add_argument("--value", default="integral_return", help="column to plot")
    parser.add_argument("--fraction", type=float, default=0.2, help="share of the last episodes in summary.md")
    parser.add_argument(
        "--threshold", type=float, default=None, help="also write robustness.md: success rate and time to this return"
    )
    parser.add_argument(
        "--baseline", default=None, help="also write paired.md: each algorithm's final return minus this one's, seed by seed"
    )
    parser.add_argument("--algorithms", nargs="+", default=None, help="keep only these algorithms (default: all)")
    parser.add_argument(
        "--kind", choices=["train", "eval"], default="train", help="training episodes, or the sweep's evaluations"
    )
    parser.add_argument("--smoothing", type=int, default=10, help="moving average (rows) for the time to --threshold")
    parser.add_argument(
        "--also", default=None, help="add this column's final mean ± std to robustness.md (e.g. integral_return)"
    )
    parser.add_argument(
        "--labels", nargs="+", default=[], metavar="NAME=LABEL", help="display names in the figures: ctddpg_later_2=CT-DDPG"
    )
    args = parser.parse_args(argv)
    table = select_kind(select_algorithms(pd.read_csv(args.results), args.algorithms), args.kind)
    labels = dict(label.split("=", 1) for label in args.labels)
    output = args.output or args.results.parent / "figures"
    if args.kind == "eval":  # evaluations against physical seconds of experience, and the paper's Figure 3 layout
        path = plot_sweep(table, output / f"sweep_eval_{args.value}.png", value=args.value, x="experience_seconds")
        print(f"Wrote {plot_benchmark(table, output / 'benchmark_eval.png')}")
    else:
        path = plot_sweep(table, output / f"sweep_{args.value}.png", value=args.value)
    if table["h"].nunique() > 1:
        against_h = output / f"final_{args.value}_against_h.png"
        plot_final_against_h(table, against_h, args.value, args.fraction, labels)
        print(f"Wrote {against_h}")
    summary = final_performance_markdown(table, args.value, args.fraction)
    (output / "summary.md").write_text(summary)
    print(summary)
    print(f"Wrote {path} and {output / 'summary.md'}")
    if args.threshold is not None:
        report = robustness_markdown(table, args.threshold, args.value, args.fraction, args.smoothing, args.also)
        (output / "robustness.md").write_text(report)
        print(report)
        print(f"Wrote {output / 'robustness.md'}")
    if args.baseline is not None:
        report = paired_difference_markdown(table, args.baseline, args.value, args.fraction)
        (output / "paired.md").write_text(report)
        print(report)
        print(f"Wrote {output / 'paired.md'}")


if __name__ == "__main__":
    main()
