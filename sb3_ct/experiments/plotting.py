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
from typing import Any

import numpy as np
import pandas as pd

CELL_KEYS = ["task", "h", "sigma"]


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    _pyplot().close(fig)
    return path


def seed_statistics(table: pd.DataFrame, value: str = "integral_return", x: str = "episode") -> pd.DataFrame:
    """Mean and standard deviation over seeds of ``value`` at each ``x``, per algorithm and cell."""
    keys = [key for key in ["algorithm", *CELL_KEYS] if key in table.columns]
    grouped = table.groupby([*keys, x])[value]
    return grouped.agg(["mean", "std", "count"]).reset_index().fillna({"std": 0.0})


def _band(ax, frame: pd.DataFrame, x: str, label: str, smoothing: int, colour: str | None = None) -> None:
    mean = frame["mean"].rolling(smoothing, min_periods=1).mean()
    std = frame["std"].rolling(smoothing, min_periods=1).mean()
    (line,) = ax.plot(frame[x], mean, label=label, lw=1.6, color=colour)
    ax.fill_between(frame[x], mean - std, mean + std, color=line.get_color(), alpha=0.2, lw=0)


def algorithm_colours(algorithms: list[str]) -> dict[str, Any]:
    """
    A distinct colour per algorithm: matplotlib's default cycle for up to 10, ``tab20`` for up to 20
    (beyond that colours repeat).
    """
    if len(algorithms) <= 10:
        return {algorithm: f"C{i}" for i, algorithm in enumerate(algorithms)}
    palette = _pyplot().get_cmap("tab20").colors
    return {algorithm: palette[i % len(palette)] for i, algorithm in enumerate(algorithms)}


def select_algorithms(table: pd.DataFrame, algorithms: list[str] | None) -> pd.DataFrame:
    """
    The rows of ``table`` of the given algorithms (all rows if ``None``).

    :raises ValueError: if an algorithm is not in the table
    """
    if algorithms is None:
        return table
    available = sorted(table["algorithm"].unique())
    missing = [algorithm for algorithm in algorithms if algorithm not in available]
    if missing:
        raise ValueError(f"No rows of the algorithm(s) {missing} in the table; it has {available}.")
    return table[table["algorithm"].isin(algorithms)]


def select_kind(table: pd.DataFrame, kind: str) -> pd.DataFrame:
    """
    A sweep table's rows of one kind: ``"train"`` (training episodes; also every row of a table without a ``kind``
    column) or ``"eval"`` (the sweep's evaluations), with ``experience_seconds`` (env steps over all envs times ``h``).
    """
    kinds = table["kind"].fillna("train") if "kind" in table.columns else pd.Series("train", index=table.index)
    if kind not in set(kinds):
        raise ValueError(f"No rows of kind {kind!r} in the table; it has {sorted(set(kinds))}.")
    rows = table[kinds == kind].copy()
    rows["experience_seconds"] = rows["env_steps"] * rows["h"]
    return rows


def plot_sweep(
    table: pd.DataFrame,
    path: str | Path,
    value: str = "integral_return",
    smoothing: int | None = None,
    x: str = "episode",
) -> Path:
    """
    The paper's grid: a panel per task x (h, sigma), mean ``value`` against ``x`` (episodes, or
    ``experience_seconds``), std band over seeds.

    :param table: a sweep's tidy table (``sb3_ct.experiments.sweep`` columns)
    :param path: the PNG (or PDF) file to write
    :param value: the column to plot
    :param smoothing: moving-average window over episodes (default: 5, or a 30th of the longest run)
    :return: the path written
    """
    plt = _pyplot()
    statistics = seed_statistics(table, value, x)
    if smoothing is None:
        smoothing = max(5, int(statistics["episode"].max()) // 30) if x == "episode" else 1
    # the native (largest) h first, as in the paper's figures
    panels = statistics[CELL_KEYS].drop_duplicates().sort_values(CELL_KEYS, ascending=[True, False, True]).to_numpy().tolist()
    # one colour per algorithm in every panel, also where a panel lacks some algorithms
    algorithms = sorted(statistics["algorithm"].unique())
    colours = algorithm_colours(algorithms)
    columns = min(len(panels), 4)
    rows = int(np.ceil(len(panels) / columns))
    fig, axes = plt.subplots(rows, columns, figsize=(4.2 * columns, 3.2 * rows), squeeze=False)
    for ax, (task, h, sigma) in zip(axes.ravel(), panels, strict=False):
        panel = statistics[(statistics.task == task) & (statistics.h == h) & (statistics.sigma == sigma)]
        for algorithm, frame in panel.groupby("algorithm"):
            _band(ax, frame.sort_values(x), x, str(algorithm), smoothing, colours[str(algorithm)])
        ax.set_title(f"{task.split('/')[-1]}, h={h:g}, sigma={sigma:g}", fontsize=9)
        ax.set_xlabel("training episode" if x == "episode" else x.replace("_", " "))
        ax.set_ylabel(value.replace("_", " "))
    for ax in axes.ravel()[len(panels) :]:
        ax.axis("off")
    handles = [plt.Line2D([], [], color=colours[algorithm], lw=1.6) for algorithm in algorithms]
    labels = algorithms
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 8), frameon=False)
    fig.tight_layout(rect=(0, 0.45 / fig.get_figheight(), 1, 1))  # room for the legend: about half an inch
    return _save(fig, path)


def plot_benchmark(
    table: pd.DataFrame,
    path: str | Path,
    values: tuple[str, ...] = ("integral_return", "undiscounted_return"),
    x: str = "experience_seconds",
) -> Path:
    """
    The paper's Figure 3 layout: a row per setting ``(h, sigma)`` (native ``h`` first), a column per task and value,
    mean against ``x`` with a std band over seeds.

    :param table: a sweep's rows of one kind (:func:`select_kind`, which adds ``experience_seconds``)
    :param path: the PNG (or PDF) file to write
    :param values: the columns to plot, side by side for each task
    """
    plt = _pyplot()
    settings = table[["h", "sigma"]].drop_duplicates().sort_values(["h", "sigma"], ascending=[False, True])
    tasks = sorted(table["task"].unique())
    algorithms = sorted(table["algorithm"].unique())
    colours = algorithm_colours(algorithms)
    columns = [(task, value) for task in tasks for value in values]
    fig, axes = plt.subplots(len(settings), len(columns), figsize=(4.2 * len(columns), 3.2 * len(settings)), squeeze=False)
    for row, (h, sigma) in enumerate(settings.itertuples(index=False)):
        cell = table[(table["h"] == h) & (table["sigma"] == sigma)]
        for column, (task, value) in enumerate(columns):
            ax = axes[row, column]
            statistics = seed_statistics(cell[cell["task"] == task], value, x)
            for algorithm, frame in statistics.groupby("algorithm"):
                _band(ax, frame.sort_values(x), x, str(algorithm), 1, colours[str(algorithm)])
            ax.set_title(f"{task.split('/')[-1]}, h={h:g}, sigma={sigma:g}", fontsize=9)
            ax.set_xlabel(x.replace("_", " "))
            ax.set_ylabel(value.replace("_", " "))
    handles = [plt.Line2D([], [], color=colours[algorithm], lw=1.6) for algorithm in algorithms]
    fig.legend(handles, algorithms, loc="lower center", ncol=min(len(algorithms), 8), frameon=False)
    fig.tight_layout(rect=(0, 0.45 / fig.get_figheight(), 1, 1))
    return _save(fig, path)


def plot_lq_curves(table: pd.DataFrame, j_star: float, path: str | Path, x: str = "env_steps", smoothing: int = 5) -> Path:
    """
    LQ learning curves (mean and std over seeds, one line per algorithm and ``h``) with ``J*`` as a line.

    :param table: columns ``algorithm``, ``h``, ``seed``, ``x`` and ``integral_return``
    :param j_star: the exact optimal value
    :param path: the file to write
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    statistics = table.groupby(["algorithm", "h", x])["integral_return"].agg(["mean", "std"]).reset_index().fillna(0.0)
    for (algorithm, h), frame in statistics.groupby(["algorithm", "h"]):
        _band(ax, frame.sort_values(x), x, f"{algorithm}, h={h:g}", smoothing)
    ax.axhline(j_star, color="k", ls="--", lw=1, label=f"J* = {j_star:.4g}")
    ax.set_xlabel(x.replace("_", " "))
    ax.set_ylabel("integral return")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return _save(fig, path)


def plot_nsr(history: pd.DataFrame, path: str | Path, x: str = "timesteps") -> Path:
    """
    Noise-to-signal ratio of the value gradient against training steps, one line per algorithm and ``h``.

    :param history: columns ``algorithm``, ``h``, ``nsr`` (the moving average) and ``x``
    :param path: the file to write
    :param x: the column on the horizontal axis: ``timesteps`` (env steps), or ``seconds`` (physical
        time per env, which compares step sizes at equal simulated time)
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    # a colour per algorithm, a line style per h
    colours = {algorithm: f"C{i % 10}" for i, algorithm in enumerate(sorted(history["algorithm"].unique()))}
    step_sizes = sorted(history["h"].unique(), reverse=True)
    styles = dict(zip(step_sizes, ["-", "--", ":", "-."] * len(step_sizes), strict=False))
    for (algorithm, h), frame in history.groupby(["algorithm", "h"]):
        ax.plot(frame[x], frame["nsr"], label=f"{algorithm}, h={h:g}", color=colours[algorithm], ls=styles[h])
    ax.set_yscale("log")
    ax.set_xlabel({"timesteps": "env steps", "seconds": "physical seconds per env"}.get(x, x))
    ax.set_ylabel("NSR of the value gradient (moving average)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return _save(fig, path)


def plot_nsr_by_step_size(table: pd.DataFrame, path: str | Path) -> Path:
    """
    Noise-to-signal ratio at frozen snapshots against ``h``: one panel per snapshot (its ``training_fraction``),
    one line per estimator, the mean of ``log10 nsr`` over seeds with a band of one standard deviation.

    :param table: columns ``estimator``, ``h``, ``training_fraction`` and ``nsr`` (a row per seed, snapshot,
        estimator and ``h``)
    :param path: the file to write
    """
    plt = _pyplot()
    fractions = sorted(table["training_fraction"].unique())
    fig, axes = plt.subplots(1, len(fractions), figsize=(4.5 * len(fractions), 3.8), squeeze=False, sharey=True)
    for ax, fraction in zip(axes[0], fractions, strict=True):
        snapshot = table[table["training_fraction"] == fraction]
        for estimator, frame in snapshot.groupby("estimator", sort=False):
            log_nsr = np.log10(frame["nsr"]).groupby(frame["h"]).agg(["mean", "std"]).sort_index().fillna(0.0)
            ax.plot(log_nsr.index, 10 ** log_nsr["mean"], "o-", label=estimator, markersize=4)
            low, high = 10 ** (log_nsr["mean"] - log_nsr["std"]), 10 ** (log_nsr["mean"] + log_nsr["std"])
            ax.fill_between(log_nsr.index, low, high, alpha=0.2)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("step size h (s)")
        ax.set_title(f"snapshot after {fraction:.0%} of training", fontsize=9)
    axes[0][0].set_ylabel("NSR of the value gradient")
    axes[0][-1].legend(fontsize=8)
    fig.tight_layout()
    return _save(fig, path)


def plot_final_against_h(
    table: pd.DataFrame,
    path: str | Path,
    value: str = "integral_return",
    fraction: float = 0.2,
    labels: dict[str, str] | None = None,
) -> Path:
    """
    Final ``value`` (mean of each run's last ``fraction`` of episodes) against the step size ``h``: a panel per
    task and noise level, a line per algorithm, mean +- std over seeds (the number of seeds in the legend).

    :param table: a sweep's tidy table
    :param path: the PNG (or PDF) file to write
    :param value: the column to summarize
    :param fraction: the share of each run's last episodes that is averaged
    :param labels: display names of algorithms (``{"ctddpg_later_2": "CT-DDPG"}``); others keep their names
    :return: the path written
    """
    plt = _pyplot()
    labels = labels or {}
    summary = final_performance(table, value, fraction)
    panels = summary[["task", "sigma"]].drop_duplicates().sort_values(["task", "sigma"]).to_numpy().tolist()
    algorithms = sorted(summary["algorithm"].unique())
    colours = algorithm_colours(algorithms)
    fig, axes = plt.subplots(1, len(panels), figsize=(4.6 * len(panels), 3.4), squeeze=False)
    for ax, (task, sigma) in zip(axes[0], panels, strict=True):
        panel = summary[(summary.task == task) & (summary.sigma == sigma)]
        for algorithm, frame in panel.groupby("algorithm"):
            frame = frame.sort_values("h")
            low, high = int(frame["n"].min()), int(frame["n"].max())
            seeds = f"{low}" if low == high else f"{low}-{high}"
            ax.errorbar(
                frame["h"],
                frame["mean"],
                yerr=frame["std"].fillna(0.0),
                marker="o",
                capsize=3,
                lw=1.6,
                color=colours[str(algorithm)],
                label=f"{labels.get(str(algorithm), algorithm)} ({seeds} seeds)",
            )
        ax.set_xscale("log")
        step_sizes = sorted(panel["h"].unique())
        ax.set_xticks(step_sizes, [f"{h:g}" for h in step_sizes])
        ax.minorticks_off()
        ax.invert_xaxis()  # h shrinks to the right, as in the paper's comparisons
        ax.set_title(f"{task.split('/')[-1]}, sigma={sigma:g}", fontsize=9)
        ax.set_xlabel("step size h (s)")
        ax.set_ylabel(f"final {value.replace('_', ' ')}")
        ax.legend(fontsize=7)
    fig.tight_layout()
    return _save(fig, path)


def final_performance(table: pd.DataFrame, value: str = "integral_return", fraction: float = 0.2) -> pd.DataFrame:
    """
    Each run's mean ``value`` over its last ``fraction`` of training episodes, then mean, std and count over seeds.

    :param table: a sweep's tidy table
    :param value: the column to summarize
    :param fraction: the share of each run's episodes (the last ones) that is averaged
    :return: one row per algorithm and cell, columns ``mean``, ``std`` and ``n`` (seeds)
    """
    per_seed = final_per_seed(table, value, fraction)
    return per_seed.groupby(["algorithm", *CELL_KEYS]).agg(mean="mean", std="std", n="count").reset_index()


def final_per_seed(table: pd.DataFrame, value: str = "integral_return", fraction: float = 0.2) -> pd.Series:
    """Each run's mean ``value`` over its last ``fraction`` of training episodes, indexed by algorithm, cell and seed."""
    if not 0 < fraction <= 1:
        raise ValueError(f"fraction must be in (0, 1], got {fraction}.")
    if value not in table.columns:
        raise ValueError(f"{value!r} is not a column of the table; its columns are {list(table.columns)}.")
    keys = ["algorithm", *CELL_KEYS, "seed"]
    last_episode = table.groupby(keys)["episode"].transform("max")
    late = table[table["episode"] > (1 - fraction) * last_episode]
    return late.groupby(keys)[value].mean()


def final_performance_markdown(table: pd.DataFrame, value: str = "integral_return", fraction: float = 0.2) -> str:
    """
    :func:`final_performance` as Markdown: a table per task, a column per ``(h, sigma)``, the best mean in bold.
    """
    summary = final_performance(table, value, fraction)
    parts = []
    for task, frame in summary.groupby("task"):
        cells = frame[["h", "sigma"]].drop_duplicates().sort_values(["h", "sigma"], ascending=[False, True])
        header = [f"h={h:g}, sigma={sigma:g}" for h, sigma in cells.itertuples(index=False)]
        lines = [
            f"**{task}**: mean ± std over seeds of each run's mean {value.replace('_', ' ')} over its last "
            f"{fraction:.0%} of {_row_kind(table)} (n = seeds)",
            "",
            "| algorithm | " + " | ".join(header) + " |",
            "|---|" + "---|" * len(header),
        ]
        best = frame.loc[frame.groupby(["h", "sigma"])["mean"].idxmax()].set_index(["h", "sigma"])["algorithm"]
        for algorithm, rows in frame.groupby("algorithm"):
            entries = []
            for h, sigma in cells.itertuples(index=False):
                row = rows[(rows.h == h) & (rows.sigma == sigma)]
                if row.empty:
                    entries.append("not run")
                    continue
                mean, std, n = row.iloc[0][["mean", "std", "n"]]
                text = f"{mean:.2f} ± {std:.2f} (n={n:.0f})" if n > 1 else f"{mean:.2f} (n=1)"
                entries.append(f"**{text}**" if best.get((h, sigma)) == algorithm else text)
            lines.append(f"| {algorithm} | " + " | ".join(entries) + " |")
        parts.append("\n".join(lines))
    return "\n\n".join(parts) + "\n"


def first_reach(run: pd.DataFrame, threshold: float, value: str = "integral_return", smoothing: int = 10) -> pd.Series:
    """
    Where the moving average over ``smoothing`` episodes of one run's ``value`` first reaches ``threshold``.

    :param run: one run's episodes (``episode``, ``env_steps``, ``wall_seconds``, ``h``, ``value``)
    :return: ``experience_seconds`` (env steps over all envs times ``h``: physical seconds of experience)
        and ``wall_seconds`` at that episode, NaN for both if it never does
    """
    run = run.sort_values("episode")
    average = run[value].rolling(smoothing, min_periods=smoothing).mean()
    reached = run[average >= threshold]
    if reached.empty:
        return pd.Series({"experience_seconds": np.nan, "wall_seconds": np.nan})
    first = reached.iloc[0]
    return pd.Series({"experience_seconds": first["env_steps"] * first["h"], "wall_seconds": first["wall_seconds"]})


def robustness(
    table: pd.DataFrame, threshold: float, value: str = "integral_return", fraction: float = 0.2, smoothing: int = 10
) -> pd.DataFrame:
    """
    Success rate and time to a return threshold, per algorithm and cell, over seeds.

    A run succeeds when its final performance (its mean ``value`` over the last ``fraction`` of its
    episodes, as :func:`final_performance`) is at least ``threshold``.

    :return: one row per algorithm and cell: ``n`` (seeds), ``successes``, ``mean``, ``std`` and ``min``
        of the final performance, and the median over the seeds that reach the threshold (moving
        average over ``smoothing`` episodes) of ``experience_seconds`` and ``wall_seconds`` to reach it
        (``reached``: how many seeds did)
    """
    keys = ["algorithm", *CELL_KEYS]
    final = final_per_seed(table, value, fraction).rename("final")
    times = table.groupby([*keys, "seed"])[["episode", "env_steps", "wall_seconds", "h", value]].apply(
        lambda run: first_reach(run, threshold, value, smoothing)
    )
    per_seed = pd.concat([final, times], axis=1).reset_index()
    per_seed["success"] = per_seed["final"] >= threshold
    grouped = per_seed.groupby(keys)
    return pd.DataFrame(
        {
            "n": grouped["final"].count(),
            "successes": grouped["success"].sum(),
            "mean": grouped["final"].mean(),
            "std": grouped["final"].std(),
            "min": grouped["final"].min(),
            "per_seed": grouped["final"].apply(lambda finals: " / ".join(f"{final:.2f}" for final in finals)),
            "reached": grouped["experience_seconds"].count(),
            "experience_seconds": grouped["experience_seconds"].median(),
            "wall_seconds": grouped["wall_seconds"].median(),
        }
    ).reset_index()


def _cells_in_rows(summary: pd.DataFrame) -> pd.DataFrame:
    """A per-cell summary in the Markdown tables' order: by task, the native (largest) ``h`` first, the best mean first."""
    return summary.sort_values(["task", "h", "sigma", "mean"], ascending=[True, False, True, False])


def _row_kind(table: pd.DataFrame) -> str:
    """What a table's rows are, for the reports' wording."""
    return "evaluations" if "kind" in table.columns and (table["kind"] == "eval").all() else "training episodes"


def _plus_minus(mean: float, std: float) -> str:
    """``mean ± std`` to two decimals, a std of one seed (NaN) as 0."""
    return f"{mean:.2f} ± {0.0 if np.isnan(std) else std:.2f}"


def robustness_markdown(
    table: pd.DataFrame,
    threshold: float,
    value: str = "integral_return",
    fraction: float = 0.2,
    smoothing: int = 10,
    also: str | None = None,
) -> str:
    """
    :func:`robustness` as one Markdown table, cells in rows, the native (largest) ``h`` first.

    :param also: another column whose final mean ± std over seeds is added as the last column (the integral
        return beside a threshold on the undiscounted one); ``None``: none
    """
    summary = _cells_in_rows(robustness(table, threshold, value, fraction, smoothing))
    rows = _row_kind(table)
    header = "| task | h | sigma | algorithm | successes | final mean ± std | every seed | reached | experience s | wall s |"
    if also is not None:
        extra = final_performance(table, also, fraction).set_index(["algorithm", *CELL_KEYS])
        header += f" final {also.replace('_', ' ')} |"
    lines = [
        f"Success: final {value.replace('_', ' ')} (mean over the last {fraction:.0%} of {rows}) "
        f">= {threshold:g}. Time to {threshold:g}: median over the seeds that reach it of where the moving "
        f"average over {smoothing} {rows} first does; experience in physical seconds summed over all envs.",
        "",
        header,
        "|---" * header.count(" |") + "|",
    ]
    for row in summary.itertuples(index=False):
        timing = ("—", "—") if row.reached == 0 else (f"{row.experience_seconds:.0f}", f"{row.wall_seconds:.0f}")
        line = (
            f"| {row.task.split('/')[-1]} | {row.h:g} | {row.sigma:g} | {row.algorithm} | {row.successes}/{row.n} "
            f"| {_plus_minus(row.mean, row.std)} | {row.per_seed} | {row.reached}/{row.n} | {timing[0]} | {timing[1]} |"
        )
        if also is not None:
            other = extra.loc[(row.algorithm, row.task, row.h, row.sigma)]
            line += f" {_plus_minus(other['mean'], other['std'])} |"
        lines.append(line)
    return "\n".join(lines) + "\n"


def paired_difference(
    table: pd.DataFrame, baseline: str, value: str = "integral_return", fraction: float = 0.2
) -> pd.DataFrame:
    """
    Each algorithm's final performance (as :func:`final_performance`) minus the baseline's on the same
    seed, over the seeds that both ran, per cell.

    :param table: a sweep's tidy table
    :param baseline: the algorithm subtracted
    :param value: the column to summarize
    :param fraction: the share of each run's episodes (the last ones) that is averaged
    :return: one row per algorithm (other than the baseline) and cell: ``n`` (paired seeds), ``mean``
        difference, its standard error ``sem`` (``std / sqrt(n)``, NaN for one seed), ``min`` and ``max``
        difference and ``wins`` (seeds where the algorithm's final performance is at least the baseline's)
    :raises ValueError: if the baseline is not in the table
    """
    if baseline not in set(table["algorithm"]):
        raise ValueError(f"The baseline {baseline!r} has no rows in the table; it has {sorted(table['algorithm'].unique())}.")
    final = final_per_seed(table, value, fraction).rename("final").reset_index()
    reference = final[final["algorithm"] == baseline].drop(columns="algorithm").rename(columns={"final": "baseline"})
    paired = final[final["algorithm"] != baseline].merge(reference, on=[*CELL_KEYS, "seed"])
    paired["difference"] = paired["final"] - paired["baseline"]
    grouped = paired.groupby(["algorithm", *CELL_KEYS])["difference"]
    summary = grouped.agg(n="count", mean="mean", std="std", min="min", max="max")
    summary["sem"] = summary.pop("std") / np.sqrt(summary["n"])
    summary["wins"] = paired.assign(win=paired["difference"] >= 0).groupby(["algorithm", *CELL_KEYS])["win"].sum()
    return summary.reset_index()[["algorithm", *CELL_KEYS, "n", "mean", "sem", "min", "max", "wins"]]


def paired_difference_markdown(
    table: pd.DataFrame, baseline: str, value: str = "integral_return", fraction: float = 0.2
) -> str:
    """:func:`paired_difference` as one Markdown table, cells in rows, the native (largest) ``h`` first."""
    summary = _cells_in_rows(paired_difference(table, baseline, value, fraction))
    lines = [
        f"Final {value.replace('_', ' ')} (mean over the last {fraction:.0%} of {_row_kind(table)}) minus "
        f"{baseline}'s on the same seed: mean ± standard error over the seeds both ran, the range, and the "
        f"seeds where the algorithm is at least {baseline}.",
        "",
        f"| task | h | sigma | algorithm | seeds | difference to {baseline} | min | max | at least {baseline} |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for row in summary.itertuples(index=False):
        sem = "—" if np.isnan(row.sem) else f"{row.sem:.3f}"
        lines.append(
            f"| {row.task.split('/')[-1]} | {row.h:g} | {row.sigma:g} | {row.algorithm} | {row.n} "
            f"| {row.mean:+.3f} ± {sem} | {row.min:+.3f} | {row.max:+.3f} | {row.wins}/{row.n} |"
        )
    return "\n".join(lines) + "\n"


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
