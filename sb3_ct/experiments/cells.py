"""Running a sweep's cells: build and train one (as ``sb3-ct-train`` would), write its rows, resume, collect."""

from __future__ import annotations

import contextlib
import io
import math
import os
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, ConvertCallback
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from tqdm.auto import tqdm

from sb3_ct.common.callbacks import IntegralReturnCallback
from sb3_ct.common.evaluation import IntegralReturnEvalCallback
from sb3_ct.common.integral_return import with_integral_return
from sb3_ct.envs.robotics import native_step_size, takes_keyword
from sb3_ct.experiments.shared_sweep import CellQueue
from sb3_ct.experiments.spec import (
    COLUMNS,
    Cell,
    SweepSpec,
    cell_hyperparameters,
    cell_overrides,
    cell_settings,
    takes_noise_level,
)
from sb3_ct.zoo.experiment_manager import experiment_manager
from sb3_ct.zoo.registration import ALGORITHMS


def build_cell(cell: Cell, spec: SweepSpec, output: Path) -> tuple[BaseAlgorithm, list[BaseCallback], int]:
    """
    The model of one cell, built as ``sb3-ct-train`` builds it, by the same experiment manager from the same entry
    (:func:`sb3_ct.zoo.experiment_manager.experiment_manager`), so an entry means the same in both: its
    ``env_kwargs``, ``normalize``, wrappers, schedules, callbacks and noise apply, and SB3's ``gamma`` follows
    the cell's ``h``. rl_zoo3's run folder (``config.yml``, monitor files) goes to ``output/runs/<cell>/``.
    Sets one torch thread for the process.

    :return: (the model, the experiment manager's callbacks, the cell's env steps)
    """
    th.set_num_threads(1)
    config_name, overrides = cell_overrides(cell, spec)
    _, _, n_envs = cell_hyperparameters(cell, spec)
    env_kwargs: dict[str, Any] = {"h": cell.h}  # merged over the entry's env_kwargs by the experiment manager
    if takes_noise_level(cell.task):
        env_kwargs.update(sigma=cell.sigma, noise_scaling=spec.noise_scaling)
    if cell.h > native_step_size(cell.task) and takes_keyword(cell.task, "allow_larger_step"):
        env_kwargs.update(allow_larger_step=True)  # a step size the sweep file asks for explicitly
    if "env_steps" in spec.budget:
        total = int(spec.budget["env_steps"])
    else:  # physical seconds per env
        total = round(spec.budget["seconds"] / cell.h) * n_envs
    manager = experiment_manager(config_name, cell.task, output / "runs" / cell.name, total, cell.seed, overrides, env_kwargs)
    with contextlib.redirect_stdout(io.StringIO()):  # rl_zoo3 prints every hyperparameter of every cell
        model, _ = manager.setup_experiment()  # type: ignore[misc]
    if config_name not in ALGORITHMS:  # the package's algorithms record integral returns themselves
        env = model.get_env()
        assert env is not None and isinstance(model, OffPolicyAlgorithm)
        model.set_env(with_integral_return(env, cell.h, -math.log(model.gamma) / cell.h))
    callbacks = list(manager.callbacks)
    if spec.evaluation:
        callbacks.append(cell_evaluation(manager, spec, cell.h, output / "runs" / cell.name / "evaluations"))
    return model, callbacks, total


class _EvaluationClock:
    """Wall seconds since the cell's model was built (training starts right after), read at each evaluation."""

    def __init__(self) -> None:
        self.start = time.perf_counter()
        self.times: list[float] = []

    def __call__(self, *_: Any) -> bool:
        self.times.append(time.perf_counter() - self.start)
        return True


def cell_evaluation(manager: Any, spec: SweepSpec, h: float, log_path: Path) -> BaseCallback:
    """
    The sweep's evaluation of a cell: ``episodes`` deterministic episodes on a separate eval env, built by the
    experiment manager as ``sb3-ct-train --eval-freq`` builds it, every ``every_seconds`` of experience per env;
    ``evaluations.npz`` goes to ``log_path``.
    """
    with contextlib.redirect_stdout(io.StringIO()):
        eval_env = manager.create_envs(1, eval_env=True, no_log=True)
    clock = _EvaluationClock()

    callback = IntegralReturnEvalCallback(
        eval_env,
        n_eval_episodes=int(spec.evaluation["episodes"]),
        eval_freq=max(1, round(spec.evaluation["every_seconds"] / h)),  # vector steps: seconds per env
        callback_after_eval=ConvertCallback(clock),
        log_path=str(log_path),
        verbose=0,
    )
    callback.clock = clock  # type: ignore[attr-defined]
    return callback


def evaluation_rows(callbacks: list[BaseCallback]) -> list[dict[str, Any]]:
    """The rows of a cell's evaluations (``kind="eval"``): one per evaluation, the means over its episodes."""

    rows = []
    for callback in callbacks:
        if not (isinstance(callback, IntegralReturnEvalCallback) and hasattr(callback, "clock")):
            continue
        for index, steps in enumerate(callback.evaluations_timesteps):
            rows.append(
                dict(
                    episode=index + 1,
                    env_steps=int(steps),
                    wall_seconds=callback.clock.times[index],  # type: ignore[attr-defined]
                    integral_return=float(np.mean(callback.evaluations_results[index])),
                    undiscounted_return=float(np.mean(callback.evaluations_undiscounted[index])),
                    plain_return=float(np.mean(callback.evaluations_plain[index])),
                    kind="eval",
                )
            )
    return rows


def run_cell(
    cell: Cell, spec: SweepSpec, output: Path, change_model: Callable[[BaseAlgorithm], str] | None = None
) -> Path:
    """
    Train one cell (built by :func:`build_cell`), write its episodes to ``output/cells/<cell>.csv`` (atomically) and
    its model to ``output/runs/<cell>/model.zip``.

    :param change_model: a probe's change of the built model before it trains (``benchmarks/probes/``); it returns
        a name for the change, which the cell's settings key then ends with, and the model is not saved
    """
    model, callbacks, total = build_cell(cell, spec, output)
    change = change_model(model) if change_model is not None else None
    recorder = IntegralReturnCallback()
    model.learn(total, callback=[recorder, *callbacks])
    if change is None:
        model.save(output / "runs" / cell.name / "model.zip")  # the trained model, for sb3-ct-enjoy or a later probe
    table = pd.DataFrame(recorder.episodes).rename(columns={"timesteps": "env_steps"}).assign(kind="train")
    evaluations = evaluation_rows(callbacks)
    if evaluations:
        table = pd.concat([table, pd.DataFrame(evaluations)], ignore_index=True)
    for key, value in asdict(cell).items():
        table[key] = value
    table["settings"] = cell_settings(cell, spec) + ("" if change is None else f"+{change}")
    table = table.reindex(columns=COLUMNS)
    path = output / "cells" / f"{cell.name}.csv"
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_suffix(f".csv.{os.getpid()}.tmp")
    table.to_csv(partial, index=False)
    os.replace(partial, path)  # a killed sweep never leaves a half-written cell
    return path


def pending_cells(spec: SweepSpec, output: Path, report: bool = False) -> list[Cell]:
    """
    The cells still to run: those without a file in ``output/cells/``, and those whose file was written with
    other settings (:func:`cell_settings`). A file without recorded settings (restored from a table that
    predates them, or a cell without any finished episode) counts as done.

    :param report: print how many cells are skipped, and why
    """
    pending, changed, unrecorded = [], 0, 0
    for cell in spec.cells:
        path = output / "cells" / f"{cell.name}.csv"
        if not path.is_file():
            pending.append(cell)
            continue
        recorded = pd.read_csv(path, nrows=1)
        if "settings" not in recorded or recorded["settings"].isna().all():
            unrecorded += 1
        elif str(recorded["settings"].iloc[0]) != cell_settings(cell, spec):
            pending.append(cell)
            changed += 1
    if report:
        skipped = len(spec.cells) - len(pending)
        print(
            f"{len(spec.cells)} cells: {skipped} already done and skipped ({unrecorded} of them without recorded "
            f"settings, assumed current), {changed} rerun because their settings changed, {len(pending) - changed} new"
        )
    return pending


def restore_cells(table_path: Path, output: Path) -> int:
    """
    Write the cells of a saved ``results.csv`` (or ``.csv.gz``) back to ``output/cells/``, so that a
    sweep started on that folder skips them: a committed results table resumes a sweep on another machine.

    :return: how many cell files were written (cells already in ``output/cells/`` are kept as they are)
    """
    table = pd.read_csv(table_path)
    keys = list(asdict(Cell("t", 0.0, 0.0, "a", 0)))
    written = 0
    (output / "cells").mkdir(parents=True, exist_ok=True)
    for values, rows in table.groupby(keys, sort=False):
        cell = Cell(*values)  # type: ignore[misc]
        path = output / "cells" / f"{cell.name}.csv"
        if not path.is_file():
            rows.reindex(columns=COLUMNS).to_csv(path, index=False)
            written += 1
    return written


def collect(output: Path) -> pd.DataFrame:
    """Concatenate every finished cell into ``results.csv`` (and ``results.parquet`` where possible)."""
    files = sorted((output / "cells").glob("*.csv"))
    table = pd.concat([pd.read_csv(file) for file in files], ignore_index=True) if files else pd.DataFrame(columns=COLUMNS)
    table.to_csv(output / "results.csv", index=False)
    try:
        table.to_parquet(output / "results.parquet", index=False)
    except ImportError:
        pass
    return table


def run_local(spec: SweepSpec, output: Path, n_jobs: int, progress: bool = True) -> None:
    """Run the pending cells in ``n_jobs`` processes."""
    cells = pending_cells(spec, output, report=progress)

    with tqdm(total=len(spec.cells), initial=len(spec.cells) - len(cells), desc="sweep cells", disable=not progress) as bar:
        if n_jobs <= 1:
            for cell in cells:
                run_cell(cell, spec, output)
                bar.update(1)
            return
        with ProcessPoolExecutor(max_workers=n_jobs) as pool:
            futures = [pool.submit(run_cell, cell, spec, output) for cell in cells]
            for future in as_completed(futures):
                future.result()
                bar.update(1)


def run_shared(
    spec: SweepSpec,
    output: Path,
    storage: str,
    study_name: str,
    heartbeat_interval: int = 60,
    grace_period: int = 180,
    collect_only: bool = False,
) -> pd.DataFrame:
    """
    Run the sweep's cells as one of several workers sharing ``storage`` (:mod:`sb3_ct.experiments.shared_sweep`):
    each cell runs on exactly one worker, its episodes go to the storage (and this worker's ``output``), and the
    whole table, read back from the storage, is written to ``output/results.csv``.

    :param collect_only: run nothing; only read the results table from the storage
    :return: the results table of every finished cell
    """
    queue = CellQueue(storage, study_name, heartbeat_interval=heartbeat_interval, grace_period=grace_period)
    by_name = {cell.name: cell for cell in spec.cells}
    settings = {cell.name: cell_settings(cell, spec) for cell in spec.cells}
    if not collect_only:
        pending = set(pending_cells(spec, output))
        done_locally = {
            cell.name: pd.read_csv(output / "cells" / f"{cell.name}.csv") for cell in spec.cells if cell not in pending
        }
        queue.fail_dead_workers()
        queue.enqueue_missing(settings, done_locally)

        def run(name: str) -> pd.DataFrame:
            return pd.read_csv(run_cell(by_name[name], spec, output))

        ran = queue.work(settings, run)
        print(f"This worker ran {ran} cells; study {study_name!r}: {queue.summary()}")
    table = queue.results()
    if table.empty:
        table = pd.DataFrame(columns=COLUMNS)
    table.to_csv(output / "results.csv", index=False)
    return table
