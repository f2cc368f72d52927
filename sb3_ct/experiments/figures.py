"""Figures of the paper from result tables (matplotlib, without a display)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sb3_ct.experiments.statistics import CELL_KEYS, final_performance, seed_statistics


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
