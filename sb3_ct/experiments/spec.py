"""
A sweep file, parsed and checked (:class:`SweepSpec`), its cells (:class:`Cell`: task, ``h``, ``sigma``, algorithm,
seed) and each cell's resolved hyperparameters and settings key. The sweep's format: :mod:`sb3_ct.experiments.sweep`.
"""

from __future__ import annotations

import copy
import difflib
import functools
import hashlib
import itertools
import json
import math
import os
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import gymnasium as gym
import yaml

import sb3_ct.envs  # noqa: F401  (registers the tasks)
from sb3_ct.envs.robotics import native_step_size, takes_keyword
from sb3_ct.zoo.experiment_manager import register
from sb3_ct.zoo.registration import check_hyperparameters, default_config, parse_policy_kwargs, sb3_gamma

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
    # observations normalized by running statistics (SB3's VecNormalize, rewards as they are)
    "ctddpg_obs_norm": ("ctddpg", lambda spec, h: {"normalize": "{'norm_obs': True, 'norm_reward': False}"}),
    # a LayerNorm after every hidden layer of the value and advantage-rate networks (a sweep's policy_kwargs replace these)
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

        unknown = set(raw) - SWEEP_KEYS
        if unknown:
            raise ValueError(f"Unknown keys {sorted(unknown)} in {source}; a sweep file takes {sorted(SWEEP_KEYS)}.")
        for key in ("tasks", "algorithms", "budget"):
            if key not in raw:
                raise ValueError(f"{source} needs a '{key}' entry.")
        tasks = list(raw["tasks"])
        for task in tasks:
            if task not in gym.registry:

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

    return takes_keyword(task, "sigma")


def resolve_step_size(task: str, step_size: float | str, source: str) -> float:
    """``native`` (the task's own ``dt``), ``x<factor>`` (a factor of it) or seconds."""
    if isinstance(step_size, str):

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

        hyperparams["policy_kwargs"] = parse_policy_kwargs(hyperparams["policy_kwargs"])
    if isinstance(hyperparams.get("window_length"), list):
        hyperparams["window_length"] = tuple(hyperparams["window_length"])
    if cell.algorithm in SB3_ALGORITHMS and "gamma" not in overrides:
        # The discount is a rate: the file's gamma is exp(-beta h) at the task's native h, and
        # the per-step gamma of this cell follows its own h (as sb3-ct-train converts it).

        hyperparams["gamma"] = sb3_gamma(cell.task, hyperparams.get("gamma", 0.99), cell.h, hyperparams.get("env_kwargs"))
    return config_name, hyperparams, n_envs


def cell_settings(cell: Cell, spec: SweepSpec) -> str:
    """
    A short key of everything that decides a cell's run besides its name: the resolved hyperparameters,
    ``n_envs``, the budget and the noise scaling. A finished cell whose key differs is run again.
    """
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
    register()
    checked: set[tuple[str, str, float]] = set()
    for cell in spec.cells:
        if (cell.algorithm, cell.task, cell.h) in checked:
            continue
        checked.add((cell.algorithm, cell.task, cell.h))
        config_name, hyperparams, _ = cell_hyperparameters(cell, spec)
        where = f"{source} (algorithm {cell.algorithm}, task {cell.task}, h={cell.h:g}, zoo_configs/{config_name}.yml)"
        check_hyperparameters(config_name, {**hyperparams, "n_envs": 1}, where)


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
