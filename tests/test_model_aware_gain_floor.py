"""benchmarks/model_aware_gain_floor.py: the Cramér-Rao floor of the model-aware gain, checked by simulation."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from model_aware_gain_floor import PATHS, TRUE_GAIN, cramer_rao_sd, maximum_likelihood_gains


def test_the_floor_at_the_benchmark_budget():
    # 128 episodes of each of 16 paths, T = 1: 2,048 s, so 1 / (0.2 sqrt(2048))
    assert cramer_rao_sd(2048.0) == pytest.approx(0.1105, abs=1e-4)


def test_the_maximum_likelihood_gain_is_unbiased_and_on_the_floor():
    replicates, episodes = 400, 4
    gains = maximum_likelihood_gains(np.random.default_rng(0), replicates, [episodes], 1e-2, 2.0, 5.0)[episodes]
    floor = cramer_rao_sd(episodes * PATHS * 1.0)
    # the sd of 400 draws is within about 7 % (2 standard errors) of the truth
    assert gains.std(ddof=1) == pytest.approx(floor, rel=0.15)
    assert abs(gains.mean() - TRUE_GAIN) < 3 * floor / np.sqrt(replicates)
