"""
Where the one-step advantage fit puts the gain on the model-aware LQ problem when the value's time slope is off.

    python benchmarks/probes/model_aware_fixed_point.py --exploration-std 2.0 --action-bound 5.0

The population version (``h -> 0``, no optimizer) of what ``benchmarks/model_aware_gain.py`` trains with one-step
windows: for a value ``V(t, x) = -exp(theta_2 (T - t)) (x - w)^2`` held fixed, the residual's mean given the window
start is the generator of ``V`` at the taken action minus the advantage's re-centred rate, ``qbar(x, a) -
qbar(x, mu(x))`` with ``qbar = -exp(psi_1 + psi_3 (T - t)) (a + psi_2 (x - w))^2`` (``LinearQuadraticPolicy``'s
form). The advantage's least-squares fit over data of behaviour policies with gains ``k_b`` (states drawn from their
paths, actions ``-k_b (x - w)`` plus Gaussian noise of ``--exploration-std`` in env units, clipped to the action
bound) gives the critic's greedy gain ``psi_2`` for an actor at gain ``k``; the actor follows it, so the gain the
pair settles at is the fixed point ``k = psi_2(k)``. At the true ``theta_2 = lambda(2.5) = -0.25`` it is 2.5 for
any data; the table says how far a wrong time slope moves it, and through what (clipping, data of other gains).
"""

from __future__ import annotations

import argparse

import numpy as np
import pandas as pd

from sb3_ct.envs.lq import MODEL_AWARE, LQProblem

PROBLEM = LQProblem(**MODEL_AWARE)
B, D = PROBLEM.B, PROBLEM.D  # the action's drift and diffusion coefficients (true gain B / D^2); A = C = 0


def behaviour_data(gains: list[float], n: int, exploration_std: float, action_bound: float, rng: np.random.Generator):
    """Remaining time ``tau``, deviation ``y = x - w`` and action of ``n`` states drawn from the behaviour policies' paths."""
    k_b = rng.choice(gains, n)
    tau = rng.uniform(0.0, PROBLEM.T, n)
    y0 = rng.uniform(PROBLEM.x_low, PROBLEM.x_high, n) - PROBLEM.w
    # y is a geometric Brownian motion under a linear policy: dy = -B k y dt - D k y dW
    elapsed, vol = PROBLEM.T - tau, D * k_b
    y = y0 * np.exp(-B * k_b * elapsed - 0.5 * vol**2 * elapsed + vol * np.sqrt(elapsed) * rng.standard_normal(n))
    actions = np.clip(-k_b * y + exploration_std * rng.standard_normal(n), -action_bound, action_bound)
    return tau, y, actions


def greedy_gain(k: float, value_time_slope: float, tau: np.ndarray, y: np.ndarray, actions: np.ndarray) -> float:
    """The advantage's least-squares fit (Gauss-Newton on ``psi``) for an actor at gain ``k``: its ``psi_2``."""
    scale = np.exp(value_time_slope * tau)
    generator = scale * (value_time_slope * y**2 - 2 * B * actions * y - D**2 * actions**2)
    policy_actions = -k * y

    def residuals(psi: np.ndarray) -> np.ndarray:
        s = np.exp(psi[0] + psi[1] * tau)
        return generator + s * (actions + psi[2] * y) ** 2 - s * (policy_actions + psi[2] * y) ** 2

    psi = np.array([np.log(D**2), -0.25, 2.5])
    r = residuals(psi)
    for _ in range(100):
        jacobian = np.stack([(residuals(psi + 1e-6 * e) - r) / 1e-6 for e in np.eye(3)], axis=1)
        step = np.linalg.lstsq(jacobian, -r, rcond=None)[0]
        # backtracking: a full Gauss-Newton step can overshoot where the curvature is weakly identified (small noise)
        trial = residuals(psi + step)
        while not (np.isfinite(trial).all() and (trial**2).sum() <= (r**2).sum()) and np.abs(step).max() > 1e-9:
            step = 0.5 * step
            trial = residuals(psi + step)
        psi, r = psi + step, trial
        if np.abs(step).max() < 1e-9:
            break
    return float(psi[2])


def fixed_point(value_time_slope: float, data: tuple[np.ndarray, np.ndarray, np.ndarray]) -> float:
    """The gain ``k = psi_2(k)`` the actor and the advantage settle at (by iteration from 2.5)."""
    k = 2.5
    for _ in range(100):
        k_next = greedy_gain(k, value_time_slope, *data)
        if abs(k_next - k) < 1e-5:
            return k_next
        k = k_next
    return k


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--exploration-std", type=float, default=2.0, help="in env units (0.4 of the scaled box of 5)")
    parser.add_argument("--action-bound", type=float, default=5.0)
    parser.add_argument("--value-time-slopes", type=float, nargs="+", default=[-0.25, -0.15, 0.0])
    parser.add_argument("--samples", type=int, default=200_000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    rows = []
    for gains in ([2.5], [0.5, 1.5, 2.5], [2.0, 2.5, 3.0]):
        data = behaviour_data(gains, args.samples, args.exploration_std, args.action_bound, rng)
        for slope in args.value_time_slopes:
            rows.append(dict(behaviour_gains=str(gains), value_time_slope=slope, gain=fixed_point(slope, data)))
    table = pd.DataFrame(rows).pivot(index="behaviour_gains", columns="value_time_slope", values="gain")
    print(f"exploration std {args.exploration_std} (env units), action bound {args.action_bound}: the gain's fixed point")
    print(table.to_string(float_format=lambda v: f"{v:.3f}"))


if __name__ == "__main__":
    main()
