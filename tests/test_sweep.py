"""The sweep runner: cells, parallel jobs, resuming, shared storage and its errors."""

from pathlib import Path

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest
import yaml
from sweep_workers import check_every_cell_ran_once, run_workers

from sb3_ct import CTDDPG
from sb3_ct.experiments.sweep import COLUMNS, SweepSpec, cell_hyperparameters, cell_settings, main

FAST = {"learning_starts": 60, "batch_size": 16, "n_envs": 1, "policy_kwargs": "dict(net_arch=[8])"}
SPEC = {
    "tasks": ["sb3_ct/ModelAgnosticLQ-v0", "sb3_ct/Pendulum-v1"],
    "step_sizes": ["x2"],
    "noise_levels": [0.5],
    "algorithms": ["ctddpg", "ddpg_nstep"],
    "seeds": [0],
    "budget": {"env_steps": 250},
    "n_step": 3,
    "hyperparams": {"ctddpg": FAST, "ddpg_nstep": FAST},
}


def write_spec(tmp_path, spec=SPEC):
    path = tmp_path / "sweep.yml"
    path.write_text(yaml.safe_dump(spec))
    return path


def test_sweep_runs_in_parallel_and_resumes(tmp_path):
    path = write_spec(tmp_path)
    output = tmp_path / "out"
    main([str(path), "--output", str(output), "--n-jobs", "2", "--no-progress"])
    table = pd.read_csv(output / "results.csv")
    assert list(table.columns) == COLUMNS
    cells = table[["algorithm", "task", "h", "sigma", "seed"]].drop_duplicates()
    assert len(cells) == 4
    assert set(table["h"].round(6)) == {0.02, 0.1}  # x2 of the native 0.01 (LQ) and 0.05 (Pendulum)
    assert (table["episode"] >= 1).all() and table["integral_return"].notna().all()
    # started again, it skips finished cells and loses nothing
    cell_files = sorted((output / "cells").glob("*.csv"))
    stamps = {file: file.stat().st_mtime_ns for file in cell_files}
    cell_files[0].unlink()  # as if the sweep had been killed before this cell
    main([str(path), "--output", str(output), "--no-progress"])
    for file in cell_files[1:]:
        assert file.stat().st_mtime_ns == stamps[file]
    assert cell_files[0].is_file()
    assert len(pd.read_csv(output / "results.csv")) >= len(table) - 50
    assert not list((output / "cells").glob("*.tmp"))


def test_shared_storage_workers_run_every_cell_once(tmp_path):
    spec = {**SPEC, "tasks": ["sb3_ct/ModelAgnosticLQ-v0"], "seeds": [0, 1]}
    path = write_spec(tmp_path, spec)
    storage = str(tmp_path / "sweep.log")
    outputs = [tmp_path / "machine_a", tmp_path / "machine_b"]
    run_workers(path, storage, outputs)
    check_every_cell_ran_once(storage, outputs, 4)
    # a third process reads the whole table back from the storage, running nothing
    main([str(path), "--output", str(tmp_path / "reader"), "--storage", storage, "--study-name", "shared", "--collect"])
    assert len(pd.read_csv(tmp_path / "reader" / "results.csv")) == len(pd.read_csv(outputs[0] / "results.csv"))
    assert not (tmp_path / "reader" / "cells").exists()


def test_sweep_file_errors(tmp_path):
    with pytest.raises(ValueError, match=r"Unknown task 'sb3_ct/Pendulm-v1'.*Did you mean 'sb3_ct/Pendulum-v1'"):
        SweepSpec.from_dict({**SPEC, "tasks": ["sb3_ct/Pendulm-v1"]})
    with pytest.raises(ValueError, match="Unknown algorithm 'ppo'"):
        SweepSpec.from_dict({**SPEC, "algorithms": ["ppo"]})
    with pytest.raises(ValueError, match="Unknown keys"):
        SweepSpec.from_dict({**SPEC, "seed": [0]})
    with pytest.raises(ValueError, match="budget"):
        SweepSpec.from_dict({**SPEC, "budget": {"episodes": 3}})
    # an existing results folder is left as it is
    output = tmp_path / "kept"
    (output / "cells").mkdir(parents=True)
    (output / "results.csv").write_text("old")
    with pytest.raises(ValueError):
        main([str(write_spec(tmp_path, {**SPEC, "tasks": ["nope"]})), "--output", str(output)])
    assert (output / "results.csv").read_text() == "old"


def test_ctspg_window_is_ctspg_with_windows_of_2_to_10():
    spec = SweepSpec.from_dict({**SPEC, "tasks": ["sb3_ct/Pendulum-v1"], "algorithms": ["ctspg", "ctspg_window"]})
    lengths = {cell.algorithm: cell_hyperparameters(cell, spec) for cell in spec.cells}
    assert lengths["ctspg"][0] == lengths["ctspg_window"][0] == "ctspg"
    assert lengths["ctspg"][1]["window_length"] == 1
    assert lengths["ctspg_window"][1]["window_length"] == (2, 10)


def test_pendulum_ctddpg_windows_are_in_seconds_and_the_step_window_variant_restores_steps():
    spec = SweepSpec.from_dict(
        {**SPEC, "tasks": ["sb3_ct/Pendulum-v1"], "step_sizes": [0.002], "algorithms": ["ctddpg", "ctddpg_step_window"]}
    )
    resolved = {cell.algorithm: cell_hyperparameters(cell, spec)[1] for cell in spec.cells}
    assert resolved["ctddpg"]["window_time"] == [0.02, 0.1]
    assert resolved["ctddpg_step_window"]["window_time"] is None
    assert resolved["ctddpg_step_window"]["window_length"] == (2, 10)
    env = gym.make("sb3_ct/Pendulum-v1", h=0.002)
    models = {name: CTDDPG("MlpPolicy", env, **{k: v for k, v in kwargs.items() if k.startswith("window")})
              for name, kwargs in resolved.items()}  # fmt: skip
    assert models["ctddpg"]._window_range == (10, 50) and models["ctddpg_step_window"]._window_range == (2, 10)


def test_sb3_gamma_follows_the_step_size():
    spec = SweepSpec.from_dict({**SPEC, "tasks": ["sb3_ct/Pendulum-v1"], "step_sizes": [0.01], "hyperparams": {}})
    cell = next(cell for cell in spec.cells if cell.algorithm == "ddpg_nstep")
    _, hyperparams, n_envs = cell_hyperparameters(cell, spec)
    assert hyperparams["gamma"] == pytest.approx(pytest.importorskip("math").exp(-0.8 * 0.01), rel=1e-4)
    assert hyperparams["n_steps"] == 3 and n_envs == 8


def test_step_size_hyperparams_and_tasks_without_a_noise_level():
    spec = SweepSpec.from_dict(
        {
            **SPEC,
            "step_sizes": ["native", "x0.2"],
            "noise_levels": [0.0, 2.0],
            "step_size_hyperparams": {"x0.2": {"train_freq": 5}},
            "hyperparams": {"ctddpg": {"gradient_steps": 2}, "ddpg_nstep": {"train_freq": 3}},
        }
    )
    # the LQ problem's noise is its model's: one noise level, recorded as 0
    lq_cells = [cell for cell in spec.cells if "LQ" in cell.task]
    assert {cell.sigma for cell in lq_cells} == {0.0} and len(lq_cells) == 2 * 2
    pendulum_cells = [cell for cell in spec.cells if "Pendulum" in cell.task]
    assert {cell.sigma for cell in pendulum_cells} == {0.0, 2.0} and len(pendulum_cells) == 2 * 2 * 2
    for cell in spec.cells:
        _, hyperparams, _ = cell_hyperparameters(cell, spec)
        small_h = cell.h < 0.009 if "LQ" in cell.task else cell.h < 0.04
        expected = 3 if cell.algorithm == "ddpg_nstep" else (5 if small_h else 1)  # the algorithm's entry wins
        assert hyperparams["train_freq"] == expected, cell
        if cell.algorithm == "ctddpg":
            assert hyperparams["gradient_steps"] == 2
    with pytest.raises(ValueError, match=r"\['x0.5'\].*not in step_sizes"):
        SweepSpec.from_dict({**SPEC, "step_size_hyperparams": {"x0.5": {"train_freq": 5}}})
    # a factor's float rounding does not make a new h: "x0.2" of Pendulum's 0.05 s is the 0.01 s of older tables
    assert {cell.h for cell in pendulum_cells} == {0.05, 0.01}


def test_plots_from_a_results_table(tmp_path):
    import numpy as np

    from sb3_ct.experiments.plotting import plot_lq_curves, plot_nsr, plot_nsr_by_step_size, plot_sweep, seed_statistics

    rng = np.random.default_rng(0)
    rows = [
        dict(
            algorithm=algorithm,
            task=task,
            h=h,
            sigma=0.0,
            seed=seed,
            episode=episode,
            env_steps=episode * 100,
            integral_return=-1.0 / episode + rng.normal(0, 0.1),
        )
        for algorithm in ("ctddpg", "ddpg")
        for task in ("sb3_ct/Pendulum-v1", "sb3_ct/HalfCheetah-v5")
        for h in (0.05, 0.01)
        for seed in range(3)
        for episode in range(1, 11)
    ]
    table = pd.DataFrame(rows)
    statistics = seed_statistics(table)
    assert (statistics["count"] == 3).all()
    assert plot_sweep(table, tmp_path / "grid.png").stat().st_size > 10_000
    assert plot_lq_curves(table[table.task == "sb3_ct/Pendulum-v1"], 0.0, tmp_path / "lq.png").is_file()
    history = pd.DataFrame(dict(algorithm=["dau", "dau"], h=[0.01, 0.01], timesteps=[1, 2], nsr=[3.0, 2.0]))
    assert plot_nsr(history, tmp_path / "nsr.png").is_file()
    snapshots = pd.DataFrame(
        [
            dict(estimator=estimator, h=h, training_fraction=fraction, seed=seed, nsr=0.1 * (1 + seed) / h)
            for estimator in ("DAU (L = 1)", "CT-DDPG, L h = 0.1 s")
            for h in (0.05, 0.01, 0.002)
            for fraction in (0.5, 1.0)
            for seed in range(2)
        ]
    )
    assert plot_nsr_by_step_size(snapshots, tmp_path / "nsr_h.png").stat().st_size > 10_000


@pytest.mark.parametrize("path", sorted((Path(__file__).parents[1] / "sweeps").glob("*.yml")), ids=lambda path: path.name)
def test_committed_sweep_files_are_valid(path):
    spec = SweepSpec.from_file(path)
    assert spec.cells
    for cell in spec.cells[:: max(1, len(spec.cells) // 20)]:
        cell_hyperparameters(cell, spec)  # every algorithm has a zoo_configs entry for every task


def test_final_performance_averages_the_last_episodes_then_the_seeds():
    from sb3_ct.experiments.plotting import final_performance, final_performance_markdown

    rows = []
    for algorithm, offset in (("ctddpg", 0.0), ("ddpg", -1.0)):
        for seed in range(2):
            for episode in range(1, 11):  # returns 1..10 (+ offset + seed): the last 20% are episodes 9 and 10
                rows.append(
                    dict(algorithm=algorithm, task="t", h=0.05, sigma=0.0, seed=seed, episode=episode,
                         integral_return=episode + offset + seed)
                )  # fmt: skip
    summary = final_performance(pd.DataFrame(rows), fraction=0.2).set_index("algorithm")
    assert summary.loc["ctddpg", "mean"] == pytest.approx((9.5 + 10.5) / 2)
    assert summary.loc["ddpg", "mean"] == pytest.approx((8.5 + 9.5) / 2)
    assert summary.loc["ctddpg", "std"] == pytest.approx(2**-0.5) and summary.loc["ctddpg", "n"] == 2
    markdown = final_performance_markdown(pd.DataFrame(rows), fraction=0.2)
    assert "| ctddpg | **10.00 ± 0.71 (n=2)** |" in markdown and "| ddpg | 9.00 ± 0.71 (n=2) |" in markdown
    with pytest.raises(ValueError, match="fraction"):
        final_performance(pd.DataFrame(rows), fraction=0.0)


def test_robustness_counts_successes_and_times_to_the_threshold():
    from sb3_ct.experiments.plotting import robustness, robustness_markdown

    rows = []
    # seed 0 climbs from -10 by 1 per episode and ends at -1; seed 1 stays at -8
    for seed, returns in ((0, [-10.0 + episode for episode in range(10)]), (1, [-8.0] * 10)):
        for episode, value in enumerate(returns, start=1):
            rows.append(
                dict(algorithm="ctddpg", task="t", h=0.1, sigma=0.0, seed=seed, episode=episode,
                     env_steps=100 * episode, wall_seconds=2.0 * episode, integral_return=value)
            )  # fmt: skip
    table = pd.DataFrame(rows)
    row = robustness(table, threshold=-5.0, fraction=0.2, smoothing=2).iloc[0]
    assert (row.n, row.successes, row.reached) == (2, 1, 1)
    assert row["min"] == pytest.approx(-8.0) and row["mean"] == pytest.approx((-1.5 + -8.0) / 2)
    assert row["per_seed"] == "-1.50 / -8.00"  # every seed's final value
    # seed 0 scores -10 + (episode - 1): the moving average of 2 first reaches -5 at episode 7 ((-5 + -4) / 2)
    assert row.experience_seconds == pytest.approx(700 * 0.1) and row.wall_seconds == pytest.approx(14.0)
    assert "| t | 0.1 | 0 | ctddpg | 1/2 |" in robustness_markdown(table, threshold=-5.0)
    # another column's final mean ± std as the last column: seeds end at -3 and -16 on twice the return
    table["undiscounted_return"] = 2 * table["integral_return"]
    markdown = robustness_markdown(table, threshold=-5.0, fraction=0.2, smoothing=2, also="undiscounted_return")
    assert "| wall s | final undiscounted return |\n|---|---|---|---|---|---|---|---|---|---|---|\n" in markdown
    assert markdown.splitlines()[-1].endswith("| 14 | -9.50 ± 9.19 |")
    with pytest.raises(ValueError, match="not a column"):
        robustness_markdown(table, threshold=-5.0, also="plain_return")
    with pytest.raises(ValueError, match="'plain_return' is not a column"):
        robustness(table, threshold=-5.0, value="plain_return")


def test_only_runs_a_part_of_the_sweep(tmp_path):
    from sb3_ct.experiments.sweep import select_cells

    spec = SweepSpec.from_dict({**SPEC, "step_sizes": ["native", "x0.2"], "seeds": [0, 1, 2]})
    part = select_cells(spec, ["algorithm=ctddpg", "seed=0,2", "h=0.01"])  # Pendulum's 0.05 x 0.2 matches 0.01
    tasks = ["sb3_ct/ModelAgnosticLQ-v0", "sb3_ct/Pendulum-v1"]  # the LQ task's native h is 0.01
    assert {(cell.task, cell.algorithm, cell.seed) for cell in part.cells} == {
        (task, "ctddpg", seed) for task in tasks for seed in (0, 2)
    }
    assert {round(cell.h, 9) for cell in part.cells} == {0.01}
    with pytest.raises(ValueError, match="FIELD=VALUE"):
        select_cells(spec, ["algo=ctddpg"])


def test_a_saved_results_table_resumes_the_sweep(tmp_path):
    from sb3_ct.experiments.sweep import restore_cells

    spec = {**SPEC, "tasks": ["sb3_ct/ModelAgnosticLQ-v0"]}
    path = write_spec(tmp_path, spec)
    first = tmp_path / "first"
    main([str(path), "--output", str(first), "--no-progress"])
    saved = tmp_path / "saved.csv.gz"
    pd.read_csv(first / "results.csv").to_csv(saved, index=False)
    # another machine: a fresh folder and the saved table; nothing is run again
    second = tmp_path / "second"
    assert restore_cells(saved, second) == 2
    stamps = {file.name: file.stat().st_mtime_ns for file in (second / "cells").glob("*.csv")}
    main([str(path), "--output", str(second), "--no-progress", "--resume-from", str(saved)])
    assert {file.name: file.stat().st_mtime_ns for file in (second / "cells").glob("*.csv")} == stamps
    pd.testing.assert_frame_equal(
        pd.read_csv(second / "results.csv").sort_values(["algorithm", "episode"]).reset_index(drop=True),
        pd.read_csv(first / "results.csv").sort_values(["algorithm", "episode"]).reset_index(drop=True),
    )


def test_sweep_files_are_checked_before_any_cell_starts():
    typo = {**SPEC, "hyperparams": {"ctddpg": {**FAST, "learning_start": 10}}}
    with pytest.raises(ValueError, match=r"'learning_start' \(did you mean 'learning_starts'\?\).*algorithm ctddpg"):
        SweepSpec.from_dict(typo)


def test_a_sweep_cell_is_built_as_the_train_command_builds_it(tmp_path):
    """An entry means the same in a sweep and in sb3-ct-train: rl_zoo3's keys such as normalize apply."""
    from stable_baselines3.common.vec_env import VecNormalize

    from sb3_ct.experiments.sweep import run_cell
    from sb3_ct.zoo.experiment_manager import experiment_manager

    spec = SweepSpec.from_dict(
        {**SPEC, "tasks": ["sb3_ct/ModelAgnosticLQ-v0"], "algorithms": ["ddpg_nstep"], "budget": {"env_steps": 300},
         "hyperparams": {"ddpg_nstep": {**FAST, "normalize": True}}}
    )  # fmt: skip
    table = pd.read_csv(run_cell(spec.cells[0], spec, tmp_path))
    assert len(table) >= 2 and table["integral_return"].notna().all()
    config = next((tmp_path / "runs").rglob("config.yml")).read_text()
    assert "normalize" in config and "n_steps" in config  # the variant's setting and the entry's key, as trained
    manager = experiment_manager("ddpg", "sb3_ct/ModelAgnosticLQ-v0", tmp_path / "m", 300, 0, {**FAST, "normalize": True})
    model, _ = manager.setup_experiment()
    assert isinstance(model.get_env(), VecNormalize)


def test_sweep_cells_take_env_kwargs_and_schedules(tmp_path):
    from sb3_ct.experiments.sweep import run_cell

    settings = {**FAST, "env_kwargs": {"horizon": 2.0}, "learning_rate": "lin_0.001"}
    spec = SweepSpec.from_dict(
        {**SPEC, "tasks": ["sb3_ct/Pendulum-v1"], "step_sizes": ["native"], "algorithms": ["ctddpg"],
         "budget": {"env_steps": 100}, "hyperparams": {"ctddpg": settings}}
    )  # fmt: skip
    table = pd.read_csv(run_cell(spec.cells[0], spec, tmp_path))
    assert len(table) == 2  # episodes of horizon 2 s = 40 steps of h = 0.05


def test_a_cell_whose_settings_changed_runs_again(tmp_path, capsys):
    spec = {**SPEC, "tasks": ["sb3_ct/ModelAgnosticLQ-v0"], "algorithms": ["ctddpg"]}
    output = tmp_path / "out"
    main([str(write_spec(tmp_path, spec)), "--output", str(output)])
    cell_file = next((output / "cells").glob("*.csv"))
    first = cell_file.stat().st_mtime_ns
    main([str(write_spec(tmp_path, spec)), "--output", str(output)])
    assert cell_file.stat().st_mtime_ns == first  # same settings: skipped
    assert "1 already done and skipped" in capsys.readouterr().out
    changed = {**spec, "budget": {"env_steps": 300}}
    main([str(write_spec(tmp_path, changed)), "--output", str(output)])
    assert cell_file.stat().st_mtime_ns != first
    assert "1 rerun because their settings changed" in capsys.readouterr().out
    assert pd.read_csv(cell_file)["settings"].nunique() == 1


def test_paired_difference_subtracts_the_baseline_seed_by_seed():
    from sb3_ct.experiments.plotting import paired_difference, paired_difference_markdown

    rows = []
    # seeds differ by 2 (their initial states), ctddpg is 0.1 above ddpg_nstep on seeds 0 and 1 and 0.1 below on
    # seed 2, which ddpg_nstep alone ran twice (seed 3 is unpaired)
    finals = {"ddpg_nstep": {0: -4.0, 1: -6.0, 2: -8.0, 3: -5.0}, "ctddpg": {0: -3.9, 1: -5.9, 2: -8.1}}
    for algorithm, seeds in finals.items():
        for seed, value in seeds.items():
            for episode in range(1, 6):
                rows.append(
                    dict(algorithm=algorithm, task="t", h=0.1, sigma=0.0, seed=seed, episode=episode,
                         env_steps=100 * episode, wall_seconds=episode, integral_return=value)
                )  # fmt: skip
    table = pd.DataFrame(rows)
    row = paired_difference(table, "ddpg_nstep").iloc[0]
    assert row.algorithm == "ctddpg" and row.n == 3 and row.wins == 2
    assert row["mean"] == pytest.approx(0.1 / 3) and row["min"] == pytest.approx(-0.1) and row["max"] == pytest.approx(0.1)
    assert row["sem"] == pytest.approx(np.std([0.1, 0.1, -0.1], ddof=1) / np.sqrt(3))
    # the spread over seeds (2) hides what the pairing shows
    assert "| t | 0.1 | 0 | ctddpg | 3 | +0.033 ± 0.067 | -0.100 | +0.100 | 2/3 |" in paired_difference_markdown(
        table, "ddpg_nstep"
    )
    assert "of training episodes) minus ddpg_nstep's" in paired_difference_markdown(table, "ddpg_nstep")
    assert "of evaluations) minus" in paired_difference_markdown(table.assign(kind="eval"), "ddpg_nstep")
    with pytest.raises(ValueError, match="baseline 'sac'"):
        paired_difference(table, "sac")


def test_plot_keeps_the_chosen_algorithms_with_distinct_colours(tmp_path):
    from sb3_ct.experiments.plotting import algorithm_colours, main, select_algorithms

    colours = algorithm_colours([f"a{i}" for i in range(13)])
    assert len(set(colours.values())) == 13
    rows = [
        dict(algorithm=algorithm, task="t", h=0.1, sigma=0.0, seed=0, episode=episode, env_steps=10 * episode,
             wall_seconds=episode, integral_return=float(episode))
        for algorithm in ("ctddpg", "ddpg", "sac") for episode in range(1, 4)
    ]  # fmt: skip
    table = pd.DataFrame(rows)
    assert set(select_algorithms(table, ["ctddpg", "sac"])["algorithm"]) == {"ctddpg", "sac"}
    with pytest.raises(ValueError, match="dau"):
        select_algorithms(table, ["dau"])
    path = tmp_path / "results.csv"
    table.to_csv(path, index=False)
    main([str(path), "--algorithms", "ctddpg", "ddpg", "--baseline", "ddpg"])
    assert "sac" not in (tmp_path / "figures" / "summary.md").read_text()
    assert "| t | 0.1 | 0 | ctddpg | 1 | +0.000 ± — |" in (tmp_path / "figures" / "paired.md").read_text()


def test_sweep_evaluations_score_the_deterministic_policy_on_a_separate_env(tmp_path):
    fast = {**FAST, "learning_starts": 100}
    spec = {
        "tasks": ["sb3_ct/Pendulum-v1"],
        "algorithms": ["ctddpg", "ddpg"],
        "budget": {"seconds": 20},  # 400 steps at h = 0.05
        "evaluation": {"every_seconds": 5, "episodes": 1},
        "hyperparams": {"ctddpg": fast, "ddpg": fast},
    }
    output = tmp_path / "out"
    main([str(write_spec(tmp_path, spec)), "--output", str(output), "--no-progress"])
    table = pd.read_csv(output / "results.csv")
    evaluations = table[table["kind"] == "eval"]
    for _, rows in evaluations.groupby("algorithm"):
        # every 5 s of experience (100 steps), a whole 10 s episode of the deterministic policy (200 steps)
        assert rows["env_steps"].tolist() == [100, 200, 300, 400] and rows["episode"].tolist() == [1, 2, 3, 4]
        assert rows["wall_seconds"].is_monotonic_increasing and rows["undiscounted_return"].notna().all()
        assert (rows["plain_return"] / rows["undiscounted_return"]).round(6).eq(1 / 0.05).all()
    assert set(table["kind"]) == {"train", "eval"} and len(table[table["kind"] == "train"]) == 4  # 2 episodes each
    # the evaluation keys the cells; a sweep without it keeps its keys
    settings = set(table["settings"])
    without = {key: value for key, value in spec.items() if key != "evaluation"}
    other = cell_settings(SweepSpec.from_dict(without).cells[0], SweepSpec.from_dict(without))
    assert other not in settings
    with pytest.raises(ValueError, match=r"evaluation in .* must be"):
        SweepSpec.from_dict({**spec, "evaluation": {"every_seconds": 5}})
    # the plot reads them against physical seconds, the report in evaluations
    plot(table_path := output / "results.csv", tmp_path)
    assert (tmp_path / "figures" / "sweep_eval_undiscounted_return.png").is_file()
    assert (tmp_path / "figures" / "benchmark_eval.png").is_file()
    assert "last 20% of evaluations" in (tmp_path / "figures" / "robustness.md").read_text()
    assert table_path.is_file()


def plot(results: Path, folder: Path) -> None:
    from sb3_ct.experiments.plotting import main as plot_main

    plot_main(
        [
            str(results),
            "--output",
            str(folder / "figures"),
            "--kind",
            "eval",
            "--value",
            "undiscounted_return",
            "--threshold",
            "-100",
            "--smoothing",
            "2",
        ]
    )


def test_settings_pairs_and_an_n_step_in_seconds():
    spec = SweepSpec.from_dict(
        {
            "tasks": ["sb3_ct/Pendulum-v1"],
            "settings": [["native", 0.0], ["x0.2", 1.5]],
            "algorithms": ["ddpg_nstep"],
            "n_step_seconds": 0.3,
            "budget": {"env_steps": 100},
        }
    )
    assert [(cell.h, cell.sigma) for cell in spec.cells] == [(0.05, 0.0), (0.01, 1.5)]  # no other pairs
    n_steps = [cell_hyperparameters(cell, spec)[1]["n_steps"] for cell in spec.cells]
    assert n_steps == [6, 30]  # 0.3 s at each h
    with pytest.raises(ValueError, match="use one or the other"):
        SweepSpec.from_dict(
            {
                "tasks": ["sb3_ct/Pendulum-v1"],
                "settings": [["native", 0.0]],
                "noise_levels": [1.0],
                "algorithms": ["ddpg"],
                "budget": {"env_steps": 100},
            }
        )
