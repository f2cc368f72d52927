"""
Where a trained CT-DDPG (or DAU) policy loses to the optimum on an LQ problem, by time.

    python benchmarks/lq_robustness.py --problems general_2 --h 1e-2 --seeds 0 --save-dir results/lq_models
    python benchmarks/probes/lq_diagnostics.py results/lq_models/general_2_h0.01_ctddpg_s0.zip --problem general_2 --h 1e-2

Runs the deterministic policy on 4,096 paths and prints, per tenth of ``[0, T]``:

- ``gap``: that tenth's share of ``J(mu) - J*``. For an LQ problem the exact optimal advantage rate is
  ``q*(t, x, a) = -(R + D^2 k2(t)) (a - a*(t, x))^2``, and ``J(mu) - J* = E int e^{-beta t} q*(t, X_t, mu) dt``
  on the policy's own paths: the shares sum to the gap (up to the Euler grid) and show when it is lost;
- ``|mu-a*|`` and ``mu-a*``: the policy's error, absolute and signed;
- ``|ac-a*|`` and ``ac-a*``: the error of the critic's own greedy action ``ac = argmax_a qbar(x, a)``
  (a grid over the action box): the critic's share of the policy's error;
- ``|mu-ac|``: how far the actor is from the critic's argmax (the actor's share);
- ``|aV-a*|`` and ``|ac-aV|``: ``aV`` is the greedy action that the value network's own shape implies,
  ``argmax_a [r(x, a) + (A x + B a) V_x + (C x + D a)^2 V_xx / 2] = (B V_x + C D x V_xx - 2 S x) / (2 R - D^2 V_xx)``
  (derivatives of ``V_theta`` in ``x``, clipped to the action box): every estimator that bootstraps from ``V``
  learns the advantage's action slope through ``V``'s slope, so ``|aV-a*|`` is the error that ``V``'s shape alone
  would give, and ``|ac-aV|`` how far the advantage network is from what ``V`` implies;
- ``q curv`` against ``true``: the advantage network's curvature in the action, ``d^2 qbar / da^2 / 2``
  (finite differences in env units), against ``-(R + D^2 k2)``;
- ``V-Vmu`` and ``V-V*``: the value network against the policy's own return to go on these paths and
  against the optimal value.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # benchmarks/: lq_robustness

import argparse
from typing import cast

import numpy as np
import torch as th
from lq_robustness import PROBLEMS, advantage_curvature

from sb3_ct import CTDDPG, DAU
from sb3_ct.envs import LQVecEnv
from sb3_ct.envs.lq import LQProblem
from sb3_ct.envs.wrappers import TimeFeatureKind, time_feature_size

N_BINS = 10
N_PROBED = 256  # paths whose critic is probed at every step
ACTION_GRID = th.linspace(-1.0, 1.0, 201)  # SB3's scaled action box


def critic_probes(model: CTDDPG, obs: np.ndarray, actions: np.ndarray, bound: float) -> dict[str, np.ndarray]:
    """The critic's greedy action and its curvature in the action at ``actions`` (env units)."""
    states = th.as_tensor(obs)
    scaled = th.as_tensor(actions[:, None] / bound, dtype=th.float32)  # the critic sees scaled actions
    with th.no_grad():
        grid_states = states.repeat_interleave(len(ACTION_GRID), 0)
        grid_actions = ACTION_GRID.repeat(len(states))[:, None]
        rates = model.critic.advantage_rate(grid_states, grid_actions).reshape(len(states), len(ACTION_GRID))
        greedy = ACTION_GRID[rates.argmax(dim=1)].numpy() * bound
    return dict(greedy=greedy, curvature=advantage_curvature(model, states, scaled, bound))


def value_greedy_action(model: CTDDPG, obs: np.ndarray, problem: LQProblem, bound: float) -> np.ndarray:
    """``aV``: the maximizer of the Hamiltonian with the value network's ``V_x`` and ``V_xx`` (module docstring)."""
    states = th.as_tensor(obs).clone().requires_grad_(True)
    (grad,) = th.autograd.grad(model.critic.value(states).sum(), states, create_graph=True)
    (hessian,) = th.autograd.grad(grad[:, 0].sum(), states)
    v_x, v_xx = grad[:, 0].detach().double().numpy(), hessian[:, 0].double().numpy()
    x = obs[:, 0].astype(np.float64)
    action = (problem.B * v_x + problem.C * problem.D * x * v_xx - 2 * problem.S * x) / (2 * problem.R - problem.D**2 * v_xx)
    return np.clip(action, -bound, bound)


def diagnose(model: CTDDPG, problem_name: str, h: float, n_paths: int = 4096) -> dict[str, np.ndarray]:
    """Per time bin, the quantities of the module docstring (averaged over the bin's steps and the paths)."""
    _, coefficients = PROBLEMS[problem_name]
    # the time features the model was trained with, told apart by their number: (x, cos, sin, 1 - t/T) or (x, 1 - t/T)
    assert model.observation_space.shape is not None
    n_features = model.observation_space.shape[0] - 1
    kinds: tuple[TimeFeatureKind, ...] = ("sinusoid+fraction", "fraction")
    time_features = next(kind for kind in kinds if time_feature_size(kind) == n_features)
    env = LQVecEnv(num_envs=n_paths, h=h, seed=777, time_features=time_features, **coefficients)
    problem, bound = env.problem, env.action_bound
    keys = (
        "gap",
        "abs_error",
        "error",
        "abs_critic_error",
        "critic_error",
        "tracking",
        "abs_value_error",
        "critic_vs_value",
        "curvature",
        "true_curvature",
    )
    sums = {key: np.zeros(N_BINS) for key in (*keys, "value_vs_optimal")}
    steps_per_bin = np.zeros(N_BINS)
    mean_values, rewards, bins = [], [], []
    obs = cast(np.ndarray, env.reset())  # LQVecEnv's observations are one array
    for k in range(env.horizon_steps):
        t = k * h
        x = obs[:, 0].astype(np.float64)
        actions = model.predict(obs, deterministic=True)[0][:, 0].astype(np.float64)
        optimal = problem.optimal_action(t, x)
        weight = problem.R + problem.riccati(t)[0] * problem.D**2  # -q* = weight (a - a*)^2
        probes = critic_probes(model, obs[:N_PROBED], optimal[:N_PROBED], bound)
        critic_error = probes["greedy"] - optimal[:N_PROBED]
        b = min(int(t / problem.T * N_BINS), N_BINS - 1)
        bins.append(b)
        steps_per_bin[b] += 1
        sums["gap"][b] += -np.exp(-problem.beta * t) * np.mean(weight * (actions - optimal) ** 2) * h
        sums["abs_error"][b] += np.mean(np.abs(actions - optimal))
        sums["error"][b] += np.mean(actions - optimal)
        sums["abs_critic_error"][b] += np.mean(np.abs(critic_error))
        sums["critic_error"][b] += np.mean(critic_error)
        sums["tracking"][b] += np.mean(np.abs(actions[:N_PROBED] - probes["greedy"]))
        value_greedy = value_greedy_action(model, obs[:N_PROBED], problem, bound)
        sums["abs_value_error"][b] += np.mean(np.abs(value_greedy - optimal[:N_PROBED]))
        sums["critic_vs_value"][b] += np.mean(np.abs(probes["greedy"] - value_greedy))
        sums["curvature"][b] += np.mean(probes["curvature"])
        sums["true_curvature"][b] += -weight
        with th.no_grad():
            values = model.critic.value(th.as_tensor(obs)).numpy()  # V once per step, every path
        sums["value_vs_optimal"][b] += np.mean(values[:N_PROBED] - problem.value(t, x[:N_PROBED]))
        mean_values.append(float(values.mean()))
        next_obs, reward, _, infos = env.step(actions.reshape(-1, 1).astype(np.float32))
        obs = cast(np.ndarray, next_obs)
        rewards.append(reward.astype(np.float64))
    return_to_go = np.array([problem.terminal_payoff(info["terminal_observation"][0]) for info in infos])
    value_vs_policy = np.zeros(N_BINS)
    for k in reversed(range(env.horizon_steps)):
        return_to_go = rewards[k] * h + np.exp(-problem.beta * h) * return_to_go
        value_vs_policy[bins[k]] += mean_values[k] - return_to_go.mean()
    table = {key: value / steps_per_bin for key, value in sums.items() if key != "gap"}
    table["gap"] = sums["gap"]
    table["value_vs_policy"] = value_vs_policy / steps_per_bin
    table["t_start"] = np.arange(N_BINS) * problem.T / N_BINS
    return table


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("model", type=Path, help="a model saved by benchmarks/lq_robustness.py --save-dir")
    parser.add_argument("--problem", required=True, choices=list(PROBLEMS))
    parser.add_argument("--h", type=float, required=True)
    parser.add_argument("--algorithm", choices=["ctddpg", "dau"], default="ctddpg")
    args = parser.parse_args()
    th.set_num_threads(1)
    algorithm: type[CTDDPG] = DAU if args.algorithm == "dau" else CTDDPG
    model = algorithm.load(args.model, device="cpu")
    table = diagnose(model, args.problem, args.h)
    columns = [
        ("gap", "gap", 9, 4),
        ("abs_error", "|mu-a*|", 9, 3),
        ("error", "mu-a*", 8, 3),
        ("abs_critic_error", "|ac-a*|", 9, 3),
        ("critic_error", "ac-a*", 8, 3),
        ("tracking", "|mu-ac|", 9, 3),
        ("abs_value_error", "|aV-a*|", 9, 3),
        ("critic_vs_value", "|ac-aV|", 9, 3),
        ("curvature", "q curv", 8, 3),
        ("true_curvature", "true", 7, 3),
        ("value_vs_policy", "V-Vmu", 8, 3),
        ("value_vs_optimal", "V-V*", 8, 3),
    ]
    print(f"{'t from':>7s}" + "".join(f"{title:>{width}s}" for _, title, width, _ in columns))
    for b in range(N_BINS):
        print(
            f"{table['t_start'][b]:7.2f}" + "".join(f"{table[key][b]:{width}.{digits}f}" for key, _, width, digits in columns)
        )
    print(f"sum of the gap column: {table['gap'].sum():.4f} (the gap to J* on these paths, up to the Euler grid)")


if __name__ == "__main__":
    main()
