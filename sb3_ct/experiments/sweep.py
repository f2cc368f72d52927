"""
Sweeps over tasks, step sizes, noise levels, algorithms and seeds, written to one tidy table.

    sb3-ct-sweep sweeps/cpu_small.yml --n-jobs 2 --output results/cpu_small
    python -m sb3_ct.experiments.sweep sweeps/cpu_small.yml --storage results/sweep.log   # several workers, one sweep

A sweep file::

    tasks: [sb3_ct/Pendulum-v1, sb3_ct/HalfCheetah-v5]
    step_sizes: [native, 0.2]          # seconds, or "native", or a factor of the native h: "x0.2"
    noise_levels: [0.0, 1.0]
    noise_scaling: per_step            # or brownian
    algorithms: [ctddpg, dau, ctspg, ctspg_window, ddpg, ddpg_nstep, sac]
    seeds: [0, 1, 2]
    budget: {env_steps: 20000}         # per cell; or {seconds: 200} of physical time per env
    n_step: 5                          # the n of ddpg_nstep (SB3's n_steps); or n_step_seconds: 0.3 (n = 0.3 / h)
    # settings: [[native, 0.0], [x0.2, 2.0]]   # optional: (step size, sigma) pairs in place of the product above
    step_size_hyperparams: {x0.2: {train_freq: 5}}   # optional, every algorithm at that step size
    hyperparams: {ctddpg: {learning_starts: 1000}}   # optional overrides of zoo_configs/, per algorithm
    evaluation: {every_seconds: 250, episodes: 2}    # optional: deterministic episodes on a separate eval env

``ddpg_nstep`` is SB3's DDPG with ``n_steps = n_step`` and ``ctspg_window`` is CT-SPG with
``L ~ U[2, 10]`` (``ctspg`` has ``L = 1``), the paper's two variants (``ctspg_window_full`` takes the paper's full
gradient for ``L > 1``); ``ctddpg_paper`` is CT-DDPG with the paper's actor (``critic_warmup_steps=0,
pre_tanh_penalty=0``), ``ctddpg_no_penalty`` with the critic warm-up alone, ``ctddpg_no_warmup`` with the pre-tanh
penalty alone, ``ctddpg_step_window`` with the paper's windows of 2-10 steps at every ``h`` (where the entry has a
window in seconds, as Pendulum's ``window_time=(0.02, 0.1)``), ``ctddpg_later_1`` and ``ctddpg_later_2`` with
``later_step_samples`` of 1 and 2 (2 is Pendulum's entry), ``ctddpg_all_later_steps`` with every later step of the
window evaluated (``None``, CT-DDPG's default), ``ctddpg_window_gradient`` with ``advantage_gradient="window"``.
``--only FIELD=VALUES`` runs a part of a sweep (a later run of the whole sweep skips what that part
wrote), and ``--resume-from TABLE`` counts the cells of a saved ``results.csv`` as done. Each cell
(task, h, sigma, algorithm, seed) trains with the hyperparameters of ``zoo_configs/<algo>.yml`` for its
task (then ``step_size_hyperparams`` of its step size, then ``hyperparams`` of its algorithm: the more
specific entry wins), built by the experiment manager of ``sb3-ct-train`` (so an entry means the same in
both), and writes its episodes atomically to ``<output>/cells/<cell>.csv``, with a key of
its resolved settings (hyperparameters, n_envs, budget, noise scaling); a sweep started again skips the
cells already written with the same settings, reruns those whose settings changed, and says how many
of each. With ``--storage`` (an Optuna storage: a ``.log`` journal
file, or an RDB URL such as ``postgresql://user@host/db``) workers on several machines share one sweep:
each cell runs on exactly one of them, a cell whose worker died is handed out again, and the episodes
go to the storage, from which every worker (or ``--collect``, which runs nothing) writes the whole
``results.csv`` (:mod:`sb3_ct.experiments.shared_sweep`). ``results.csv`` (and ``results.parquet`` where
pyarrow is installed) collects every cell: algorithm, task, h, sigma, seed, episode, env_steps,
wall_seconds, integral_return, undiscounted_return, plain_return, settings, kind (``"train"``: a training
episode; ``"eval"``: the mean of one evaluation's deterministic episodes, where the sweep file asks for them).

A task whose environment takes no ``sigma`` kwarg (the LQ problems: their noise is part of the model)
runs once per step size, algorithm and seed, recorded with ``sigma = 0``, whatever ``noise_levels`` say.
"""

from __future__ import annotations

import argparse
import copy
import functools
import itertools
import math
import os
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
import pandas as pd
import yaml

if TYPE_CHECKING:
    from stable_baselines3.common.base_class import BaseAlgorithm
    from stable_baselines3.common.callbacks import BaseCallback

SB3_ALGORITHMS = ("ddpg", "ddpg_nstep", "sac", "td3")
PACKAGE_ALGORITHMS = (
    "ctddpg",
    "ctddpg_paper",
    "ctddpg_no_penalty",
    "ctddpg_no_warmup",
    "ctddpg_step_window",
    "ctddpg_later_1",
    "ctddpg_later_2",
    "ctddpg_all_later_steps",
    "ctddpg_window_gradient",
    "ctddpg_shared_trunk",
    "ctddpg_obs_norm",
    "ctddpg_layer_norm",
    "dau",
    "ctspg",
    "ctspg_window",
    "ctspg_window_full",
)
# Sweep names of an algorithm with settings changed: (the zoo_configs file they read, the settings)
VARIANTS: dict[str, tuple[str, Callable[[SweepSpec, float], dict[str, Any]]]] = {
    "ddpg_nstep": ("ddpg", lambda spec, h: {"n_steps": spec.n_steps_at(h)}),  # the paper's DDPG-TD(L)
    "ctspg_window": ("ctspg", lambda spec, h: {"window_length": (2, 10)}),  # the paper's CT-SPG with L > 1
    # L > 1 with the paper's full gradient ("as in Algorithm 1")
    "ctspg_window_full": ("ctspg", lambda spec, h: {"window_length": (2, 10), "advantage_gradient": "window"}),
    # CT-DDPG's actor as the paper has it: no critic warm-up, no pre-tanh penalty
    "ctddpg_paper": ("ctddpg", lambda spec, h: {"critic_warmup_steps": 0, "pre_tanh_penalty": 0.0}),
    "ctddpg_no_penalty": ("ctddpg", lambda spec, h: {"pre_tanh_penalty": 0.0}),  # the critic warm-up alone
    "ctddpg_no_warmup": ("ctddpg", lambda spec, h: {"critic_warmup_steps": 0}),  # the pre-tanh penalty alone
    # the paper's windows of 2-10 steps at every h, in place of an entry's window in seconds
    "ctddpg_step_window": ("ctddpg", lambda spec, h: {"window_time": None, "window_length": (2, 10)}),
    # the target's later steps evaluated on a uniform draw of 1 or 2 per window (2: Pendulum's entry), or all of them
    "ctddpg_later_1": ("ctddpg", lambda spec, h: {"later_step_samples": 1}),
    "ctddpg_later_2": ("ctddpg", lambda spec, h: {"later_step_samples": 2}),
    "ctddpg_all_later_steps": ("ctddpg", lambda spec, h: {"later_step_samples": None}),
    # the gradient of L_M through every advantage rate of the window: Algorithm 1 read literally
    "ctddpg_window_gradient": ("ctddpg", lambda spec, h: {"advantage_gradient": "window", "later_step_samples": None}),
    # the value and advantage-rate networks over one shared hidden layer (a sweep's policy_kwargs replace these)
    "ctddpg_shared_trunk": ("ctddpg", lambda spec, h: {"policy_kwargs": "dict(net_arch=[400, 400], shared_critic_layers=1)"}),
    # observations normalized by running statistics (SB3's VecNormalize, rewards as they are)
    "ctddpg_obs_norm": ("ctddpg", lambda spec, h: {"normalize": "{'norm_obs': True, 'norm_reward': False}"}),
    # a LayerNorm after every hidden layer of the value and advantage-rate networks (policy_kwargs as above)
    "ctddpg_layer_norm": ("ctddpg", lambda spec, h: {"policy_kwargs": "dict(net_arch=[400, 400], critic_layer_norm=True)"}),
}
SWEEP_KEYS = {
    "tasks",
    "step_sizes",
    "noise_levels",
    "noise_scaling",
    "algorithms",
    "seeds",
    "budget",
    "n_step",
    "n_step_seconds",
    "settings",
    "hyperparams",
    "step_size_hyperparams",
    "evaluation",
    "name",
}
COLUMNS = [
    "algorithm",
    "task",
    "h",
    "sigma",
    "seed",
    "episode",
    "env_steps",
    "wall_seconds",
    "integral_return",
    "undiscounted_return",
    "plain_return",
    "settings",
    "kind",
]


@dataclass(frozen=True)
class Cell:
    """One run of a sweep."""

    task: str
    h: float
    sigma: float
    algorithm: str
    seed: int

    @property
    def name(self) -> str:
        task = self.task.replace("/", "-")
        return f"{self.algorithm}_{task}_h{self.h:g}_sigma{self.sigma:g}_seed{self.seed}"


@dataclass(frozen=True)
class SweepSpec:
    """A parsed and checked sweep file."""

    cells: tuple[Cell, ...]
    noise_scaling: str
    budget: dict[str, float]
    n_step: int
    hyperparams: dict[str, dict[str, Any]]
    step_size_hyperparams: dict[tuple[str, float], dict[str, Any]] = field(default_factory=dict)
    """Overrides for every algorithm of the cells of one ``(task, h)``."""
    n_step_seconds: float | None = None
    """The n of ``ddpg_nstep`` as a duration: ``round(n_step_seconds / h)`` steps at each ``h`` (over ``n_step``)."""
    evaluation: dict[str, float] = field(default_factory=dict)
    """``{every_seconds: T, episodes: N}``: deterministic episodes on a separate eval env every ``T`` s per env."""

    def n_steps_at(self, h: float) -> int:
        """``ddpg_nstep``'s n at step size ``h``."""
        return self.n_step if self.n_step_seconds is None else max(1, round(self.n_step_seconds / h))

    @classmethod
    def from_file(cls, path: str | os.PathLike) -> SweepSpec:
        with open(path) as file:
            raw = yaml.safe_load(file) or {}
        return cls.from_dict(raw, source=str(path))

    @classmethod
    def from_dict(cls, raw: dict[str, Any], source: str = "the sweep") -> SweepSpec:
        import sb3_ct.envs  # noqa: F401  (registers the tasks)

        unknown = set(raw) - SWEEP_KEYS
        if unknown:
            raise ValueError(f"Unknown keys {sorted(unknown)} in {source}; a sweep file takes {sorted(SWEEP_KEYS)}.")
        for key in ("tasks", "algorithms", "budget"):
            if key not in raw:
                raise ValueError(f"{source} needs a '{key}' entry.")
        tasks = list(raw["tasks"])
        for task in tasks:
            if task not in gym.registry:
                import difflib

                close = difflib.get_close_matches(task, list(gym.registry), n=1)
                hint = f" Did you mean {close[0]!r}?" if close else ""
                raise ValueError(f"Unknown task {task!r} in {source}: it is not a registered Gymnasium ID.{hint}")
        algorithms = list(raw["algorithms"])
        for algorithm in algorithms:
            if algorithm not in PACKAGE_ALGORITHMS + SB3_ALGORITHMS:
                raise ValueError(
                    f"Unknown algorithm {algorithm!r} in {source}: use one of {PACKAGE_ALGORITHMS + SB3_ALGORITHMS}."
                )
        budget = dict(raw["budget"])
        if set(budget) not in ({"env_steps"}, {"seconds"}) or not all(v > 0 for v in budget.values()):
            raise ValueError(f"budget in {source} must be {{env_steps: N}} or {{seconds: T}} with a positive value.")
        noise_scaling = raw.get("noise_scaling", "per_step")
        if noise_scaling not in ("per_step", "brownian"):
            raise ValueError(f"noise_scaling in {source} must be 'per_step' or 'brownian', got {noise_scaling!r}.")
        if "settings" in raw and ({"step_sizes", "noise_levels"} & set(raw)):
            raise ValueError(
                f"{source} gives settings (pairs [step size, sigma]) and step_sizes / noise_levels: use one or the other."
            )
        pairs = [(step, float(sigma)) for step, sigma in raw["settings"]] if "settings" in raw else None
        step_sizes = list(dict.fromkeys(step for step, _ in pairs)) if pairs else list(raw.get("step_sizes", ["native"]))
        by_step_size = dict(raw.get("step_size_hyperparams") or {})
        unmatched = [key for key in by_step_size if key not in step_sizes]
        if unmatched:
            raise ValueError(
                f"step_size_hyperparams in {source} has {unmatched}, which are not in step_sizes {step_sizes}: "
                "write each key exactly as in step_sizes (for example 'x0.2')."
            )
        noise_levels = [float(sigma) for sigma in raw.get("noise_levels", [0.0])]
        evaluation = dict(raw.get("evaluation") or {})
        if evaluation and (
            set(evaluation) != {"every_seconds", "episodes"}
            or not evaluation["every_seconds"] > 0
            or not (isinstance(evaluation["episodes"], int) and evaluation["episodes"] >= 1)
        ):
            raise ValueError(
                f"evaluation in {source} must be {{every_seconds: T, episodes: N}} (T > 0 seconds of experience per "
                f"env between evaluations, N >= 1 episodes), got {evaluation!r}."
            )
        cells = []
        step_size_hyperparams: dict[tuple[str, float], dict[str, Any]] = {}
        for task, step_size in itertools.product(tasks, step_sizes):
            h = resolve_step_size(task, step_size, source)
            step_size_hyperparams[(task, h)] = dict(by_step_size.get(step_size) or {})
            levels = noise_levels if pairs is None else [sigma for step, sigma in pairs if step == step_size]
            for sigma, algorithm, seed in itertools.product(
                levels if takes_noise_level(task) else [0.0], algorithms, raw.get("seeds", [0])
            ):
                cells.append(Cell(task, h, sigma, algorithm, int(seed)))
        spec = cls(
            tuple(dict.fromkeys(cells)),  # once each, also where two step sizes name the same h
            noise_scaling,
            budget,
            int(raw.get("n_step", 5)),
            dict(raw.get("hyperparams", {})),
            step_size_hyperparams,
            None if raw.get("n_step_seconds") is None else float(raw["n_step_seconds"]),
            evaluation,
        )
        check_cells(spec, source)
        return spec


@functools.cache
def takes_noise_level(task: str) -> bool:
    """Whether the task's environment takes the ``sigma`` (and ``noise_scaling``) kwargs."""
    from sb3_ct.envs.robotics import takes_keyword

    return takes_keyword(task, "sigma")


def resolve_step_size(task: str, step_size: float | str, source: str) -> float:
    """``native`` (the task's own ``dt``), ``x<factor>`` (a factor of it) or seconds."""
    if isinstance(step_size, str):
        from sb3_ct.envs.robotics import native_step_size

        native = native_step_size(task)
        if step_size == "native":
            return native
        if step_size.startswith("x"):
            # to 12 significant digits: 0.05 * 0.2 is 0.010000000000000002 in floats, which would put the cells
            # of "x0.2" and of 0.01 s under different h in a results table
            return float(f"{native * float(step_size[1:]):.12g}")
        raise ValueError(f"Step size {step_size!r} in {source}: use seconds, 'native' or 'x<factor>' such as 'x0.2'.")
    if not step_size > 0:
        raise ValueError(f"Step size {step_size!r} in {source} must be positive.")
    return float(step_size)


@functools.cache
def zoo_entries(config_name: str, algorithm: str) -> dict[str, Any]:
    """The entries of ``zoo_configs/<config_name>.yml``, read once per process (every cell of a sweep reads them)."""
    from sb3_ct.zoo.registration import default_config

    path = default_config(config_name)
    if not path.is_file():
        raise ValueError(f"No zoo_configs/{config_name}.yml for {algorithm}: add one to run it in a sweep.")
    return yaml.safe_load(path.read_text())


def cell_overrides(cell: Cell, spec: SweepSpec) -> tuple[str, dict[str, Any]]:
    """
    What a cell changes in its zoo_configs entry: (the file's algorithm name, the overrides), the overrides
    being its variant's settings, then ``step_size_hyperparams`` of its step size, then ``hyperparams`` of
    its algorithm (the more specific wins). They reach the entry as ``sb3-ct-train --hyperparams`` would.
    """
    config_name, variant_settings = VARIANTS.get(cell.algorithm, (cell.algorithm, lambda spec, h: {}))
    overrides = dict(variant_settings(spec, cell.h))
    overrides.update(spec.step_size_hyperparams.get((cell.task, cell.h), {}))
    overrides.update(spec.hyperparams.get(cell.algorithm, {}))
    return config_name, overrides


def cell_hyperparameters(cell: Cell, spec: SweepSpec) -> tuple[str, dict[str, Any], int]:
    """
    The resolved hyperparameters of a cell, its entry with its overrides: (algorithm file name, kwargs, n_envs),
    with ``env_kwargs`` among the kwargs (if the entry has them) and rl_zoo3's schedules (``lin_<value>``) as
    they are written, for the experiment manager to build. They key the cell (:func:`cell_settings`) and
    are checked before any cell starts; the cell itself is built by rl_zoo3's experiment manager from the same
    entry and overrides (:func:`run_cell`).
    """
    config_name, overrides = cell_overrides(cell, spec)
    entries = zoo_entries(config_name, cell.algorithm)
    hyperparams = copy.deepcopy(entries.get(cell.task, entries["default"]))
    hyperparams.update(overrides)
    for budget in ("n_timesteps", "n_seconds"):  # the sweep's budget decides
        hyperparams.pop(budget, None)
    n_envs = int(hyperparams.pop("n_envs", 1))
    if "policy_kwargs" in hyperparams and isinstance(hyperparams["policy_kwargs"], str):
        from sb3_ct.zoo.registration import parse_policy_kwargs

        hyperparams["policy_kwargs"] = parse_policy_kwargs(hyperparams["policy_kwargs"])
    if isinstance(hyperparams.get("window_length"), list):
        hyperparams["window_length"] = tuple(hyperparams["window_length"])
    if cell.algorithm in SB3_ALGORITHMS and "gamma" not in overrides:
        # The discount is a rate: the file's gamma is exp(-beta h) at the task's native h, and
        # the per-step gamma of this cell follows its own h (as sb3-ct-train converts it).
        from sb3_ct.zoo.registration import sb3_gamma

        hyperparams["gamma"] = sb3_gamma(cell.task, hyperparams.get("gamma", 0.99), cell.h, hyperparams.get("env_kwargs"))
    return config_name, hyperparams, n_envs


def cell_settings(cell: Cell, spec: SweepSpec) -> str:
    """
    A short key of everything that decides a cell's run besides its name: the resolved hyperparameters,
    ``n_envs``, the budget and the noise scaling. A finished cell whose key differs is run again.
    """
    import hashlib
    import json

    config_name, hyperparams, n_envs = cell_hyperparameters(cell, spec)
    settings = dict(config=config_name, hyperparams=hyperparams, n_envs=n_envs, budget=spec.budget)
    settings.update(noise_scaling=spec.noise_scaling)
    if spec.evaluation:  # only where set: the keys of sweeps without evaluation stay as they were
        settings.update(evaluation=spec.evaluation)
    text = json.dumps(settings, sort_keys=True, default=repr)
    return hashlib.sha1(text.encode()).hexdigest()[:12]


def check_cells(spec: SweepSpec, source: str) -> None:
    """
    Resolve every cell's hyperparameters before any cell starts, and fail naming the cell's algorithm and the key
    (with a did-you-mean) for a key its algorithm does not take.
    """
    from sb3_ct.zoo.experiment_manager import register
    from sb3_ct.zoo.registration import check_hyperparameters

    register()
    checked: set[tuple[str, str, float]] = set()
    for cell in spec.cells:
        if (cell.algorithm, cell.task, cell.h) in checked:
            continue
        checked.add((cell.algorithm, cell.task, cell.h))
        config_name, hyperparams, _ = cell_hyperparameters(cell, spec)
        where = f"{source} (algorithm {cell.algorithm}, task {cell.task}, h={cell.h:g}, zoo_configs/{config_name}.yml)"
        check_hyperparameters(config_name, {**hyperparams, "n_envs": 1}, where)


def build_cell(cell: Cell, spec: SweepSpec, output: Path) -> tuple[BaseAlgorithm, list[BaseCallback], int]:
    """
    The model of one cell, built as ``sb3-ct-train`` builds it, by the same experiment manager from the same entry
    (:func:`sb3_ct.zoo.experiment_manager.experiment_manager`), so an entry means the same in both: its
    ``env_kwargs``, ``normalize``, wrappers, schedules, callbacks and noise apply, and SB3's ``gamma`` follows
    the cell's ``h``. rl_zoo3's run folder (``config.yml``, monitor files) goes to ``output/runs/<cell>/``.
    Sets one torch thread for the process.

    :return: (the model, the experiment manager's callbacks, the cell's env steps)
    """
    import contextlib
    import io

    import torch as th
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

    from sb3_ct.common.integral_return import with_integral_return
    from sb3_ct.envs.robotics import native_step_size, takes_keyword
    from sb3_ct.zoo.experiment_manager import experiment_manager
    from sb3_ct.zoo.registration import ALGORITHMS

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
    import contextlib
    import io

    from stable_baselines3.common.callbacks import ConvertCallback

    from sb3_ct.common.evaluation import IntegralReturnEvalCallback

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
    from sb3_ct.common.evaluation import IntegralReturnEvalCallback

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
    from sb3_ct.common.callbacks import IntegralReturnCallback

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


def select_cells(spec: SweepSpec, only: list[str]) -> SweepSpec:
    """
    The sweep restricted to the cells that match every ``FIELD=VALUE[,VALUE...]`` filter.

    :param spec: the sweep
    :param only: filters such as ``algorithm=ctddpg,ddpg_nstep`` or ``seed=0,1,2``; a field is one of
        :class:`Cell`'s (``task``, ``h``, ``sigma``, ``algorithm``, ``seed``), numbers compare as numbers
    """
    fields = {name: type(getattr(spec.cells[0], name)) for name in asdict(spec.cells[0])} if spec.cells else {}
    cells = list(spec.cells)
    for condition in only:
        name, _, values = condition.partition("=")
        if name not in fields or not values:
            raise ValueError(f"--only takes FIELD=VALUE[,VALUE...] with FIELD one of {sorted(fields)}, got {condition!r}.")
        wanted = [fields[name](value) for value in values.split(",")]
        # step sizes such as 0.05 * 0.2 match 0.01: floats compare to a relative 1e-9
        cells = [
            cell
            for cell in cells
            if any(
                math.isclose(getattr(cell, name), value, rel_tol=1e-9)
                if isinstance(value, float)
                else getattr(cell, name) == value
                for value in wanted
            )
        ]
    return replace(spec, cells=tuple(cells))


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
    from tqdm.auto import tqdm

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
    from sb3_ct.experiments.shared_sweep import CellQueue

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


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("spec", type=Path, help="the sweep YAML file")
    parser.add_argument("--output", type=Path, default=None, help="results folder (default: results/<spec name>)")
    parser.add_argument("--n-jobs", type=int, default=1, help="cells run in parallel processes")
    parser.add_argument("--storage", default=None, help="Optuna storage shared by several workers (.log file or RDB URL)")
    parser.add_argument("--study-name", default=None, help="name of the shared study (default: the spec's name)")
    parser.add_argument(
        "--heartbeat-interval", type=int, default=60, help="seconds between a running cell's heartbeats (database storage)"
    )
    parser.add_argument(
        "--grace-period",
        type=int,
        default=180,
        help="seconds without a heartbeat after which a database storage hands a running cell out again",
    )
    parser.add_argument(
        "--collect", action="store_true", help="with --storage: run nothing, write the storage's results table to --output"
    )
    parser.add_argument("--no-progress", action="store_true")
    parser.add_argument(
        "--only",
        action="append",
        default=[],
        metavar="FIELD=VALUES",
        help="run only the cells with these values, e.g. --only algorithm=ctddpg,dau --only seed=0,1 (repeatable)",
    )
    parser.add_argument(
        "--resume-from",
        type=Path,
        default=None,
        metavar="TABLE",
        help="a saved results.csv(.gz) whose cells count as done, e.g. docs/figures/robustness_results.csv.gz",
    )
    args = parser.parse_args(argv)
    spec = select_cells(SweepSpec.from_file(args.spec), args.only)  # checked before anything is written
    output = args.output or Path("results") / args.spec.stem
    output.mkdir(parents=True, exist_ok=True)
    if args.resume_from is not None:
        print(f"{restore_cells(args.resume_from, output)} cells restored from {args.resume_from}")
    if args.collect and not args.storage:
        parser.error("--collect reads the results of a shared sweep: give its --storage (and --study-name).")
    if args.storage:
        study_name = args.study_name or args.spec.stem
        table = run_shared(
            spec, output, args.storage, study_name, args.heartbeat_interval, args.grace_period, collect_only=args.collect
        )
    else:
        run_local(spec, output, args.n_jobs, progress=not args.no_progress)
        table = collect(output)
    print(
        f"{len(table)} episodes from {table[['algorithm', 'task', 'h', 'sigma', 'seed']].drop_duplicates().shape[0]} "
        f"cells in {output / 'results.csv'}"
    )


if __name__ == "__main__":
    main()
