"""
CT-DDPG's own critic fitted on fixed data of the model-aware LQ problem: how far the package's estimator lands from
the true gain when no learning loop is involved.

    python benchmarks/model_aware_critic_fit.py --h 1e-2 --episodes-per-path 128 --replicates 8 \
        --output results/model_aware_critic_fit.csv

Each replicate collects a data set with the policy held at the true gain 2.5 (``LinearQuadraticPolicy`` with
``gain_init=2.5``, no gradient step; 16 paths, Gaussian exploration of ``--exploration-std`` in the scaled box, as
``benchmarks/model_aware_gain.py``'s one-step command), then fits CT-DDPG's critic on it twice, unweighted and with
``sb3_ct.experimental.ResidualWeightedCTDDPG``: one-step windows, ``"window_start"``, no target network (``tau = 1``),
the actor frozen at 2.5, batches of ``--batch-size`` windows for ``--fit-steps`` gradient steps with the learning rate
decayed linearly from 3e-3 to 1e-5. The critic starts at the true parameters, and the fit is run long enough to leave
them: the ``gain_trace`` column (the critic's gain every 500 steps) shows it settle at the data's own fixed point.
``--start-gain`` and ``--start-value-time-slope`` start it elsewhere in the family (does the fit come back to the
data's fixed point?), ``--optimizer natural_adam`` fits the critic with ``NaturalAdam`` in place of Adam, ``--paths``
and ``--env-seed`` choose the data (the same as ``model_aware_gain.py``'s ``--n-paths`` and ``--env-seed`` give that
run's Brownian draws), ``--fits`` which fits to run.
Compare the sd over replicates with ``benchmarks/probes/model_aware_gain_floor.py``'s one-step fixed point (the same estimator
solved exactly in a linear family) and with the learning runs of ``benchmarks/model_aware_gain.py``.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
import pandas as pd
import torch as th
from stable_baselines3.common.utils import LinearSchedule

from sb3_ct import CTDDPG
from sb3_ct.common.noise import GaussianActionNoise
from sb3_ct.ctddpg.lq_policies import LinearQuadraticPolicy
from sb3_ct.envs import LQVecEnv
from sb3_ct.envs.lq import MODEL_AWARE
from sb3_ct.experimental import NaturalAdam, ResidualWeightedCTDDPG

TRUE_GAIN = MODEL_AWARE["B"] / MODEL_AWARE["D"] ** 2
TRUE_VALUE_TIME_SLOPE = -(MODEL_AWARE["B"] ** 2) / MODEL_AWARE["D"] ** 2
PATHS = 16
TRACE_EVERY = 500
FIT_LEARNING_RATES = (3e-3, 1e-5)  # the fit's rate, decayed linearly from the first to the second


def natural_adam_for_the_critic(model: CTDDPG, damping: float | None = None) -> NaturalAdam:
    """``NaturalAdam`` for the critic's parameters, its full matrix from the first step: a fit that starts near its
    fixed point (far from any fit it cannot start a critic, see ``NaturalAdam``'s ``adam_steps``). ``damping``:
    ``None`` for ``NaturalAdam``'s default."""
    if damping is None:
        return NaturalAdam(model.critic.parameters(), lr=model.lr_schedule(1.0))
    return NaturalAdam(model.critic.parameters(), lr=model.lr_schedule(1.0), damping=damping)


def make_model(env: LQVecEnv, transitions: int, weighted: bool, exploration_std: float, seed: int) -> CTDDPG:
    """CT-DDPG with the model-aware policy held at the true gain: it collects data without a gradient step."""
    return (ResidualWeightedCTDDPG if weighted else CTDDPG)(
        LinearQuadraticPolicy,
        env,
        learning_rate=LinearSchedule(*FIT_LEARNING_RATES, 1.0),
        window_length=1,
        advantage_gradient="window_start",
        discount_rate=0.0,
        terminal_weight=1.0,
        learning_starts=0,  # SB3 acts uniformly at random before learning_starts
        action_noise=GaussianActionNoise(exploration_std),
        policy_kwargs=dict(target=MODEL_AWARE["w"], gain_init=TRUE_GAIN),
        buffer_size=transitions + 1,
        gradient_steps=0,
        tau=1.0,
        critic_warmup_steps=2**62,  # the actor never steps
        seed=seed,
    )


def start_at(policy: LinearQuadraticPolicy, gain: float = TRUE_GAIN, time_slope: float = TRUE_VALUE_TIME_SLOPE) -> None:
    """
    The critic's parameters of the family's member ``q = -0.04 exp(s tau) (a + K (x - w))^2``, ``V = -exp(s tau)
    (x - w)^2`` with gain ``K`` and time slope ``s``; the defaults are the truth (2.5, -0.25). The actor is left
    where it is (it does not step): the gain a critic prefers does not depend on the policy it evaluates here.
    """
    advantage, value = policy.quadratic_critic()
    with th.no_grad():
        advantage.log_scale.copy_(th.tensor([math.log(MODEL_AWARE["D"] ** 2), time_slope]))
        advantage.gain.fill_(gain)
        value.theta.copy_(th.tensor([0.0, time_slope, 0.0]))
        policy.value_target.load_state_dict(policy.critic.value.state_dict())


def fit(
    model: CTDDPG,
    fit_steps: int,
    batch_size: int,
    start: tuple[float, float] | None = (TRUE_GAIN, TRUE_VALUE_TIME_SLOPE),
) -> list[float]:
    """The critic's gradient steps on the model's buffer from ``start`` (the family's gain and time slope, see
    ``start_at``; ``None``: from where the critic is), the rate following the model's schedule over them; the gain
    every 500 steps."""
    policy = model.policy
    assert isinstance(policy, LinearQuadraticPolicy)
    if start is not None:
        start_at(policy, *start)
    trace = []
    chunks = max(1, fit_steps // TRACE_EVERY)
    for chunk in range(chunks):
        model._current_progress_remaining = 1.0 - chunk / chunks  # the schedule SB3's learn() would follow
        model.train(gradient_steps=TRACE_EVERY, batch_size=batch_size)
        trace.append(policy.quadratic_critic()[0].gain.item())
    return trace


def replicate(index: int, args: argparse.Namespace) -> list[dict]:
    """One data set and the fits of ``args.fits`` (unweighted, weighted) on it."""
    steps = round(args.episodes_per_path / args.h)
    rows, data = [], None
    for weighted in (fit_name == "weighted" for fit_name in args.fits):
        env = LQVecEnv(num_envs=args.paths, h=args.h, seed=index, action_bound=5.0, **MODEL_AWARE)
        model = make_model(env, steps * args.paths, weighted, args.exploration_std, seed=args.seed + index)
        env_seed = args.seed + 1000 + index if args.env_seed is None else args.env_seed + index
        if data is None:
            env.seed(env_seed)  # SB3 seeds the env with the model's seed on construction
            model.learn(steps * args.paths)
            data = model.replay_buffer
        else:
            model.replay_buffer = data  # the same data set for both fits
            model._setup_learn(0)  # the logger that train() writes to, as learn() would set it up
        if args.optimizer == "natural_adam":
            # the critic alone, after the data are in: the fit starts near its fixed point, where NaturalAdam helps
            model.critic.optimizer = natural_adam_for_the_critic(model, args.damping)
        trace = fit(model, args.fit_steps, args.batch_size, (args.start_gain, args.start_value_time_slope))
        policy = model.policy
        assert isinstance(policy, LinearQuadraticPolicy)
        rows.append(
            dict(
                replicate=index,
                seed=args.seed + index,
                env_seed=env_seed,
                h=args.h,
                episodes_per_path=args.episodes_per_path,
                seconds=args.episodes_per_path * args.paths,
                paths=args.paths,
                start_gain=args.start_gain,
                start_value_time_slope=args.start_value_time_slope,
                residual_weighting=weighted,
                gain=trace[-1],
                value_time_slope=policy.quadratic_critic()[1].theta[1].item(),
                gain_trace=" ".join(f"{g:.3f}" for g in trace),
                exploration_std=args.exploration_std,
                fit_steps=args.fit_steps,
                batch_size=args.batch_size,
                optimizer=args.optimizer,
                damping=args.damping if args.optimizer == "natural_adam" else None,
            )
        )
        fit_name = "weighted" if weighted else "unweighted"
        print(f"replicate {index}, {fit_name}: gain {trace[-1]:.3f} (trace {rows[-1]['gain_trace']})", flush=True)
    return rows


def make_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--h", type=float, default=1e-2)
    parser.add_argument("--episodes-per-path", type=int, default=128, help="128: 2,048 s of data over the 16 paths")
    parser.add_argument("--replicates", type=int, default=8)
    parser.add_argument("--exploration-std", type=float, default=0.4, help="in the scaled action box (0.4 of 5 is 2)")
    parser.add_argument("--fit-steps", type=int, default=4000)
    parser.add_argument("--batch-size", type=int, default=8192)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--paths", type=int, default=PATHS, help="paths simulated side by side")
    parser.add_argument(
        "--env-seed",
        type=int,
        default=None,
        help="seed of replicate 0's paths (replicate i: + i); default 1000 + --seed. With model_aware_gain.py's "
        "--n-paths and --env-seed the same, the data hold that run's Brownian draws",
    )
    parser.add_argument("--fits", nargs="+", choices=["unweighted", "weighted"], default=["unweighted", "weighted"])
    parser.add_argument("--start-gain", type=float, default=TRUE_GAIN, help="the critic's gain at the fit's start")
    parser.add_argument(
        "--start-value-time-slope",
        type=float,
        default=TRUE_VALUE_TIME_SLOPE,
        help="the value's (and the advantage scale's) time slope at the start (truth -0.25)",
    )
    parser.add_argument(
        "--optimizer",
        choices=["adam", "natural_adam"],
        default="adam",
        help="the critic's optimizer during the fit (NaturalAdam: sb3_ct.experimental)",
    )
    parser.add_argument("--damping", type=float, default=1e-4, help="NaturalAdam's damping")
    parser.add_argument("--output", type=Path, default=None)
    return parser


def main() -> None:
    args = make_parser().parse_args()
    th.set_num_threads(1)
    table = pd.DataFrame([row for index in range(args.replicates) for row in replicate(index, args)])
    for weighted, group in table.groupby("residual_weighting"):
        gains = group["gain"].to_numpy()
        within = np.mean(np.abs(gains - TRUE_GAIN) <= 0.05 * TRUE_GAIN)
        fit_name = "weighted" if weighted else "unweighted"
        spread = f"sd {gains.std(ddof=1):.3f}" if len(gains) > 1 else "one replicate"
        print(f"{fit_name}: mean {gains.mean():.3f}, {spread}, within 5 % {within:.0%}")
    if args.output is not None:
        args.output.parent.mkdir(parents=True, exist_ok=True)
        table.to_csv(args.output, index=False)


if __name__ == "__main__":
    main()
