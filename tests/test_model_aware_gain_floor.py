"""benchmarks/probes/model_aware_gain_floor.py: the Cramér-Rao floor of the model-aware gain, the one-step fixed point."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks" / "probes"))
from model_aware_gain_floor import PATHS, TRUE_GAIN, cramer_rao_sd, simulated_gains


def test_the_floor_at_the_benchmark_budget():
    # 128 episodes of each of 16 paths, T = 1: 2,048 s, so 1 / (0.2 sqrt(2048))
    assert cramer_rao_sd(2048.0) == pytest.approx(0.1105, abs=1e-4)


def test_the_maximum_likelihood_gain_is_unbiased_and_on_the_floor():
    replicates, episodes = 400, 4
    gains = simulated_gains(np.random.default_rng(0), replicates, [episodes], 1e-2, 2.0, 5.0, 0.05)[episodes]
    floor = cramer_rao_sd(episodes * PATHS * 1.0)
    mle = gains["maximum_likelihood"]
    # the sd of 400 draws is within about 7 % (2 standard errors) of the truth
    assert mle.std(ddof=1) == pytest.approx(floor, rel=0.15)
    assert abs(mle.mean() - TRUE_GAIN) < 3 * floor / np.sqrt(replicates)


def test_weighting_the_one_step_fit_by_its_residual_variance_brings_it_near_the_floor():
    # 32 episodes of 16 paths (512 s): unweighted, the one-step fixed point's gain has about 3 times the
    # floor's sd; weighted by the inverse of the residual's variance, about the floor's. Both are consistent.
    replicates, episodes = 48, 32
    gains = simulated_gains(np.random.default_rng(1), replicates, [episodes], 1e-2, 2.0, 5.0, 0.05)[episodes]
    floor = cramer_rao_sd(episodes * PATHS * 1.0)
    unweighted, weighted = gains["one_step"], gains["one_step_weighted"]
    assert weighted.std(ddof=1) < 0.6 * unweighted.std(ddof=1)
    assert weighted.std(ddof=1) < 1.4 * floor
    assert abs(weighted.mean() - TRUE_GAIN) < 4 * weighted.std(ddof=1) / np.sqrt(replicates)
    assert abs(unweighted.mean() - TRUE_GAIN) < 4 * unweighted.std(ddof=1) / np.sqrt(replicates)


def test_the_weighted_fit_stays_on_the_truth_with_the_data_of_older_policies():
    # a third of the paths act with gain 0.5 and a third with 1.5: the fit still evaluates the policy 2.5 (w - x)
    replicates, episodes = 48, 32
    gains = simulated_gains(np.random.default_rng(2), replicates, [episodes], 1e-2, 2.0, 5.0, 0.05, (0.5, 1.5, 2.5))
    weighted = gains[episodes]["one_step_weighted"]
    assert abs(weighted.mean() - TRUE_GAIN) < 4 * weighted.std(ddof=1) / np.sqrt(replicates)
    assert weighted.std(ddof=1) < 1.5 * cramer_rao_sd(episodes * PATHS * 1.0)


def test_weights_read_at_the_policy_action_keep_the_fixed_point_and_lose_most_of_the_weighting():
    # state-only weights (the variance at mu(x), not at the action taken): still consistent, but about halfway
    # between the weighted fit's sd and the unweighted one's (0.24 against 0.13 and 0.33 at 2,048 s of h = 1e-2;
    # on these 512 s, 0.47 against 0.28 and 0.81)
    replicates, episodes = 48, 32
    gains = simulated_gains(
        np.random.default_rng(1), replicates, [episodes], 1e-2, 2.0, 5.0, 0.05, weights_at_policy_action=True
    )[episodes]
    at_policy, weighted = gains["one_step_weighted_at_policy_action"], gains["one_step_weighted"]
    assert abs(at_policy.mean() - TRUE_GAIN) < 4 * at_policy.std(ddof=1) / np.sqrt(replicates)
    assert at_policy.std(ddof=1) > 1.3 * weighted.std(ddof=1)
    assert at_policy.std(ddof=1) < gains["one_step"].std(ddof=1)
