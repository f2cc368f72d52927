"""
A sweep shared by several workers (processes or machines) through one Optuna storage.

Each cell of the sweep is an enqueued trial of one study; a worker pops a waiting trial (the storage
hands each to exactly one worker), runs its cell, and stores the cell's episodes in the trial, so the
storage holds the whole results table and any process can read it back (:meth:`CellQueue.results`).

- **Exactly once.** Two workers that start together may both enqueue a cell. The owner of a cell is its
  lowest-numbered trial that neither failed nor was found to be a duplicate; any other trial of the cell
  is marked ``duplicate`` and runs nothing.
- **A worker that dies** leaves its trial running. On a database storage (``postgresql://...``) Optuna's
  heartbeat fails it once the worker has been silent for ``grace_period`` seconds; on any storage a worker
  fails the running trials of dead processes of its own machine when it starts and between cells. A cell
  whose trials all failed is enqueued again, so nothing is lost and nothing is counted twice.
- **Every worker ends with the whole table**: once nothing is left to run, a worker waits until no other
  worker runs a cell, then writes the table read from the storage.
- **Changed settings.** Trials carry the cell's resolved settings; a cell whose settings changed is a new
  cell to run, and :meth:`CellQueue.results` reads the latest finished trial of each cell.
"""

from __future__ import annotations

import base64
import gzip
import io
import time
from collections.abc import Callable, Iterable
from typing import Any

import optuna
import pandas as pd
from optuna.trial import FrozenTrial, TrialState

from sb3_ct.zoo.storage import WORKER, fail_dead_trials, open_storage


def encode_table(table: pd.DataFrame) -> str:
    """A table as compressed CSV text, small enough for a trial's user attribute."""
    return base64.b64encode(gzip.compress(table.to_csv(index=False).encode())).decode("ascii")


def decode_table(text: str) -> pd.DataFrame:
    return pd.read_csv(io.BytesIO(gzip.decompress(base64.b64decode(text))))


class CellQueue:
    """
    The cells of a sweep as enqueued trials of the study ``study_name`` (see the module docstring).

    :param storage: a ``.log`` journal file or a database URL
    :param study_name: the study that holds the sweep's cells
    :param heartbeat_interval: seconds between a running cell's heartbeats (database storages)
    :param grace_period: seconds of silence after which a running cell counts as dead (database storages)
    :param poll_seconds: how often a worker with nothing to run looks again while other workers run cells
    """

    def __init__(
        self, storage: str, study_name: str, heartbeat_interval: int = 60, grace_period: int = 180, poll_seconds: float = 2.0
    ):
        optuna.logging.set_verbosity(optuna.logging.WARNING)
        self.storage = storage
        self.poll_seconds = poll_seconds
        self.study = optuna.create_study(
            study_name=study_name,
            storage=open_storage(storage, heartbeat_interval, grace_period),
            load_if_exists=True,
            direction="maximize",
        )

    def trials(self, states: Iterable[TrialState] | None = None) -> list[FrozenTrial]:
        return self.study.get_trials(deepcopy=False, states=tuple(states) if states is not None else None)

    def owner(self, cell: str, settings: str, trials: list[FrozenTrial]) -> int | None:
        """The number of the trial that owns ``cell`` with ``settings``: its lowest that neither failed nor is a duplicate."""
        numbers = [
            trial.number
            for trial in trials
            if trial.user_attrs.get("cell") == cell
            and trial.user_attrs.get("settings") == settings
            and trial.state != TrialState.FAIL
            and not trial.user_attrs.get("duplicate")
        ]
        return min(numbers, default=None)

    def fail_dead_workers(self) -> int:
        """Fail running cells whose worker is gone (:func:`sb3_ct.zoo.storage.fail_dead_trials`)."""
        return fail_dead_trials(self.study)

    def enqueue_missing(self, cells: dict[str, str], done_locally: dict[str, pd.DataFrame] | None = None) -> int:
        """
        Enqueue every cell (name -> settings) that has no trial to run or finished with these settings.

        :param done_locally: cells already finished in this worker's output folder (a restored table):
            recorded in the storage as finished instead of being run again
        :return: how many cells were enqueued
        """
        trials = self.trials()
        enqueued = 0
        for cell, settings in cells.items():
            if self.owner(cell, settings, trials) is not None:
                continue
            attrs = {"cell": cell, "settings": settings}
            if done_locally is not None and cell in done_locally:
                table = done_locally[cell]
                self.study.add_trial(
                    optuna.trial.create_trial(
                        value=float(len(table)), user_attrs={**attrs, "worker": "restored", "episodes": encode_table(table)}
                    )
                )
                continue
            self.study.enqueue_trial({}, user_attrs=attrs, skip_if_exists=False)
            enqueued += 1
        return enqueued

    def work(self, cells: dict[str, str], run: Callable[[str], pd.DataFrame]) -> int:
        """
        Run waiting cells until none is left, then wait until no other worker runs one.

        :param cells: the cells this worker can run (name -> settings); all workers should run one sweep file
        :param run: runs one cell by name and returns its episodes
        :return: how many cells this worker ran
        """
        ran = 0

        def objective(trial: optuna.Trial) -> float:
            nonlocal ran
            cell = trial.user_attrs.get("cell")
            if cell is None:  # another worker took the last waiting cell between our check and our pop
                trial.set_user_attr("idle", True)
                raise optuna.TrialPruned()
            trial.set_user_attr("worker", WORKER)
            settings = trial.user_attrs.get("settings")
            if cells.get(cell) != settings:
                raise ValueError(
                    f"Cell {cell} was enqueued with other settings than this worker's sweep file gives it: "
                    "every worker of a shared sweep must run the same sweep file."
                )
            assert isinstance(settings, str)
            if self.owner(cell, settings, self.trials()) != trial.number:
                trial.set_user_attr("duplicate", True)
                return 0.0
            table = run(cell)
            trial.set_user_attr("episodes", encode_table(table))
            ran += 1
            return float(len(table))

        while True:
            self.fail_dead_workers()
            self.enqueue_missing(cells)  # cells whose worker died
            if self.trials([TrialState.WAITING]):
                self.study.optimize(objective, n_trials=1, catch=(ValueError,))
            elif self.trials([TrialState.RUNNING]):
                # other workers' cells: wait for them (or for their worker to be found dead), so that every
                # worker ends with the whole table and a dead worker's cell is still run
                time.sleep(self.poll_seconds)
            else:
                return ran

    def results(self) -> pd.DataFrame:
        """Every cell's episodes from its latest finished trial (not a duplicate), as one table."""
        latest: dict[str, FrozenTrial] = {}
        for trial in self.trials([TrialState.COMPLETE]):
            cell = trial.user_attrs.get("cell")
            if cell is None or trial.user_attrs.get("duplicate") or "episodes" not in trial.user_attrs:
                continue
            if cell not in latest or trial.number > latest[cell].number:
                latest[cell] = trial
        tables = [decode_table(latest[cell].user_attrs["episodes"]) for cell in sorted(latest)]
        return pd.concat(tables, ignore_index=True) if tables else pd.DataFrame()

    def summary(self) -> dict[str, Any]:
        """Counts of the study's trials by what they are: cells run, duplicates, failed, waiting, running."""
        trials = self.trials()
        return {
            "finished": sum(t.state == TrialState.COMPLETE and not t.user_attrs.get("duplicate") for t in trials),
            "duplicates": sum(bool(t.user_attrs.get("duplicate")) for t in trials),
            "failed": sum(t.state == TrialState.FAIL for t in trials),
            "waiting": sum(t.state == TrialState.WAITING for t in trials),
            "running": sum(t.state == TrialState.RUNNING for t in trials),
        }
