"""benchmarks/model_aware_critic_fit.py: CT-DDPG's critic fitted on fixed data collected at the true gain, from a start."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import model_aware_critic_fit as critic_fit


def test_both_fits_run_on_one_data_set_collected_at_the_true_gain() -> None:
    args = critic_fit.make_parser().parse_args(
        ["--episodes-per-path", "4", "--replicates", "1", "--fit-steps", "1000", "--batch-size", "512"]
    )
    rows = critic_fit.replicate(0, args)
    assert [row["residual_weighting"] for row in rows] == [False, True]
    for row in rows:
        trace = [float(g) for g in row["gain_trace"].split()]
        assert len(trace) == 2 and trace[-1] == pytest.approx(row["gain"], abs=1e-3)
        # started at the truth, the fit moves to the data's own fixed point: off 2.5, but near it
        assert row["gain"] != pytest.approx(critic_fit.TRUE_GAIN, abs=1e-4)
        assert abs(row["gain"] - critic_fit.TRUE_GAIN) < 1.5
    assert rows[0]["gain"] != pytest.approx(rows[1]["gain"], abs=1e-6)  # the weights change the fit


def test_data_are_collected_without_a_gradient_step() -> None:
    env = critic_fit.LQVecEnv(num_envs=critic_fit.PATHS, h=1e-2, seed=0, action_bound=5.0, **critic_fit.MODEL_AWARE)
    model = critic_fit.make_model(env, 200 * critic_fit.PATHS, weighted=False, exploration_std=0.4, seed=0)
    model.learn(200 * critic_fit.PATHS)
    policy = model.policy
    assert isinstance(policy, critic_fit.LinearQuadraticPolicy)
    assert policy.actor.gain.item() == pytest.approx(critic_fit.TRUE_GAIN, abs=1e-6)  # float32 of 2.5
    assert model.replay_buffer.size() == 200  # every transition kept (per env)


def test_the_fit_starts_where_it_is_told_on_the_same_data() -> None:
    """--start-gain moves the fit's start, not its data: the same seeds give the same data set."""
    common = ["--episodes-per-path", "4", "--paths", "4", "--fits", "weighted", "--fit-steps", "500", "--batch-size", "256"]
    gains = {}
    for start in (critic_fit.TRUE_GAIN, 1.5):
        args = critic_fit.make_parser().parse_args([*common, "--env-seed", "7", "--start-gain", str(start)])
        (row,) = critic_fit.replicate(0, args)
        assert row["residual_weighting"] and row["paths"] == 4 and row["seconds"] == 16
        gains[start] = row["gain"]
    # 500 steps leave each fit near its start: the start, not the data, sets where a short fit ends
    assert abs(gains[1.5] - 1.5) < abs(gains[1.5] - critic_fit.TRUE_GAIN)
    assert abs(gains[critic_fit.TRUE_GAIN] - critic_fit.TRUE_GAIN) < 0.5


def test_natural_adam_fits_the_critic_alone_on_the_same_data() -> None:
    """--optimizer natural_adam swaps the critic's optimizer after collection: the same data, another fit."""
    common = ["--episodes-per-path", "4", "--paths", "4", "--fits", "weighted", "--fit-steps", "500", "--batch-size", "256"]
    rows = {}
    for optimizer in ("adam", "natural_adam"):
        args = critic_fit.make_parser().parse_args(
            [*common, "--env-seed", "7", "--start-gain", "2.0", "--optimizer", optimizer]
        )
        (rows[optimizer],) = critic_fit.replicate(0, args)
    assert rows["natural_adam"]["optimizer"] == "natural_adam" and rows["natural_adam"]["damping"] == 1e-4
    assert rows["adam"]["damping"] is None
    assert rows["natural_adam"]["gain"] != pytest.approx(rows["adam"]["gain"], abs=1e-4)
    assert abs(rows["natural_adam"]["gain"] - critic_fit.TRUE_GAIN) < 1.5
