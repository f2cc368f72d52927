"""Tuning and sweeps shared by several workers on a real PostgreSQL server (the conftest starts one)."""

import os
import signal
import subprocess
import sys
import time

import optuna
import pandas as pd
import yaml
from optuna.trial import TrialState
from sweep_workers import (
    check_every_cell_ran_once,
    run_tuning_workers,
    run_workers,
    start_tuning_worker,
    start_worker,
)

from sb3_ct.experiments.shared_sweep import CellQueue

ENV = "sb3_ct/ModelAgnosticLQ-v0"
SWEEP = {
    "tasks": [ENV],
    "step_sizes": ["x2"],
    "noise_levels": [0.0],
    "algorithms": ["ctddpg", "ddpg"],
    "seeds": [0, 1],
    "budget": {"env_steps": 300},
    "hyperparams": {
        name: {"learning_starts": 60, "batch_size": 16, "n_envs": 1, "policy_kwargs": "dict(net_arch=[8])"}
        for name in ("ctddpg", "ddpg")
    },
}


def write_sweep(tmp_path, **changes):
    path = tmp_path / "sweep.yml"
    path.write_text(yaml.safe_dump({**SWEEP, **changes}))
    return path


def test_two_tuning_workers_share_one_postgres_study_and_the_best_trial_retrains(postgres_storage, tmp_path):
    run_tuning_workers(postgres_storage, tmp_path)
    study = optuna.load_study(study_name="shared", storage=postgres_storage)
    assert sorted(trial.number for trial in study.trials) == [0, 1, 2, 3]  # every trial once, none lost
    assert all(trial.state in (TrialState.COMPLETE, TrialState.PRUNED) for trial in study.trials)
    assert len({trial.user_attrs["worker"] for trial in study.trials}) == 2  # both workers contributed
    best = study.best_trial.number
    train = ["--algo", "dau", "--env", ENV, "-n", "100", "-f", "best", "--eval-freq", "-1"]
    train += ["--storage", postgres_storage, "--study-name", "shared", "--trial-id", str(best)]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    result = subprocess.run(
        [sys.executable, "-m", "sb3_ct.zoo.train", *train], cwd=tmp_path, env=env, capture_output=True, text=True
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert f"Retraining with trial {best} of study 'shared'" in result.stdout
    config = tmp_path / "best" / "dau" / "sb3_ct-ModelAgnosticLQ-v0_1" / "sb3_ct-ModelAgnosticLQ-v0" / "config.yml"
    saved = dict(yaml.unsafe_load(config.read_text()))
    assert saved["learning_rate"] == study.best_trial.params["learning_rate"]


def test_two_sweep_workers_on_postgres_run_every_cell_once_and_a_third_process_reads_the_table(
    postgres_storage, tmp_path
):
    path = write_sweep(tmp_path)
    outputs = [tmp_path / "machine_a", tmp_path / "machine_b"]
    run_workers(path, postgres_storage, outputs)
    table = check_every_cell_ran_once(postgres_storage, outputs, 4)
    command = [sys.executable, "-m", "sb3_ct.experiments.sweep", str(path), "--output", str(tmp_path / "reader")]
    command += ["--collect", "--storage", postgres_storage, "--study-name", "shared"]
    reader = subprocess.run(command, capture_output=True, text=True)
    assert reader.returncode == 0, reader.stderr[-2000:]
    read_back = pd.read_csv(tmp_path / "reader" / "results.csv")
    assert len(read_back) == len(table) and not (tmp_path / "reader" / "cells").exists()


def test_a_killed_sweep_worker_loses_no_cell_and_counts_none_twice(postgres_storage, tmp_path):
    path = write_sweep(tmp_path, budget={"env_steps": 1000})  # long enough cells to kill one mid-way
    heartbeat = ["--heartbeat-interval", "1", "--grace-period", "2"]
    victim = start_worker(path, postgres_storage, tmp_path / "victim", *heartbeat)
    queue = CellQueue(postgres_storage, "shared")
    deadline = time.time() + 120
    while not queue.trials([TrialState.RUNNING]):
        assert victim.poll() is None and time.time() < deadline, "the worker never started a cell"
        time.sleep(0.2)
    killed = queue.trials([TrialState.RUNNING])[0]
    victim.send_signal(signal.SIGKILL)
    victim.wait()
    # as seen from another machine: the dead worker's heartbeat stops, and the storage fails its cell
    time.sleep(3)
    remote = optuna.load_study(
        study_name="shared",
        storage=optuna.storages.RDBStorage(postgres_storage, heartbeat_interval=1, grace_period=2),
    )
    optuna.storages.fail_stale_trials(remote)
    assert remote.trials[killed.number].state == TrialState.FAIL
    # a new worker hands the cell out again and runs it, with every other cell, once
    survivor = tmp_path / "survivor"
    run_workers(path, postgres_storage, [survivor], *heartbeat)
    check_every_cell_ran_once(postgres_storage, [tmp_path / "victim", survivor], 4, finished=[survivor])
    rerun = [
        trial
        for trial in queue.trials([TrialState.COMPLETE])
        if trial.user_attrs.get("cell") == killed.user_attrs["cell"] and not trial.user_attrs.get("duplicate")
    ]
    assert len(rerun) == 1 and rerun[0].number > killed.number  # the killed cell, run once more, by the survivor


def test_a_killed_tuning_worker_leaves_one_failed_trial_and_the_others_go_on(postgres_storage, tmp_path):
    heartbeat = ("--heartbeat-interval", "1", "--grace-period", "2")

    def worker(seed: int) -> subprocess.Popen:
        return start_tuning_worker(postgres_storage, tmp_path, seed, "tuning", 1500, 4, *heartbeat)

    victim = worker(1)
    deadline = time.time() + 120
    while True:  # until the victim runs a trial
        assert victim.poll() is None and time.time() < deadline, "the worker never started a trial"
        if "tuning" in optuna.get_all_study_names(postgres_storage):
            study = optuna.load_study(study_name="tuning", storage=postgres_storage)
            running = [t for t in study.trials if t.state == TrialState.RUNNING and "worker" in t.user_attrs]
            if running:
                break
        time.sleep(0.2)
    killed = running[0]
    assert killed.user_attrs["worker"].endswith(f":{victim.pid}")
    survivor = worker(2)
    victim.send_signal(signal.SIGKILL)
    victim.wait()
    _, stderr = survivor.communicate(timeout=400)
    assert survivor.returncode == 0, stderr[-3000:]
    trials = optuna.load_study(study_name="tuning", storage=postgres_storage).trials
    assert [t.number for t in trials] == list(range(len(trials)))
    # the survivor failed the dead worker's trial (a dead process of its machine; elsewhere: no heartbeat)
    assert trials[killed.number].state == TrialState.FAIL
    others = [t for t in trials if t.number != killed.number]
    assert all(t.state in (TrialState.COMPLETE, TrialState.PRUNED) for t in others)
    assert sum(t.user_attrs.get("worker", "").endswith(f":{survivor.pid}") for t in others) == 4
