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
window evaluated (``None``, CT-DDPG's default), ``ctddpg_window_gradient`` with ``advantage_gradient="window"``,
``ctddpg_obs_norm`` with its observations normalized (rl_zoo3's ``normalize``, rewards as they are) and
``ctddpg_layer_norm`` with a LayerNorm after every hidden layer of ``V`` and ``q``.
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
from pathlib import Path

from sb3_ct.experiments.cells import (
    build_cell,
    collect,
    evaluation_rows,
    pending_cells,
    restore_cells,
    run_cell,
    run_local,
    run_shared,
)
from sb3_ct.experiments.spec import (
    COLUMNS,
    PACKAGE_ALGORITHMS,
    SB3_ALGORITHMS,
    VARIANTS,
    Cell,
    SweepSpec,
    cell_hyperparameters,
    cell_settings,
    select_cells,
)

__all__ = [
    "COLUMNS",
    "PACKAGE_ALGORITHMS",
    "SB3_ALGORITHMS",
    "VARIANTS",
    "Cell",
    "SweepSpec",
    "build_cell",
    "cell_hyperparameters",
    "cell_settings",
    "collect",
    "evaluation_rows",
    "main",
    "pending_cells",
    "restore_cells",
    "run_cell",
    "run_local",
    "run_shared",
    "select_cells",
]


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
