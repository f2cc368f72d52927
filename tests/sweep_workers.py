"""Helpers of the shared-sweep tests (journal file and PostgreSQL): start workers, check what they did."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pandas as pd

from sb3_ct.experiments.shared_sweep import CellQueue

CELL_KEYS = ["algorithm", "task", "h", "sigma", "seed"]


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
