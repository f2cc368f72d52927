"""
CT-DDPG's learned gain along training on the model-aware LQ problem (true gain 2.5), several seeds.

    python benchmarks/model_aware_gain.py --seeds 0 1 --vector-steps 32000 --output results/model_aware_gain.csv

The settings of ``benchmarks/lq_section51.py`` (``LinearQuadraticPolicy``, 16 paths, ``h = 1e-3``, ``L = 100``,
learning rate 3e-3, ``terminal_weight = 1``, ``advantage_gradient`` as given, ``"window"`` by default), run
longer, with the gain recorded every ``--log-every`` vector steps: does it settle within 5 % of 2.5?
``--action-noise ou`` explores with CT-DDPG's Ornstein-Uhlenbeck process in physical time (``--exploration-std``
its stationary std, default 0.39 in the scaled action space) in place of i.i.d. Gaussian noise of 0.1;
``--final-learning-rate`` decays the learning rate linearly to it over the run; ``--later-step-samples`` has the
``"window_start"`` target evaluate that many of a window's later steps (default: every one, as CT-DDPG's default
and the runs in ``docs/figures/model_aware_gain.csv``; Pendulum's zoo entry draws 2); ``--buffer-size`` sets the
replay buffer's capacity (SB3's 1M transitions hold the last 62 episodes of each of the 16 paths at ``h = 1e-3``;
the ``episodes`` column counts single paths' episodes, 16 per 1,000 vector steps), ``--n-paths`` the paths
simulated side by side (16 by default; 64 at the same vector steps gives four times the experience),
``--batch-size`` the windows per gradient step, ``--gradient-steps`` the gradient steps per vector step,
``--action-bound`` the env's action box (the noise scales with it), ``--env-seed`` the paths' own seed (initial
states and Brownian increments; default: the run's seed), ``--tau`` the target value network's soft update (1: none),
``--residual-weighting`` CT-DDPG's inverse-variance weights of the residuals (with ``--residual-variance-floor``),
``--centred-test-function`` centres the advantage's test function on the exploration
noise, ``--average-rates`` logs the gain of the actor's moving average at each rate per gradient step (columns
``average_gain_<rate>``: what ``CTDDPG(actor_average_rate=rate)`` would predict with, kept beside training).
Each row also holds ``data_gain``, the gain the maximum-likelihood estimate from the transitions collected so far gives
(``GainLog.data_gain``): what an efficient estimator would have learned from the run's own data.
``--final-fit-steps`` then holds the actor and fits the critic on the run's own buffer, from where it ended and from
the true parameters (``final_fits``): is a seed's end error the fit's fixed point on its data, or where the run left
the fit?
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any, cast

import numpy as np
import pandas as pd
import torch as th
from model_aware_critic_fit import FIT_LEARNING_RATES, TRUE_GAIN, TRUE_VALUE_TIME_SLOPE, fit, natural_adam_for_the_critic
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.utils import LinearSchedule

from sb3_ct import CTDDPG
from sb3_ct.common.noise import GaussianActionNoise, OrnsteinUhlenbeckTimeNoise
from sb3_ct.common.policies import make_optimizer
from sb3_ct.ctddpg.lq_policies import LinearQuadraticPolicy
from sb3_ct.envs import LQVecEnv
from sb3_ct.envs.lq import MODEL_AWARE, LQProblem
from sb3_ct.experimental import NaturalAdam, ResidualWeightedCTDDPG
from sb3_ct.experimental.residual_weighting import DEFAULT_RESIDUAL_VARIANCE_FLOOR

OU_DEFAULTS = OrnsteinUhlenbeckTimeNoise()  # the physical-time OU's default sigma and theta
N_PATHS = 16  # lq_section51.py's paths; --n-paths changes it
LEARNING_STARTS_VECTOR_STEPS = 100
OPTIMIZERS: dict[str, type[th.optim.Optimizer]] = dict(adam=th.optim.Adam, natural_adam=NaturalAdam)


def critic_updates_before(vector_step: int, gradient_steps: int) -> int:
    """The critic's updates before ``vector_step``'s: SB3 trains after each rollout past ``learning_starts``."""
    return max(0, vector_step - LEARNING_STARTS_VECTOR_STEPS - 1) * gradient_steps


class GainLog(BaseCallback):
    """
    The actor's gain and the critic's parameters every ``every`` vector steps; with ``average_rates`` also the gain
    of each exponential moving average of the actor (``average_gain_<rate>``), kept as ``CTDDPG(actor_average_rate=
    rate)`` keeps its average (the gain is the actor's only weight), beside training without changing it.
    """

    def __init__(
        self, every: int, seed: int, h: float, n_paths: int, settings: dict, average_rates: list[float] | None = None
    ):
        super().__init__()
        self.every, self.seed, self.h, self.n_paths, self.settings = every, seed, h, n_paths, settings
        self.rows: list[dict] = []
        self.average_gains: dict[float, float | None] = {rate: None for rate in average_rates or []}
        self._n_updates = 0
        self._increment_ratio_sum, self._transitions = 0.0, 0

    def _update_data_estimate(self) -> None:
        """Add this step's transitions to the data's maximum-likelihood estimate of the gain (see ``data_gain``)."""
        actions = self.locals["actions"].reshape(-1).astype(np.float64)
        before = cast(np.ndarray, self.model._last_obs)[:, 0].astype(np.float64)  # SB3 updates it after the callback
        after = self.locals["new_obs"][:, 0].astype(np.float64)
        for i in np.flatnonzero(self.locals["dones"]):  # every path ends together, once per 1 / h steps
            after[i] = self.locals["infos"][i]["terminal_observation"][0]
        # dx / a = B h + D sqrt(h) xi exactly; actions near 0 only amplify the observations' float32 rounding
        kept = np.abs(actions) > 1e-6
        self._increment_ratio_sum += float(np.sum((after - before)[kept] / actions[kept]))
        self._transitions += int(kept.sum())

    def data_gain(self) -> float:
        """
        The gain ``B / D^2`` with ``B`` estimated by maximum likelihood from every transition so far (``D`` known:
        at small ``h`` the paths' quadratic variation gives it almost exactly): on this problem ``dx / a = B h + D
        sqrt(h) xi``, so the estimate is the mean of ``dx / (a h)`` and its error is ``D`` times the mean of the
        paths' Brownian draws over ``sqrt(h)``. What an efficient estimator learns from the same data (sd ``1 / (D
        sqrt(seconds))``, the Cramér-Rao floor of ``benchmarks/probes/model_aware_gain_floor.py``): the run's gain minus
        it is the fit's own error.
        """
        if self._transitions == 0:
            return math.nan
        drift = self._increment_ratio_sum / (self._transitions * self.h)
        return drift / MODEL_AWARE["D"] ** 2

    def _update_averages(self, gain: float) -> None:
        steps = self.model._n_updates - self._n_updates
        self._n_updates = self.model._n_updates
        for rate, average in self.average_gains.items():
            # k gradient steps at rate r weigh the current gain 1 - (1 - r)^k; the average starts at the initial gain
            self.average_gains[rate] = gain if average is None else average + (1 - (1 - rate) ** steps) * (gain - average)

    def _on_step(self) -> bool:
        policy = cast(LinearQuadraticPolicy, self.model.policy)
        gain = policy.actor.gain.item()
        if self.average_gains:
            self._update_averages(gain)
        self._update_data_estimate()
        if self.n_calls % self.every == 0:
            advantage, value = policy.quadratic_critic()
            # the critic's own parameters show whether the actor waits on the advantage's scale (greedy gain near
            # the actor's while the scale is too large) or follows a wrong slope (greedy gain away from 2.5)
            critic = dict(
                critic_gain=advantage.gain.item(),
                critic_log_scale=advantage.log_scale[0].item(),
                critic_time_slope=advantage.log_scale[1].item(),
                value_log_scale=value.theta[0].item(),
                value_time_slope=value.theta[1].item(),
            )
            episodes = self.n_calls * self.n_paths * self.h  # T = 1
            averages = {f"average_gain_{rate:g}": average for rate, average in self.average_gains.items()}
            self.rows.append(
                dict(
                    seed=self.seed,
                    vector_steps=self.n_calls,
                    episodes=episodes,
                    gain=gain,
                    data_gain=self.data_gain(),
                    **averages,
                    **critic,
                    **self.settings,
                )
            )
            print(
                f"seed {self.seed}: {episodes:6.0f} episodes, gain {gain:7.3f}, critic's gain {critic['critic_gain']:7.3f},"
                f" log-scale {critic['critic_log_scale']:6.2f} (true log 0.04 = -3.22)",
                flush=True,
            )
        return True


def effective_exploration_std(args: argparse.Namespace) -> float:
    """The exploration noise's (stationary) std in the scaled action space."""
    if args.exploration_std is not None:
        return args.exploration_std
    return 0.1 if args.action_noise == "default" else OU_DEFAULTS.sigma / math.sqrt(2 * OU_DEFAULTS.theta)


def make_action_noise(args: argparse.Namespace) -> GaussianActionNoise | OrnsteinUhlenbeckTimeNoise:
    """``--action-noise``: Gaussian of ``--exploration-std`` (default 0.1), or the physical-time OU of that std."""
    std = effective_exploration_std(args)
    if args.action_noise == "default":
        return GaussianActionNoise(std)
    theta = OU_DEFAULTS.theta
    return OrnsteinUhlenbeckTimeNoise(sigma=std * math.sqrt(2 * theta), theta=theta)


def run(seed: int, args: argparse.Namespace) -> list[dict]:
    problem = LQProblem(**MODEL_AWARE)
    env_seed = seed if args.env_seed is None else args.env_seed
    optimizer_kwargs: dict[str, Any] = {} if args.damping is None else dict(damping=args.damping)
    if args.natural_adam_from is not None:
        if args.optimizer != "natural_adam":
            raise ValueError("--natural-adam-from sets NaturalAdam's Adam steps: pass it with --optimizer natural_adam.")
        # NaturalAdam's first steps are Adam's: the critic's full matrix from that vector step on (the actor's one
        # parameter and the variance network's many keep Adam's update throughout)
        optimizer_kwargs["adam_steps"] = critic_updates_before(args.natural_adam_from, args.gradient_steps)
    policy_optimizer = OPTIMIZERS[args.optimizer]
    env = LQVecEnv(num_envs=args.n_paths, h=args.h, seed=seed, action_bound=args.action_bound, **MODEL_AWARE)
    weighting = dict(residual_variance_floor=args.residual_variance_floor) if args.residual_weighting else {}
    model = (ResidualWeightedCTDDPG if args.residual_weighting else CTDDPG)(
        LinearQuadraticPolicy,
        env,
        learning_rate=LinearSchedule(args.learning_rate, args.final_learning_rate, 1.0),
        window_length=args.window_length,
        advantage_gradient=args.advantage_gradient,
        later_step_samples=args.later_step_samples,
        discount_rate=problem.beta,
        terminal_weight=1.0,
        learning_starts=LEARNING_STARTS_VECTOR_STEPS * args.n_paths,
        action_noise=make_action_noise(args),
        policy_kwargs=dict(
            target=MODEL_AWARE["w"],
            optimizer_class=policy_optimizer,
            optimizer_kwargs=optimizer_kwargs if policy_optimizer is NaturalAdam else {},
        ),
        buffer_size=args.buffer_size,
        batch_size=args.batch_size,
        gradient_steps=args.gradient_steps,
        tau=args.tau,
        centred_test_function=args.centred_test_function,
        seed=seed,
        **weighting,
    )
    # SB3 seeds the env with the model's seed on construction: the paths' own seed goes in after it
    env.seed(env_seed)
    settings = dict(
        h=args.h,
        n_paths=args.n_paths,
        advantage_gradient=args.advantage_gradient,
        window_length=args.window_length,
        later_step_samples=args.later_step_samples,
        action_noise=args.action_noise,
        exploration_std=effective_exploration_std(args),
        learning_rate=args.learning_rate,
        final_learning_rate=args.final_learning_rate,
        buffer_size=args.buffer_size,
        batch_size=args.batch_size,
        gradient_steps=args.gradient_steps,
        tau=args.tau,
        residual_weighting=args.residual_weighting,
        residual_variance_floor=args.residual_variance_floor,
        centred_test_function=args.centred_test_function,
        optimizer=args.optimizer,
        damping=args.damping,
        natural_adam_from=args.natural_adam_from,
        action_bound=args.action_bound,
        env_seed=env_seed,
    )
    log = GainLog(args.log_every, seed, args.h, args.n_paths, settings, args.average_rates)
    model.learn(args.vector_steps * args.n_paths, callback=log)
    if args.final_fit_steps:
        log.rows[-1].update(final_fits(model, args))
    return log.rows


def final_fits(model: CTDDPG, args: argparse.Namespace) -> dict[str, Any]:
    """
    The critic fitted on the run's own buffer with the actor held, ``args.final_fit_steps`` steps of
    ``args.final_fit_batch_size`` windows (default: the run's batch) with ``model_aware_critic_fit.py``'s rate
    (decayed from 3e-3 to 1e-5), twice: from where the run ended (its optimizer's state kept) and from the true
    parameters (a fresh optimizer of the run's kind: ``NaturalAdam``'s full matrix from the first step, or Adam). The
    first shows whether the run's end error relaxes once the actor stops following the critic, the second where the
    fit's fixed point on these data lies; with the gain every 500 steps (``*_trace``).
    """
    policy = cast(LinearQuadraticPolicy, model.policy)
    model.critic_warmup_steps = 2**62  # the actor never steps again
    model.lr_schedule = LinearSchedule(*FIT_LEARNING_RATES, 1.0)
    batch_size = args.batch_size if args.final_fit_batch_size is None else args.final_fit_batch_size
    columns: dict[str, Any] = dict(final_fit_steps=args.final_fit_steps, final_fit_batch_size=batch_size)
    for name, start in (("from_end", None), ("from_truth", (TRUE_GAIN, TRUE_VALUE_TIME_SLOPE))):
        if start is not None:
            if args.optimizer == "natural_adam":
                model.critic.optimizer = natural_adam_for_the_critic(model, args.damping)
            else:
                model.critic.optimizer = make_optimizer(th.optim.Adam, model.critic.parameters(), model.lr_schedule(1.0), {})
        trace = fit(model, args.final_fit_steps, batch_size, start)
        columns[f"final_fit_{name}"] = trace[-1]
        columns[f"final_fit_{name}_value_time_slope"] = policy.quadratic_critic()[1].theta[1].item()
        columns[f"final_fit_{name}_trace"] = " ".join(f"{gain:.3f}" for gain in trace)
        print(f"seed {model.seed}: the critic's fit on the run's data {name}: gain {trace[-1]:.3f}", flush=True)
    return columns


def make_parser() -> argparse.ArgumentParser:
    """The command line's flags (``parse_args`` leaves ``final_learning_rate`` None for a constant rate)."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    parser.add_argument("--h", type=float, default=1e-3)
    parser.add_argument("--vector-steps", type=int, default=32_000)
    parser.add_argument(
        "--n-paths",
        type=int,
        default=N_PATHS,
        help="paths simulated side by side (16: lq_section51.py's; the experience is n_paths * vector_steps * h seconds)",
    )
    parser.add_argument("--log-every", type=int, default=2000)
    parser.add_argument("--window-length", type=int, default=100)
    parser.add_argument("--advantage-gradient", default="window", choices=["window", "window_start"])
    parser.add_argument(
        "--later-step-samples",
        type=int,
        default=None,
        help="with window_start: later steps of a window the target evaluates (default: every one, as the table's runs)",
    )
    parser.add_argument("--action-noise", default="default", choices=["default", "ou"])
    parser.add_argument("--exploration-std", type=float, default=None, help="default: 0.1 (Gaussian), 0.39 (OU)")
    parser.add_argument("--learning-rate", type=float, default=3e-3)
    parser.add_argument("--final-learning-rate", type=float, default=None, help="default: constant learning rate")
    parser.add_argument(
        "--buffer-size",
        type=int,
        default=1_000_000,
        help="replay buffer capacity in transitions (default SB3's 1M: the last 62 episodes of each path at h = 1e-3)",
    )
    parser.add_argument("--batch-size", type=int, default=256, help="windows per gradient step (SB3's default 256)")
    parser.add_argument(
        "--gradient-steps", type=int, default=1, help="gradient steps per vector step (10 at h = 1e-2 makes h = 1e-3's count)"
    )
    parser.add_argument(
        "--tau",
        type=float,
        default=0.005,
        help="soft update coefficient of the target value network (1: no target network, the value's own output)",
    )
    parser.add_argument(
        "--residual-weighting",
        action="store_true",
        help="weight the residuals by their inverse variance, learned (sb3_ct.experimental.ResidualWeightedCTDDPG)",
    )
    parser.add_argument("--residual-variance-floor", type=float, default=DEFAULT_RESIDUAL_VARIANCE_FLOOR)
    parser.add_argument(
        "--centred-test-function",
        action="store_true",
        help="centre the advantage's test function on the exploration noise (CT-DDPG's centred_test_function)",
    )
    parser.add_argument(
        "--optimizer",
        default="adam",
        choices=list(OPTIMIZERS),
        help="the networks' optimizer (policy_kwargs optimizer_class); natural_adam preconditions the critic's few "
        "parameters by the inverse of its gradients' second-moment matrix",
    )
    parser.add_argument(
        "--natural-adam-from",
        type=int,
        default=None,
        help="with --optimizer natural_adam: its first steps are Adam's (NaturalAdam(adam_steps=...)), the critic's "
        "full matrix from this vector step on (the actor and the variance network take Adam's steps throughout)",
    )
    parser.add_argument("--damping", type=float, default=None, help="natural_adam's damping (default: NaturalAdam's, 1e-4)")
    parser.add_argument(
        "--action-bound",
        type=float,
        default=5.0,
        help="the env's action box [-bound, bound] (the exploration std is in its scaled units: 0.4 of 5 is 2)",
    )
    parser.add_argument(
        "--env-seed",
        type=int,
        default=None,
        help="seed of the paths' initial states and Brownian increments (default: the run's seed); the run's seed "
        "still sets the networks' initialization, the exploration noise and the batches",
    )
    parser.add_argument(
        "--average-rates",
        nargs="+",
        type=float,
        default=None,
        help="also log the gain of moving averages of the actor at these rates per gradient step (actor_average_rate)",
    )
    parser.add_argument(
        "--final-fit-steps",
        type=int,
        default=0,
        help="after the run, hold the actor and fit the critic on the run's own buffer this many steps, from where it "
        "ended and from the true parameters (columns final_fit_from_end / final_fit_from_truth on the last row)",
    )
    parser.add_argument(
        "--final-fit-batch-size",
        type=int,
        default=None,
        help="the windows per step of those fits (default: --batch-size)",
    )
    parser.add_argument("--output", type=Path, default=None)
    return parser


def main() -> None:
    args = make_parser().parse_args()
    if args.final_learning_rate is None:
        args.final_learning_rate = args.learning_rate
    th.set_num_threads(1)
    table = pd.DataFrame([row for seed in args.seeds for row in run(seed, args)])
    print(table.pivot(index="episodes", columns="seed", values="gain").to_string(float_format=lambda v: f"{v:.3f}"))
    if args.output is not None:
        args.output.parent.mkdir(parents=True, exist_ok=True)
        table.to_csv(args.output, index=False)


if __name__ == "__main__":
    main()
