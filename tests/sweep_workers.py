"""Helpers of the tests of shared tuning and sweeps (journal file and PostgreSQL): start workers, check them."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pandas as pd

from sb3_ct.experiments.shared_sweep import CellQueue

CELL_KEYS = ["algorithm", "task", "h", "sigma", "seed"]


def start_tuning_worker(
    storage: str, cwd: Path, seed: int, study_name: str = "shared", n_timesteps: int = 200, n_trials: int = 2, *extra: str
) -> subprocess.Popen:
    """One DAU tuning worker of ``n_trials`` short trials on ``study_name``."""
    tune = ["--algo", "dau", "--env", "sb3_ct/ModelAgnosticLQ-v0", "-n", str(n_timesteps), "-f", "logs", "-optimize"]
    tune += ["-params", "learning_starts:50", "n_envs:1", "batch_size:32", "policy_kwargs:dict(net_arch=[16])"]
    tune += ["critic_warmup_steps:20"]  # short trials whose actors still train (else every trial is pruned)
    tune += ["--n-trials", str(n_trials), "--n-evaluations", "1", "--eval-episodes", "1"]
    tune += ["--storage", storage, "--study-name", study_name, "--seed", str(seed), *extra]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    command = [sys.executable, "-m", "sb3_ct.zoo.train", *tune]
    return subprocess.Popen(command, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def run_tuning_workers(storage: str, cwd: Path, n_workers: int = 2) -> None:
    """``n_workers`` DAU tuning workers of two short trials each on the study ``shared``, at the same time."""
    workers = [start_tuning_worker(storage, cwd, seed) for seed in range(1, n_workers + 1)]
    for worker in workers:
        _, stderr = worker.communicate(timeout=400)
        assert worker.returncode == 0, stderr[-3000:]


def start_worker(path: Path, storage: str, output: Path, *extra: str) -> subprocess.Popen:
    """One sweep worker with its own output folder (as on its own machine) on the shared storage."""
    command = [sys.executable, "-m", "sb3_ct.experiments.sweep", str(path), "--output", str(output), "--no-progress"]
    command += ["--storage", storage, "--study-name", "shared", *extra]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def run_workers(path: Path, storage: str, outputs: list[Path], *extra: str) -> None:
    """Run one worker per output folder at the same time, and wait until all are done."""
    workers = [start_worker(path, storage, output, *extra) for output in outputs]
    for worker in workers:
        _, stderr = worker.communicate(timeout=400)
        assert worker.returncode == 0, stderr[-2000:]


def check_every_cell_ran_once(
    storage: str, outputs: list[Path], n_cells: int, finished: list[Path] | None = None
) -> pd.DataFrame:
    """
    Each cell finished by exactly one worker, no cell run twice in ``outputs``, and the ``results.csv`` of each
    worker that finished (``finished``, default: all of ``outputs``) is the whole sweep, equal to the table
    read back from the storage (returned).
    """
    queue = CellQueue(storage, "shared")
    owners = [t for t in queue.trials() if t.state.name == "COMPLETE" and "cell" in t.user_attrs]
    owners = [t for t in owners if not t.user_attrs.get("duplicate")]
    cells = [t.user_attrs["cell"] for t in owners]
    assert len(cells) == len(set(cells)) == n_cells, cells
    assert sum(len(list((output / "cells").glob("*.csv"))) for output in outputs) == n_cells  # none ran twice
    reference = queue.results().sort_values([*CELL_KEYS, "episode"]).reset_index(drop=True)
    assert len(reference[CELL_KEYS].drop_duplicates()) == n_cells
    assert not reference.duplicated([*CELL_KEYS, "episode"]).any()
    for output in outputs if finished is None else finished:
        table = pd.read_csv(output / "results.csv").sort_values([*CELL_KEYS, "episode"]).reset_index(drop=True)
        pd.testing.assert_frame_equal(table, reference, check_dtype=False)
    return reference
