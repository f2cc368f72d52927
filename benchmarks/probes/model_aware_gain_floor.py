"""
How closely any estimator can recover the model-aware LQ problem's gain from a given amount of data.

    python benchmarks/probes/model_aware_gain_floor.py --replicates 200 --output docs/figures/model_aware_gain_floor.csv

On the model-aware problem (``dX = B a dt + D a dW``, true gain ``B / D^2 = 2.5``) every step of ``h`` carries the same
information about ``B`` whatever the action: ``dX / a = B dt + D dW``. With the diffusion known (its quadratic
variation gives ``D`` as ``h -> 0``), the Cramér-Rao bound on an unbiased estimate of the gain from ``P`` physical
seconds of data is ``sd >= 1 / (D sqrt(P))``, whatever the exploration: 0.11 for the 2,048 seconds of
``benchmarks/model_aware_gain.py``'s 128,000 vector steps (16 paths, ``h = 1e-3``).

A Monte-Carlo check simulates ``--replicates`` data sets of that benchmark's behaviour (16 paths, actions
``2.5 (w - x)`` plus Gaussian noise of ``--exploration-std`` env units, clipped to the action bound) and estimates the
gain on each by maximum likelihood (``B`` from ``dX / a``, ``D^2`` from the quadratic variation), at each budget of
``--episodes-per-path``; its sd is the bound's, and ``within_5pct`` is the share of data sets on which even this
estimator lands within 5 % of 2.5. A critic that learns ``V`` and the advantage from the same data can do no
better, short of a bias. (A fit given the exact ``V`` is no such floor: the exact ``V`` carries the answer, its
time slope is ``-B^2 / D^2``.)

On the same data sets, the one-step martingale fit's own fixed point (:class:`OneStepFixedPoint`: CT-DDPG's critic
at ``L = 1`` in a family linear in its parameters, the value learned with the advantage, no optimizer), as fitted
(``one_step``) and with each residual weighted by the inverse of its variance (``one_step_weighted``, the
problem's form of the variance, floored at ``--weight-floor``): how much of the runs' spread is the estimator's.
"""

from __future__ import annotations

import argparse
import math

import numpy as np
import pandas as pd

from sb3_ct.envs.lq import MODEL_AWARE, LQProblem

PROBLEM = LQProblem(**MODEL_AWARE)
B, D, W = PROBLEM.B, PROBLEM.D, PROBLEM.w
TRUE_GAIN = B / D**2
PATHS = 16


def cramer_rao_sd(physical_seconds: float) -> float:
    """Lower bound on the sd of an unbiased estimate of ``B / D^2`` from this much data (``D`` known)."""
    return 1.0 / (D * math.sqrt(physical_seconds))


class MaximumLikelihood:
    """The gain's maximum-likelihood estimate: ``B`` from ``dX / a``, ``D^2`` from the quadratic variation."""

    def __init__(self, replicates: int, h: float):
        self.h = h
        self.steps = 0
        self.ratio_sum = np.zeros(replicates)  # sum of dX / a = B h + D sqrt(h) xi
        self.ratio_sq_sum = np.zeros(replicates)

    def add(self, x: np.ndarray, action: np.ndarray, next_x: np.ndarray, **_) -> None:
        ratio = (next_x - x) / action  # an action of exactly 0 has probability 0
        self.ratio_sum += ratio.sum(axis=1)
        self.ratio_sq_sum += (ratio**2).sum(axis=1)
        self.steps += x.shape[1]

    def gains(self) -> np.ndarray:
        b_hat = self.ratio_sum / (self.steps * self.h)
        d2_hat = self.ratio_sq_sum / (self.steps * self.h) - b_hat**2 * self.h
        return b_hat / d2_hat


def value_features(x: np.ndarray, remaining: float) -> np.ndarray:
    """``V(tau, x) = -(c0 + c1 tau + c2 tau^2) (x - w)^2 + d1 tau + d2 tau^2``: linear in its parameters."""
    deviation_sq = (x - W) ** 2
    ones = np.ones_like(x)
    return np.stack(
        [-deviation_sq, -deviation_sq * remaining, -deviation_sq * remaining**2, remaining * ones, remaining**2 * ones],
        axis=-1,
    )


class OneStepFixedPoint:
    """
    The fixed point of the one-step martingale fit (``L = 1``) on the data, the value learned with the advantage.

    The critic of ``benchmarks/model_aware_gain.py`` in a family linear in its parameters, so that its fixed point on
    a data set is one linear solve (LSTD): the value ``V`` of :func:`value_features` and the advantage rate
    ``q = -(b0 + b1 tau) [(a^2 - mu^2) + 2 g(tau) (x - w) (a - mu)]`` with ``(b0 + b1 tau) g(tau) = g0 + g1 tau`` (the
    package's ``QuadraticAdvantage``, linearised; its gain is read at ``tau = 0.5``). The residual
    ``V(x) - V(x') + q h`` (``g(x_T)`` in place of ``V(x')`` at ``T``) is orthogonal to the test functions
    ``dV(x) / dtheta`` and ``d(q h) / dpsi``: the semi-gradient fixed point CT-DDPG's loss has at ``L = 1``. With
    ``weight_floor``, each residual is weighted by ``1 / ((x - w)^2 a^2 + floor)``, the inverse of its variance up to
    the floor (its noise is the value's diffusion ``dV/dx D a dW``, ``dV/dx`` proportional to ``x - w``): weights that
    depend on the start state and action keep the fixed point at the truth. With ``weights_at_policy_action`` the
    weight is that variance at the policy's action ``mu`` in place of the action taken: a function of the state
    alone, uncorrelated with the exploration draw.
    """

    n_value = 5

    def __init__(self, replicates: int, weight_floor: float | None, weights_at_policy_action: bool = False):
        self.weight_floor = weight_floor
        self.weights_at_policy_action = weights_at_policy_action
        n = self.n_value + 4
        self.matrix = np.zeros((replicates, n, n))
        self.vector = np.zeros((replicates, n))

    def add(
        self,
        x: np.ndarray,
        action: np.ndarray,
        next_x: np.ndarray,
        policy_action: np.ndarray,
        remaining: float,
        h: float,
        last_step: bool,
    ) -> None:
        start = value_features(x, remaining)
        if last_step:
            bootstrap, payoff = np.zeros_like(start), PROBLEM.terminal_payoff(next_x)
        else:
            bootstrap, payoff = value_features(next_x, remaining - h), np.zeros_like(x)
        curvature = (action**2 - policy_action**2) * h
        cross = 2 * (x - W) * (action - policy_action) * h
        advantage = np.stack([curvature, curvature * remaining, cross, cross * remaining], axis=-1)
        tests = np.concatenate([start, advantage], axis=-1)
        regressors = np.concatenate([start - bootstrap, advantage], axis=-1)
        if self.weight_floor is not None:
            weighted_action = policy_action if self.weights_at_policy_action else action
            tests = tests / ((x - W) ** 2 * weighted_action**2 + self.weight_floor)[..., None]
        self.matrix += np.einsum("rpi,rpj->rij", tests, regressors)
        self.vector += np.einsum("rpi,rp->ri", tests, payoff)

    def gains(self) -> np.ndarray:
        b0, b1, g0, g1 = np.linalg.solve(self.matrix, self.vector[..., None])[:, self.n_value :, 0].T
        return (g0 + 0.5 * g1) / (b0 + 0.5 * b1)


def simulated_gains(
    rng: np.random.Generator,
    replicates: int,
    episodes: list[int],
    h: float,
    exploration_std: float,
    action_bound: float,
    weight_floor: float,
    behaviour_gains: tuple[float, ...] = (TRUE_GAIN,),
    weights_at_policy_action: bool = False,
) -> dict[int, dict[str, np.ndarray]]:
    """
    Each estimator's gain on each of ``replicates`` data sets, after each number of ``episodes``. The paths act
    around ``k (w - x)``, ``k`` cycling through ``behaviour_gains`` over the paths (the data of older policies in
    a replay buffer); the one-step fits evaluate the policy ``2.5 (w - x)``. With ``weights_at_policy_action``
    also the weighted fit with its weights at the policy's action (``one_step_weighted_at_policy_action``).
    """
    steps_per_episode = round(PROBLEM.T / h)
    path_gains = np.resize(np.asarray(behaviour_gains, dtype=float), PATHS)
    estimators: dict[str, MaximumLikelihood | OneStepFixedPoint] = dict(
        maximum_likelihood=MaximumLikelihood(replicates, h),
        one_step=OneStepFixedPoint(replicates, weight_floor=None),
        one_step_weighted=OneStepFixedPoint(replicates, weight_floor=weight_floor),
    )
    if weights_at_policy_action:
        estimators["one_step_weighted_at_policy_action"] = OneStepFixedPoint(
            replicates, weight_floor=weight_floor, weights_at_policy_action=True
        )
    gains = {}
    for episode in range(1, max(episodes) + 1):
        x = rng.uniform(PROBLEM.x_low, PROBLEM.x_high, (replicates, PATHS))
        for step in range(steps_per_episode):
            policy_action = np.clip(TRUE_GAIN * (W - x), -action_bound, action_bound)
            behaviour_action = np.clip(path_gains * (W - x), -action_bound, action_bound)
            noise = exploration_std * rng.standard_normal(x.shape)
            action = np.clip(behaviour_action + noise, -action_bound, action_bound)
            next_x = PROBLEM.euler_step(x, action, h, rng.standard_normal(x.shape))
            for estimator in estimators.values():
                estimator.add(
                    x=x,
                    action=action,
                    next_x=next_x,
                    policy_action=policy_action,
                    remaining=1.0 - step / steps_per_episode,
                    h=h,
                    last_step=step == steps_per_episode - 1,
                )
            x = next_x
        if episode in episodes:
            gains[episode] = {name: estimator.gains() for name, estimator in estimators.items()}
    return gains


def simulate(args: argparse.Namespace) -> pd.DataFrame:
    rng = np.random.default_rng(args.seed)
    all_gains = simulated_gains(
        rng,
        args.replicates,
        args.episodes_per_path,
        args.h,
        args.exploration_std,
        args.action_bound,
        args.weight_floor,
        tuple(args.behaviour_gains),
        args.weights_at_policy_action,
    )
    rows = []
    for episodes, by_estimator in all_gains.items():
        physical_seconds = episodes * PATHS * PROBLEM.T
        for estimator, gains in by_estimator.items():
            rows.append(
                dict(
                    estimator=estimator,
                    episodes_per_path=episodes,
                    physical_seconds=physical_seconds,
                    replicates=args.replicates,
                    h=args.h,
                    behaviour_gains=" ".join(f"{gain:g}" for gain in args.behaviour_gains),
                    mean=float(gains.mean()),
                    sd=float(gains.std(ddof=1)),
                    cramer_rao_sd=cramer_rao_sd(physical_seconds),
                    within_5pct=float((np.abs(gains - TRUE_GAIN) <= 0.05 * TRUE_GAIN).mean()),
                )
            )
    return pd.DataFrame(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--h", type=float, default=1e-3)
    parser.add_argument(
        "--episodes-per-path",
        type=int,
        nargs="+",
        default=[32, 128, 256, 512],
        help="budgets to report, in episodes of each of the 16 paths (128 = model_aware_gain.py's 128,000 steps)",
    )
    parser.add_argument("--exploration-std", type=float, default=2.0, help="in env units (0.4 of the scaled box of 5)")
    parser.add_argument("--action-bound", type=float, default=5.0)
    parser.add_argument(
        "--weight-floor", type=float, default=0.05, help="floor of the weighted one-step fit's variance (x - w)^2 a^2"
    )
    parser.add_argument(
        "--behaviour-gains",
        type=float,
        nargs="+",
        default=[TRUE_GAIN],
        help="gains the paths act with, cycled over the 16 paths (default: the true 2.5; older policies' data: 0.5 1.5 2.5)",
    )
    parser.add_argument(
        "--weights-at-policy-action",
        action="store_true",
        help="also the weighted fit with the variance read at the policy's action (weights uncorrelated with the noise)",
    )
    parser.add_argument("--replicates", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--output", default=None)
    args = parser.parse_args()
    if min(args.episodes_per_path) < 1:
        raise ValueError(f"--episodes-per-path must be positive, got {args.episodes_per_path}.")
    table = simulate(args)
    print(table.to_string(index=False, float_format=lambda v: f"{v:.4f}"))
    if args.output:
        table.to_csv(args.output, index=False)


if __name__ == "__main__":
    main()
