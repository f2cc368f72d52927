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
the ``episodes`` column counts single paths' episodes, 16 per 1,000 vector steps),
``--batch-size`` the windows per gradient step.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any, cast

import pandas as pd
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.utils import LinearSchedule

from sb3_ct import CTDDPG
from sb3_ct.common.martingale import windowed_martingale_target
from sb3_ct.ctddpg.ctddpg import DEFAULT_EXPLORATION_STD, OU_SIGMA, OU_THETA
from sb3_ct.ctddpg.lq_policies import LinearQuadraticPolicy, QuadraticAdvantage, QuadraticValue
from sb3_ct.envs import LQVecEnv
from sb3_ct.envs.lq import MODEL_AWARE, LQProblem

N_PATHS = 16


class GainLog(BaseCallback):
    def __init__(self, every: int, seed: int, h: float, settings: dict):
        super().__init__()
        self.every, self.seed, self.h, self.settings = every, seed, h, settings
        self.rows: list[dict] = []

    def _on_step(self) -> bool:
        if self.n_calls % self.every == 0:
            policy = cast(LinearQuadraticPolicy, self.model.policy)
            gain = policy.actor.gain.item()
            advantage, value = cast(QuadraticAdvantage, policy.critic.advantage), cast(QuadraticValue, policy.critic.value)
            # the critic's own parameters show whether the actor waits on the advantage's scale (greedy gain near
            # the actor's while the scale is too large) or follows a wrong slope (greedy gain away from 2.5)
            critic = dict(
                critic_gain=advantage.gain.item(),
                critic_log_scale=advantage.log_scale[0].item(),
                critic_time_slope=advantage.log_scale[1].item(),
                value_log_scale=value.theta[0].item(),
                value_time_slope=value.theta[1].item(),
            )
            episodes = self.n_calls * N_PATHS * self.h  # T = 1
            self.rows.append(
                dict(seed=self.seed, vector_steps=self.n_calls, episodes=episodes, gain=gain, **critic, **self.settings)
            )
            print(
                f"seed {self.seed}: {episodes:6.0f} episodes, gain {gain:7.3f}, critic's gain {critic['critic_gain']:7.3f},"
                f" log-scale {critic['critic_log_scale']:6.2f} (true log 0.04 = -3.22)",
                flush=True,
            )
        return True


class DiffusionWeightedCTDDPG(CTDDPG):
    """
    CT-DDPG whose martingale loss weighs each one-step window by ``1 / ((x - w)^2 a^2 + floor)``, normalized to mean 1
    over the batch: the inverse of its residual's variance up to the floor, as the residual's noise here is the value's
    diffusion ``dV/dx * D a dW`` with ``dV/dx`` proportional to ``x - w`` (a weighted least-squares fit; weights that
    depend on the window's start state and action only keep the loss's fixed point, whose residual has mean 0 given
    them). It uses this problem's form (the diffusion proportional to the action), as ``LinearQuadraticPolicy`` does.
    """

    def __init__(self, *args, weight_floor: float, **kwargs):
        super().__init__(*args, **kwargs)
        self.weight_floor = weight_floor
        self._weights: th.Tensor | None = None

    def martingale_target(self, windows, start_policy_actions):
        deviation = windows.observations[:, 0, 0] - MODEL_AWARE["w"]
        action = windows.actions[:, 0, 0] * float(self.action_space.high[0])
        weights = 1.0 / (deviation**2 * action**2 + self.weight_floor)
        self._weights = weights / weights.mean()
        return super().martingale_target(windows, start_policy_actions)

    def _value_losses(self, value_net, start_states, target, terminal):
        assert self._weights is not None
        if terminal is None:
            return (self._weights * (value_net(start_states) - target) ** 2).mean(), th.zeros((), device=self.device)
        values = value_net(th.cat([start_states, terminal.observations]))
        start_values, terminal_values = values.split([len(start_states), len(terminal.observations)])
        martingale_loss = (self._weights * (start_values - target) ** 2).mean()
        return martingale_loss, ((terminal_values - terminal.terminal_rewards) ** 2).mean()


class OneStepAdvantageCTDDPG(CTDDPG):
    """
    A prototype estimator: the value network learns from the full window (every advantage rate in its target as a
    value, as with ``"window_start"``), the advantage network from the one-step residual at every step of the window,
    ``V'(x_l) - [h (r_l - q_l) + exp(-beta h) V'(x_{l+1})]`` with ``V'`` the target value network (the window's
    bootstrap after its last step). Each step's test function ``dq_l / dpsi`` meets its own increment only, so the
    estimator is unbiased at the true ``V`` and uses every step; the value's drift is fitted over ``L`` steps,
    whose noise grows like ``sqrt(L h)`` and its signal like ``L h``. Built on ``"tail"`` (every rate keeps its
    gradient).
    """

    _step_residuals: th.Tensor

    def martingale_target(self, windows, start_policy_actions):
        assert self.dt is not None
        batch, length = windows.mask.shape
        rates = self._advantage_rates(windows, start_policy_actions)
        with th.no_grad():
            bootstrap = self.value_target(windows.next_observations)
            flat = windows.observations.reshape(batch * length, *windows.observations.shape[2:])
            state_values = self.value_target(flat).reshape(batch, length)
        end = th.where(windows.terminated > 0.5, windows.terminal_rewards, bootstrap)
        last = windows.mask.sum(dim=1).long() - 1
        next_values = th.cat([state_values[:, 1:], end[:, None]], dim=1)
        next_values[th.arange(batch), last] = end
        step_targets = (windows.rewards - rates) * self.dt + math.exp(-self.discount_rate * self.dt) * next_values
        self._step_residuals = (state_values - step_targets) * windows.mask
        return windowed_martingale_target(
            windows.rewards,
            rates.detach(),
            windows.mask,
            bootstrap,
            windows.terminated,
            windows.terminal_rewards,
            dt=self.dt,
            discount_rate=self.discount_rate,
        )

    def _split_tail_targets(self, windows, targets):
        return targets, (self._step_residuals**2).sum(dim=1).mean()


class FastValueCTDDPG(CTDDPG):
    """
    CT-DDPG whose value network learns ``value_lr_factor`` times as fast as the advantage network (two parameter groups
    of the critic's optimizer): the value's time slope sets where the gain's fixed point is here, and it moves slowly.
    """

    def __init__(self, *args, value_lr_factor: float, **kwargs):
        self.value_lr_factor = value_lr_factor
        super().__init__(*args, **kwargs)

    def _setup_model(self) -> None:
        super()._setup_model()
        optimizer = self.critic.optimizer
        value_parameters = list(self.critic.value.parameters())
        others = [p for p in self.critic.parameters() if all(p is not v for v in value_parameters)]
        self.critic.optimizer = type(optimizer)([{"params": others}, {"params": value_parameters}], **optimizer.defaults)

    def _update_learning_rate(self, optimizers) -> None:
        super()._update_learning_rate(optimizers)
        self.critic.optimizer.param_groups[1]["lr"] *= self.value_lr_factor


def effective_exploration_std(args: argparse.Namespace) -> float:
    """The exploration noise's (stationary) std in the scaled action space."""
    if args.exploration_std is not None:
        return args.exploration_std
    return DEFAULT_EXPLORATION_STD if args.action_noise == "default" else OU_SIGMA / math.sqrt(2 * OU_THETA)


def run(seed: int, args: argparse.Namespace) -> list[dict]:
    problem = LQProblem(**MODEL_AWARE)
    env = LQVecEnv(num_envs=N_PATHS, h=args.h, seed=seed, **MODEL_AWARE)
    # the prototypes, one at a time
    algorithm: type[CTDDPG] = CTDDPG
    extra: dict[str, Any] = {}
    advantage_gradient = args.advantage_gradient
    if args.weight_floor is not None:
        algorithm, extra = DiffusionWeightedCTDDPG, dict(weight_floor=args.weight_floor)
    elif advantage_gradient == "one_step":
        algorithm, advantage_gradient = OneStepAdvantageCTDDPG, "tail"
    elif args.value_lr_factor != 1.0:
        algorithm, extra = FastValueCTDDPG, dict(value_lr_factor=args.value_lr_factor)
    model = algorithm(
        LinearQuadraticPolicy,
        env,
        learning_rate=LinearSchedule(args.learning_rate, args.final_learning_rate, 1.0),
        window_length=args.window_length,
        advantage_gradient=advantage_gradient,
        later_step_samples=args.later_step_samples,
        discount_rate=problem.beta,
        terminal_weight=1.0,
        learning_starts=100 * N_PATHS,
        action_noise=args.action_noise,
        exploration_std=args.exploration_std,
        policy_kwargs=dict(target=MODEL_AWARE["w"]),
        buffer_size=args.buffer_size,
        batch_size=args.batch_size,
        seed=seed,
        **extra,
    )
    settings = dict(
        advantage_gradient=args.advantage_gradient,
        window_length=args.window_length,
        later_step_samples=args.later_step_samples,
        action_noise=args.action_noise,
        exploration_std=effective_exploration_std(args),
        learning_rate=args.learning_rate,
        final_learning_rate=args.final_learning_rate,
        buffer_size=args.buffer_size,
        batch_size=args.batch_size,
        weight_floor=args.weight_floor,
        value_lr_factor=args.value_lr_factor,
    )
    log = GainLog(args.log_every, seed, args.h, settings)
    model.learn(args.vector_steps * N_PATHS, callback=log)
    return log.rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    parser.add_argument("--h", type=float, default=1e-3)
    parser.add_argument("--vector-steps", type=int, default=32_000)
    parser.add_argument("--log-every", type=int, default=2000)
    parser.add_argument("--window-length", type=int, default=100)
    parser.add_argument("--advantage-gradient", default="window", choices=["window", "window_start", "tail", "one_step"])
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
        "--weight-floor",
        type=float,
        default=None,
        help="weigh each one-step window by 1 / ((x - w)^2 a^2 + floor) (default: unweighted)",
    )
    parser.add_argument(
        "--value-lr-factor", type=float, default=1.0, help="the value network's learning rate over the advantage's"
    )
    parser.add_argument("--output", type=Path, default=None)
    args = parser.parse_args()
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
