"""benchmarks/probes/lq_diagnostics.py: the greedy action implied by a value network, checked against the exact solution."""

import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch as th

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks" / "probes"))
from lq_diagnostics import value_greedy_action
from lq_robustness import PROBLEMS

from sb3_ct.envs.lq import LQProblem


class ExactValue(th.nn.Module):
    """``V(t, x) = -(k2 x^2 + k1 x + k0)`` from the observation ``(x, 1 - t/T)``, differentiable in ``x``."""

    def __init__(self, problem: LQProblem):
        super().__init__()
        self.problem = problem

    def forward(self, obs: th.Tensor) -> th.Tensor:
        t = (1.0 - obs[:, -1].detach().double().numpy()) * self.problem.T
        k = th.as_tensor(self.problem.riccati(t), dtype=obs.dtype)
        x = obs[:, 0]
        return -(k[:, 0] * x**2 + k[:, 1] * x + k[:, 2])


@pytest.mark.parametrize("problem_name", ["general_1", "general_2"])
def test_the_exact_value_implies_the_optimal_action(problem_name):
    problem = LQProblem(**PROBLEMS[problem_name][1])
    rng = np.random.default_rng(0)
    t, x = rng.uniform(0.0, problem.T, 64), rng.uniform(-1.0, 1.5, 64)
    obs = np.stack([x, 1.0 - t / problem.T], axis=1).astype(np.float32)
    bound = 100.0  # no clipping: the formula itself is checked
    model = SimpleNamespace(critic=SimpleNamespace(value=ExactValue(problem)))
    action = value_greedy_action(model, obs, problem, bound)
    np.testing.assert_allclose(action, problem.optimal_action(t, x.astype(np.float32)), atol=1e-4)
    # a value of the wrong shape implies another action: the check can fail
    model.critic.value = lambda states: 2.0 * ExactValue(problem)(states)
    assert np.abs(value_greedy_action(model, obs, problem, bound) - problem.optimal_action(t, x)).max() > 0.05
