"""benchmarks/model_aware_gain.py: the gain log counts each path's episodes, the data's own gain and the actor's averages."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import model_aware_gain


def _short_run_args(*extra: str, n_paths: int = 4) -> list[str]:
    """A run of 300 vector steps at h = 0.01 (three episodes of each path), logged every 150."""
    return [
        "--h",
        "1e-2",
        "--n-paths",
        str(n_paths),
        "--vector-steps",
        "300",
        "--log-every",
        "150",
        "--window-length",
        "1",
        "--advantage-gradient",
        "window_start",
        *extra,
    ]


@pytest.mark.parametrize("n_paths", [4, 16])
def test_rows_count_episodes_of_every_path(n_paths: int) -> None:
    args = model_aware_gain.make_parser().parse_args(_short_run_args(n_paths=n_paths))
    args.final_learning_rate = args.learning_rate
    rows = model_aware_gain.run(0, args)
    assert [row["vector_steps"] for row in rows] == [150, 300]
    # 300 vector steps of n_paths paths at h = 0.01 (T = 1): 3 episodes per path
    assert rows[-1]["episodes"] == pytest.approx(3 * n_paths)
    assert rows[-1]["n_paths"] == n_paths
    assert all(abs(row["gain"]) < 10 for row in rows)


def test_data_gain_is_the_maximum_likelihood_gain_of_the_paths_draws() -> None:
    """dx / a = B h + D sqrt(h) xi: the data's gain is 2.5 + mean(xi) / (D sqrt(h)) over the paths' own draws."""
    args = model_aware_gain.make_parser().parse_args(_short_run_args("--env-seed", "3"))
    args.final_learning_rate = args.learning_rate
    rows = model_aware_gain.run(0, args)
    # LQVecEnv's stream: the initial states, then one draw per path and step, new initial states after each episode
    rng = np.random.default_rng(3)
    draws = []
    for _ in range(3):  # 300 steps at h = 0.01: three episodes of 100 steps
        rng.uniform(size=4)
        draws.append(rng.standard_normal((100, 4)))
    xi = np.concatenate(draws)
    for row, steps in zip(rows, (150, 300), strict=True):
        expected = 2.5 + xi[:steps].mean() / (0.2 * np.sqrt(1e-2))
        assert row["data_gain"] == pytest.approx(expected, abs=1e-3)
    # the estimate is the data's, not the policy's: far from the learned gain this early
    assert abs(rows[-1]["data_gain"] - rows[-1]["gain"]) > 0.5


def test_average_gain_is_the_actor_average_of_ctddpg(monkeypatch: pytest.MonkeyPatch) -> None:
    """--average-rates keeps the gain's average as CTDDPG(actor_average_rate=r) keeps the actor's."""
    rate = 0.01
    models = []

    class AveragedCTDDPG(model_aware_gain.CTDDPG):  # type: ignore[misc, valid-type]
        def __init__(self, *args, **kwargs) -> None:
            # the actor from the first update, so that it moves within the short run
            super().__init__(*args, actor_average_rate=rate, critic_warmup_steps=0, **kwargs)
            models.append(self)

    monkeypatch.setattr(model_aware_gain, "CTDDPG", AveragedCTDDPG)
    args = model_aware_gain.make_parser().parse_args(
        _short_run_args("--average-rates", str(rate), "1", "--gradient-steps", "3")
    )
    args.final_learning_rate = args.learning_rate
    rows = model_aware_gain.run(0, args)
    (model,) = models
    # a row is logged during the last step's rollout, before that step's train call folds in its one update
    last = rows[-1][f"average_gain_{rate:g}"]
    final_gain = model.actor.gain.item()
    weight = 1 - (1 - rate) ** 3  # the last train call's three updates in one fold
    assert model.policy.actor_average.gain.item() == pytest.approx(last + weight * (final_gain - last), abs=1e-6)
    assert rows[-1]["average_gain_1"] == pytest.approx(rows[-1]["gain"])
    assert abs(last - rows[-1]["gain"]) > 1e-3  # an average, not the live gain


@pytest.fixture
def recorded_models(monkeypatch: pytest.MonkeyPatch) -> list:
    """The models that ``model_aware_gain.run`` builds, kept for the test to look into."""
    models = []

    class RecordedCTDDPG(model_aware_gain.CTDDPG):  # type: ignore[misc, valid-type]
        def __init__(self, *args, **kwargs) -> None:
            super().__init__(*args, **kwargs)
            models.append(self)

    monkeypatch.setattr(model_aware_gain, "CTDDPG", RecordedCTDDPG)
    return models


def test_natural_adam_from_switches_the_critic_alone_at_that_step(recorded_models: list) -> None:
    """--natural-adam-from N: Adam's steps for the critic before vector step N, the full matrix's (fresh moments) on."""
    args = model_aware_gain.make_parser().parse_args(
        _short_run_args("--optimizer", "natural_adam", "--natural-adam-from", "200", "--damping", "1e-4")
    )
    args.final_learning_rate = args.learning_rate
    rows = model_aware_gain.run(0, args)
    (model,) = recorded_models
    critic_optimizer = model.critic.optimizer
    assert isinstance(critic_optimizer, model_aware_gain.NaturalAdam)
    assert critic_optimizer.param_groups[0]["damping"] == 1e-4
    # one gradient step after each vector step's rollout from step 101 on: Adam's in steps 101 to 199, the full
    # matrix's in steps 200 to 300
    assert critic_optimizer.param_groups[0]["adam_steps"] == 99
    (state,) = critic_optimizer.state_dict()["state"].values()
    assert state["dense_step"] == 101
    # the actor's one parameter and the variance network's many take Adam's update throughout
    assert not any("dense_step" in state for state in model.actor.optimizer.state_dict()["state"].values())
    assert rows[-1]["natural_adam_from"] == 200 and rows[-1]["damping"] == 1e-4


def test_natural_adam_from_needs_natural_adam() -> None:
    args = model_aware_gain.make_parser().parse_args(_short_run_args("--natural-adam-from", "200"))
    with pytest.raises(ValueError, match="--optimizer natural_adam"):
        model_aware_gain.run(0, args)


@pytest.mark.parametrize("optimizer", ["adam", "natural_adam"])
def test_final_fits_hold_the_actor_and_start_the_second_fit_at_the_truth(
    recorded_models: list, monkeypatch: pytest.MonkeyPatch, optimizer: str
) -> None:
    """--final-fit-steps: the critic alone on the run's buffer, from where it ended and from the true parameters."""
    monkeypatch.setattr(model_aware_gain, "FIT_LEARNING_RATES", (1e-7, 1e-7))
    args = model_aware_gain.make_parser().parse_args(
        _short_run_args("--optimizer", optimizer, "--final-fit-steps", "1000", "--final-fit-batch-size", "32")
    )
    args.final_learning_rate = args.learning_rate
    rows = model_aware_gain.run(0, args)
    (model,) = recorded_models
    last = rows[-1]
    assert model.actor.gain.item() == pytest.approx(last["gain"], abs=1e-6)  # held through both fits
    for name in ("from_end", "from_truth"):
        assert len(last[f"final_fit_{name}_trace"].split()) == 2  # the gain every 500 steps
    # at a rate too small to move them, each fit holds its start: the run's end, then the truth
    assert abs(last["critic_gain"] - 2.5) > 1.0  # a short run's critic is far from it
    # (the row is logged before the last vector step's own update, which moves the critic a little)
    assert float(last["final_fit_from_end_trace"].split()[0]) == pytest.approx(last["critic_gain"], abs=0.05)
    assert last["final_fit_from_truth"] == pytest.approx(2.5, abs=1e-3)
    assert last["final_fit_from_truth_value_time_slope"] == pytest.approx(-0.25, abs=1e-3)
    assert isinstance(model.critic.optimizer, model_aware_gain.NaturalAdam) == (optimizer == "natural_adam")
    assert last["final_fit_batch_size"] == 32 and last["batch_size"] == 256
    assert all("final_fit_from_end" not in row for row in rows[:-1])
