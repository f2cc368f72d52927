"""
Statistics and markdown tables of result tables: per-seed curves, final performance, robustness (the share of seeds
past a threshold, the experience until they reach it) and paired differences against a baseline on the same seeds.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

CELL_KEYS = ["task", "h", "sigma"]

def seed_statistics(table: pd.DataFrame, value: str = "integral_return", x: str = "episode") -> pd.DataFrame:
    """Mean and standard deviation over seeds of ``value`` at each ``x``, per algorithm and cell."""
    keys = [key for key in ["algorithm", *CELL_KEYS] if key in table.columns]
    grouped = table.groupby([*keys, x])[value]
    return grouped.agg(["mean", "std", "count"]).reset_index().fillna({"std": 0.0})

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
