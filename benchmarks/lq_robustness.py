"""
CT-DDPG on LQ problems with exact solutions, several seeds: the gap to the optimum and where the policy is wrong.

    python benchmarks/lq_robustness.py --problems model_agnostic general_1 general_2 --h 1e-2 1e-3 \
        --seeds 0 1 2 --variants ctddpg dau --output docs/figures/lq_robustness.csv

Each run trains with the shipped ``zoo_configs/<algo>.yml`` entry of its env (``sb3_ct/ModelAgnosticLQ-v0``
or ``sb3_ct/LQ-v0``: 8 envs, its ``n_timesteps``), then scores the deterministic policy on 4,096 paths
against the optimal feedback ``a*(t, x)`` run on the same paths (common random numbers: the difference
has a small standard error). ``gap`` is the learned policy's integral return minus the optimal one's on
the Euler grid of ``h`` (0 is optimal). It also prints the policy's error on a grid of ``(t, x)``;
``--save-dir`` keeps the models for ``benchmarks/lq_diagnostics.py`` (where, in time, the gap is lost).

``--eval-every N`` also scores the policy every ``N`` env steps during training (on ``--eval-paths`` paths, the
same paths each time) and writes the gap along training to ``--trajectory-output``: whether a run is still
closing in when its budget ends, or settled, or went wrong at some point.

``general_1`` and ``general_2`` are general LQ problems (every coefficient non-zero, a terminal payoff,
``general_1`` discounted) whose optimal gain and offset vary with time.
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import torch as th
import yaml
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.noise import NormalActionNoise
from torch import nn

from sb3_ct import CTDDPG, CTSPG, DAU
from sb3_ct.common.evaluation import evaluate_integral_return
from sb3_ct.common.noise import VectorizedNormalActionNoise
from sb3_ct.common.off_policy import steps_of_duration
from sb3_ct.envs import LQVecEnv
from sb3_ct.envs.lq import MODEL_AGNOSTIC, LQProblem
from sb3_ct.envs.wrappers import TimeFeatureKind
from sb3_ct.zoo.experiment_manager import replace_entry_noise
from sb3_ct.zoo.registration import budget_in_steps, default_config, parse_policy_kwargs

# (env ID of the zoo entry, problem coefficients); the optimal gain goes from -1.06 to -3.41 (general_1),
# from -2.69 to -1.92 (general_2) and from 1.89 to 3.6 (general_3) over [0, T]
PROBLEMS: dict[str, tuple[str, dict[str, float]]] = {
    "model_agnostic": ("sb3_ct/ModelAgnosticLQ-v0", dict(MODEL_AGNOSTIC, beta=0.0)),
    "general_1": ("sb3_ct/LQ-v0", dict(A=-0.5, B=1.0, C=0.2, D=0.3, Q=1.0, R=0.5, S=0.2, G=2.0, w=0.5, beta=0.5)),
    "general_2": ("sb3_ct/LQ-v0", dict(A=0.5, B=0.5, C=0.3, D=0.2, Q=0.5, R=0.2, S=-0.1, G=1.0, w=-0.5, beta=0.0)),
    # chosen on 2026-12-21 after the entry was fixed, as a check on a problem it was not tuned on: the action's
    # drift negative, an unstable state drift, a negative target
    "general_3": ("sb3_ct/LQ-v0", dict(A=0.3, B=-0.8, C=-0.2, D=0.25, Q=0.8, R=0.3, S=-0.15, G=1.5, w=-0.3, beta=0.2)),
}
# The LQ entries' networks and batch before SiLU (and, for sb3_ct/LQ-v0, batches of 1024)
RELU_ENTRY: dict[str, Any] = dict(policy_kwargs=dict(net_arch=[32, 32]), batch_size=256)


class OnlineTailBaseline(CTDDPG):
    """
    The tail estimator as it was before 2026-12-17, for its rows: the online value network, not the target one,
    as the later states' baseline (it diverged: docs/results.md, "the tail estimator").
    """

    def _tail_baseline(self, states: th.Tensor) -> th.Tensor:
        return self.critic.value(states)


# the LQ entries' networks with the advantage_form="quadratic" head
QUADRATIC_ADVANTAGE: dict[str, Any] = dict(net_arch=[32, 32], activation_fn=nn.SiLU, advantage_form="quadratic")


class HeldNormalNoise(VectorizedNormalActionNoise):
    """
    The package's vectorized Gaussian exploration, each draw held for ``hold_steps`` vector steps (a prototype of
    exploration in physical time, ``hold_steps = round(hold_time / h)``); with one step it is that noise.

    :param base_noise: the per-env Gaussian noise
    :param n_envs: number of parallel environments
    :param hold_steps: vector steps each draw is held for
    """

    def __init__(self, base_noise: NormalActionNoise, n_envs: int, hold_steps: int):
        super().__init__(base_noise, n_envs)
        self.hold_steps = hold_steps
        self.calls = 0
        self.draw = np.zeros(0)

    def __call__(self) -> np.ndarray:
        if self.calls % self.hold_steps == 0:
            self.draw = super().__call__()
        self.calls += 1
        return self.draw

    def reset(self, indices: Any = None) -> None:
        """Episodes of the LQ problems end together at ``T``; the hold runs on across them."""


def linear_decay(progress_remaining: float) -> float:
    """The entries' learning rate 1e-3 decayed linearly to 0 over training (SB3's schedule convention)."""
    return 1e-3 * progress_remaining


def anneal_last_third(progress_remaining: float) -> float:
    """The entries' learning rate 1e-3 held for two thirds of training, then decayed linearly to 1e-4 at the end."""
    return 1e-3 * min(1.0, 0.1 + 0.9 * 3 * progress_remaining)


def one_step_white_noise(intensity: float, centred: bool) -> dict[str, Any]:
    """The one-step first step with the package's white-noise exploration, its test function centred or not."""
    return dict(
        advantage_gradient="first_step",
        first_step_time=None,
        centred_test_function=centred,
        action_noise="white",
        exploration_intensity=intensity,
    )


# algorithm, zoo file, settings over the zoo entry as it is now (n_timesteps: the budget, in place of the entry's).
# A variant's comment describes it against the entry of its time: since the sb3_ct/LQ-v0 entry took the centred
# white noise (2026-12-20), a variant that sets its own noise and not centred_test_function is centred too
VARIANTS: dict[str, tuple[type, str, dict[str, Any]]] = {
    "ctddpg": (CTDDPG, "ctddpg", {}),
    # sb3_ct/LQ-v0's entry before 2026-12-20: the advantage against the whole window's residual
    "ctddpg_window_start": (CTDDPG, "ctddpg", dict(advantage_gradient="window_start", first_step_time=None)),
    "ctddpg_no_warmup": (CTDDPG, "ctddpg", dict(critic_warmup_steps=0)),
    # a critic warm-up 4x the default (2000 gradient steps, 500 vector steps: 5 s of experience per env at h = 1e-2)
    "ctddpg_warmup_2000": (CTDDPG, "ctddpg", dict(critic_warmup_steps=2000)),
    # the target's later steps evaluated on a uniform draw of 2 per window, weighted to stay unbiased (Pendulum's
    # entry; the LQ entries evaluate every step)
    "ctddpg_later_2": (CTDDPG, "ctddpg", dict(later_step_samples=2)),
    "ctddpg_tail": (CTDDPG, "ctddpg", dict(advantage_gradient="tail")),
    "ctddpg_tail_online_baseline": (OnlineTailBaseline, "ctddpg", dict(advantage_gradient="tail")),
    # the advantage's test function centred on the exploration noise at each state (a state-only error in the
    # residual then leaves q's curvature in the action alone), with the tail estimator and alone
    "ctddpg_tail_centred": (CTDDPG, "ctddpg", dict(advantage_gradient="tail", centred_test_function=True)),
    "ctddpg_centred": (CTDDPG, "ctddpg", dict(centred_test_function=True)),
    # a replay buffer of the last third of the run at h = 1e-2 (30k transitions over the 8 envs, 300 s of experience; SB3's
    # 1M keeps every transition of the 90k): the critic fits the data near the current policy, not every policy since the
    # start. With sb3_ct/LQ-v0's buffer_time: 300 (2026-12-17 to 12-21) the entry ran exactly these at h = 1e-2 and 1e-3
    "ctddpg_buffer_30k": (CTDDPG, "ctddpg", dict(buffer_time=None, buffer_size=30_000)),
    "ctddpg_buffer_300k": (CTDDPG, "ctddpg", dict(buffer_time=None, buffer_size=300_000)),  # the same 300 s at h = 1e-3
    # every transition kept (SB3's 1M) with half of each batch's window starts from the newest 30k (the 300 s buffer's
    # data, at h = 1e-2): with the 300 s buffer alone the advantage's curvature at the policy's action eroded once
    # the old data were gone (general_2, from 60k steps); with the full buffer it did not, but that did worse in other cells
    "ctddpg_recent_half": (
        CTDDPG,
        "ctddpg",
        dict(buffer_time=None, buffer_size=1_000_000, replay_buffer_kwargs=dict(recent_size=30_000, recent_fraction=0.5)),
    ),
    # the last half of the run (450 s of the 900): the entry's 300 s buffer eroded general_2's curvature about 30k steps
    # after it was full at h = 1e-2, every transition kept did worse at h = 1e-3
    "ctddpg_buffer_half": (CTDDPG, "ctddpg", dict(buffer_time=450)),
    # sb3_ct/LQ-v0's entry before 2026-12-17: SB3's buffer of 1M transitions, which kept every one of the run
    "ctddpg_full_buffer": (CTDDPG, "ctddpg", dict(buffer_time=None, buffer_size=1_000_000)),
    # the same over the entry of 2026-12-20 (the centred white noise; its rows are named apart from the older ones):
    # at h = 1e-2 the white noise's one-step residual carries a tenth of the information per second that it does at
    # h = 1e-3, and the 300 s buffer keeps a third of it
    "ctddpg_white_0.02_centred_full_buffer": (
        CTDDPG,
        "ctddpg",
        dict(buffer_time=None, buffer_size=1_000_000, actor_average_rate=None),
    ),
    # a buffer of the run's 90k transitions at h = 1e-2 in transitions, not seconds: with the white noise every
    # transition informs the advantage's slope as much at every h, so it holds the same information at every h
    # (90 s of experience at h = 1e-3)
    "ctddpg_buffer_90k": (CTDDPG, "ctddpg", dict(buffer_time=None, buffer_size=90_000)),
    # the entry of 2026-12-21 without its actor average (its predictions from the live actor): the entry of 2026-12-20
    # with a buffer of 300k transitions, every one of the run at h = 1e-2, the last 300 s at h = 1e-3; its rows were run
    # with --average-rates, whose 3e-4 column is the entry's
    "ctddpg_white_0.02_centred_buffer_300k": (CTDDPG, "ctddpg", dict(actor_average_rate=None)),
    # the paper's full gradient: every step's test function, biased where the diffusion depends on the action
    "ctddpg_window": (CTDDPG, "ctddpg", dict(advantage_gradient="window")),
    "ctddpg_payoff": (CTDDPG, "ctddpg", dict(horizon_bootstrap="payoff")),
    # the exact bootstrap with the paper's terminal weight, in place of the entries' 1.0
    "ctddpg_payoff_alpha": (CTDDPG, "ctddpg", dict(horizon_bootstrap="payoff", terminal_weight=0.002)),
    # a window of fixed duration (Theorem 4.3's L h = delta) in place of L ~ U[2, 10]
    "ctddpg_window_time": (CTDDPG, "ctddpg", dict(window_length=1, window_time=0.05)),
    # windows of 0.02-0.1 s at every h (the paper's L ~ U[2, 10] at h = 1e-2, L ~ U[20, 100] at 1e-3)
    "ctddpg_window_range": (CTDDPG, "ctddpg", dict(window_time=(0.02, 0.1))),
    # the entries before SiLU networks (ReLU, the paper's activation) and batches of 1024, and ablations of them
    "ctddpg_relu": (CTDDPG, "ctddpg", dict(RELU_ENTRY)),
    "ctddpg_relu_tail_online_baseline": (OnlineTailBaseline, "ctddpg", dict(RELU_ENTRY, advantage_gradient="tail")),
    "ctddpg_relu_64": (CTDDPG, "ctddpg", dict(RELU_ENTRY, policy_kwargs=dict(net_arch=[64, 64]))),
    "ctddpg_relu_payoff": (CTDDPG, "ctddpg", dict(RELU_ENTRY, horizon_bootstrap="payoff")),
    "ctddpg_relu_payoff_alpha": (CTDDPG, "ctddpg", dict(RELU_ENTRY, horizon_bootstrap="payoff", terminal_weight=0.002)),
    "ctddpg_relu_window_time": (CTDDPG, "ctddpg", dict(RELU_ENTRY, window_length=1, window_time=0.05)),
    "ctddpg_relu_lr_decay": (CTDDPG, "ctddpg", dict(RELU_ENTRY, learning_rate=linear_decay)),
    "ctddpg_tanh": (CTDDPG, "ctddpg", dict(batch_size=256, policy_kwargs=dict(net_arch=[32, 32], activation_fn=nn.Tanh))),
    "ctddpg_lr_decay": (CTDDPG, "ctddpg", dict(batch_size=256, learning_rate=linear_decay)),
    "ctddpg_batch_256": (CTDDPG, "ctddpg", dict(batch_size=256)),
    "ctddpg_exploration_0.2": (CTDDPG, "ctddpg", dict(exploration_std=0.2)),
    # four times the entry's noise: recent actions spread about as wide at a state (2 in env units) as the old policies'
    "ctddpg_exploration_0.4": (CTDDPG, "ctddpg", dict(exploration_std=0.4)),
    "ctddpg_gradient_steps_8": (CTDDPG, "ctddpg", dict(gradient_steps=8)),
    "ctddpg_batch_1024": (CTDDPG, "ctddpg", dict(batch_size=1024)),
    # twice the windows per gradient step at about the entry's cost: the target's later steps evaluated on a weighted
    # draw of 2 per window (unbiased) halves a window's cost. On general_2 the value network's shape implies a policy
    # closer to a* than the advantage network's argmax at every t (lq_diagnostics.py), so the advantage's test
    # functions, one per window, are what is short
    "ctddpg_batch_2048_later_2": (CTDDPG, "ctddpg", dict(batch_size=2048, later_step_samples=2)),
    # twice the entry's width: is what is left of general_2's gap the fit's capacity (a bias that a lower learning
    # rate and more steps left where it was) rather than its noise?
    "ctddpg_64": (CTDDPG, "ctddpg", dict(policy_kwargs=dict(net_arch=[64, 64], activation_fn=nn.SiLU))),
    # Ornstein-Uhlenbeck exploration in physical time (correlation time 0.13 s): a window's later actions keep
    # the start's perturbation, so the window carries more information on the advantage's action slope
    "ctddpg_ou": (CTDDPG, "ctddpg", dict(action_noise="ou")),
    "ctddpg_ou_0.1": (CTDDPG, "ctddpg", dict(action_noise="ou", exploration_std=0.1)),
    # time observed as the remaining fraction 1 - t/T alone, without the paper's sinusoid (an env kwarg)
    # (sb3_ct/LQ-v0's entry since 2026-12-15; the model-agnostic entry keeps the paper's sinusoid as well)
    "ctddpg_fraction": (CTDDPG, "ctddpg", dict(env_kwargs=dict(time_features="fraction"))),
    # the paper's sinusoid and the remaining fraction: the LQ entries' time features before
    "ctddpg_sinusoid": (CTDDPG, "ctddpg", dict(env_kwargs=dict(time_features="sinusoid+fraction"))),
    # sb3_ct/LQ-v0's budget before 2026-12-17: 90k env steps at every h (a tenth of the experience at h = 1e-3), an
    # update every step
    "ctddpg_step_budget": (CTDDPG, "ctddpg", dict(n_timesteps=90_000, train_time=None)),
    # a 4x faster target value network: a window of 2-10 steps bootstraps over 0.002-0.01 s at h = 1e-3, so the
    # terminal payoff reaches t = 0 through ~170 bootstraps, each slowed by the target's lag of ~1/tau gradient steps
    "ctddpg_tau_0.02": (CTDDPG, "ctddpg", dict(tau=0.02)),
    # the entry's learning rate decayed linearly to 0 over training (rl_zoo3's "lin_1e-3"): against a critic that
    # drifts late in a long run (general_1 at h = 1e-3)
    "ctddpg_lin_lr": (CTDDPG, "ctddpg", dict(learning_rate=linear_decay)),
    # the rate held for two thirds of the run, then decayed to a tenth: late in a run the gap moves by 0.03-0.07 between
    # evaluations, while the decay from the start (ctddpg_lin_lr) slowed the early learning where excursions happen
    "ctddpg_anneal_last_third": (CTDDPG, "ctddpg", dict(learning_rate=anneal_last_third)),
    # one actor step per 4 critic steps (TD3's delay; one per vector step with the entry's 4 gradient steps): an
    # excursion starts with the actor sliding off a local maximum of the advantage while its curvature erodes
    "ctddpg_policy_delay_4": (CTDDPG, "ctddpg", dict(policy_delay=4)),
    # 4x the windows per gradient step and a quarter of the gradient steps (about the same compute): against a
    # critic that wanders late in the long runs at h = 1e-3, where a window of 2-10 steps carries a tenth of the
    # information on the advantage that it carries at h = 1e-2
    "ctddpg_batch_4096_gs_1": (CTDDPG, "ctddpg", dict(batch_size=4096, gradient_steps=1)),
    # 4x the windows per gradient step with the entry's gradient steps: more information per step (a 90k-step run at
    # h = 1e-2 takes over an hour two at a time on the 2-core machine, against 13-16 min for the entry)
    "ctddpg_batch_4096": (CTDDPG, "ctddpg", dict(batch_size=4096)),
    # the advantage rate a concave quadratic in the action, its slope and curvature MLPs of the state: the true q of an
    # LQ problem has this form, and the MLP's curvature at the policy's action turned convex mid-run on general_2
    # (q_curvature +1.72 / +0.43 at 60k steps, seeds 3 / 4, true -0.25) just before the gap's excursions
    "ctddpg_quadratic": (CTDDPG, "ctddpg", dict(policy_kwargs=dict(QUADRATIC_ADVANTAGE))),
    # each window's squared residual weighted by the inverse of its learned variance: the diffusion C x + D a makes the
    # residual's variance grow like x^4 across the states, so a few windows far from the origin dominate the unweighted
    # loss (the model-aware problem's one-step fit: gain sd 0.32 -> 0.12 with the weights, docs/results.md)
    "ctddpg_residual_weighting": (CTDDPG, "ctddpg", dict(residual_weighting=True)),
    # the advantage's test function against its window's first step's own residual, the value network against the
    # whole window's: the advantage's gradient noise of a one-step window (about E[L] = 6 times less variance), the
    # value's bootstrap over 2-10 steps. The advantage's action slope, learned to about 0.3 in the action by one
    # test function per window, is what general_2 misses (docs/experiment-log.md#advantage-is-the-bottleneck). general_2 at
    # h = 1e-2: 6 of 7 seeds within 0.02 (the entry 2 of 7); at h = 1e-3 it diverged on seeds 0 and 1
    "ctddpg_first_step": (CTDDPG, "ctddpg", dict(advantage_gradient="first_step")),
    # with the test function centred on the exploration noise: the one-step residual's state-only part (the target
    # network's own error over a step) is not absorbed by the value network's fit, as the window's is, and leaks into
    # q through the test function's mean over the exploration (general_2 at h = 1e-3, seed 0: -0.76, q's curvature
    # 4x the truth). It set the curvature right and ended at -0.99 there: the slope, not the curvature, goes wrong
    "ctddpg_first_step_centred": (CTDDPG, "ctddpg", dict(advantage_gradient="first_step", centred_test_function=True)),
    # a third of the entry's learning rate: Adam scales each parameter's step by its gradient's RMS, so the first step's
    # quieter gradient moves q about sqrt(L) times faster on the same signal than "window_start"'s does; is that speed
    # what diverges at h = 1e-3? (general_2 seed 1: -10.7, diverged as well)
    "ctddpg_first_step_lr_3e-4": (CTDDPG, "ctddpg", dict(advantage_gradient="first_step", learning_rate=3e-4)),
    # the first step of fixed duration, 0.01 s: one step at h = 1e-2 ("first_step" as above), at h = 1e-3 ten steps,
    # at least as long as the entry's windows of 2-10 steps, so every window is fitted as with "window_start" (the
    # entry's estimator there, bit for bit): the advantage's test function sees the noise of at most 0.01 s at any h
    "ctddpg_first_step_0.01s": (CTDDPG, "ctddpg", dict(advantage_gradient="first_step", first_step_time=0.01)),
    # with windows of 0.02-0.1 s at every h as well (Pendulum's entry): at h = 1e-2 the entry's 2-10 steps, at h = 1e-3
    # 20-100 steps, whose value bootstrap spans what it spans at h = 1e-2; 9 later steps drawn for the target (every
    # later step of a window at h = 1e-2, the same run bit for bit; all of 20-100 steps would cost 6x a gradient step)
    "ctddpg_first_step_0.01s_window_time": (
        CTDDPG,
        "ctddpg",
        dict(advantage_gradient="first_step", first_step_time=0.01, window_time=(0.02, 0.1), later_step_samples=9),
    ),
    # every step of 0.01 s in a window fits the advantage to its own residual, not the first alone: n test
    # functions per window of n steps at h = 1e-2; at h = 1e-3 every window (2-10 steps) is one step of 0.01 s,
    # so the entry's "window_start" there bit for bit
    "ctddpg_each_step_0.01s": (CTDDPG, "ctddpg", dict(advantage_gradient="each_step", first_step_time=0.01)),
    # the entry (first step of 0.01 s) with twice the exploration: the first step's test function learns the
    # action slope from one exploratory action, whose information on it grows with the noise's variance
    "ctddpg_first_step_exploration_0.2": (CTDDPG, "ctddpg", dict(exploration_std=0.2)),
    # the same, each draw held for 0.01 s (one step at h = 1e-2, this variant's runs there are the one above's; at
    # h = 1e-3 ten steps): at h = 1e-3 a window's actions share their offset, as one step's action does at 1e-2
    "ctddpg_first_step_exploration_0.2_held_0.01s": (CTDDPG, "ctddpg", dict(exploration_std=0.2, exploration_hold_time=0.01)),
    # the entry with the noise's variance in proportion to h (0.2 at h = 1e-2 is 0.063 at 1e-3): whether the
    # narrower noise helps "window_start" at h = 1e-3 as the wider one helped "first_step" at 1e-2
    "ctddpg_first_step_exploration_0.063": (CTDDPG, "ctddpg", dict(exploration_std=0.063)),
    # the one-step first step (first_step_time of one step at every h, as "ctddpg_first_step" before the entry had
    # its 0.01 s), with sqrt(10) times the entry's noise: the one-step residual's information on the action slope
    # per window grows like h sigma^2, so at h = 1e-3 this noise gives it what 0.1 gives at h = 1e-2. Is the
    # divergence of the one-step first step at h = 1e-3 that information's lack?
    "ctddpg_one_step_exploration_0.316": (
        CTDDPG,
        "ctddpg",
        dict(advantage_gradient="first_step", first_step_time=None, exploration_std=0.316, centred_test_function=False),
    ),
    # the same with the test function centred on the exploration noise: with it the one-step first step ended with
    # the advantage 14-21x as concave in the action as the truth at h = 1e-3 (general_2 seeds 0 / 1), the leak of the
    # one-step residual's state-only part that the centring takes out
    "ctddpg_one_step_exploration_0.316_centred": (
        CTDDPG,
        "ctddpg",
        dict(advantage_gradient="first_step", first_step_time=None, exploration_std=0.316, centred_test_function=True),
    ),
    # the same with the package's white-noise exploration: std 0.01 / sqrt(h), the entry's 0.1 at h = 1e-2 (so there
    # the entry with the centred test function), 0.316 at h = 1e-3
    "ctddpg_white_centred": (CTDDPG, "ctddpg", one_step_white_noise(0.01, centred=True)),
    # twice the intensity, not centred: std 0.2 at h = 1e-2 (there "ctddpg_first_step_exploration_0.2"'s runs), 0.632 at
    # h = 1e-3, where the one-step residual's state-only part moves the curvature by about c / (h sigma^2), a quarter
    # of what it does with 0.316
    "ctddpg_white_0.02": (CTDDPG, "ctddpg", one_step_white_noise(0.02, centred=False)),
    # twice the intensity, centred: at h = 1e-2 "ctddpg_first_step_exploration_0.2" (7 of 9 seeds of general_2 within
    # 0.02, the tightest spread measured there) with the centred test function, at h = 1e-3 the one-step residual
    # with 0.632, where without the centring the curvature leaked (seed 0: -0.067) and with it 0.316 held
    # (the sb3_ct/LQ-v0 entry since, bit for bit)
    "ctddpg_white_0.02_centred": (CTDDPG, "ctddpg", one_step_white_noise(0.02, centred=True)),
    # the entry (2026-12-20) with the centring's noise mean over 8 antithetic pairs (centring_pairs): one pair's
    # estimate of the even part makes the centred test function noisier than the uncentred one
    "ctddpg_centring_pairs_8": (CTDDPG, "ctddpg", dict(centring_pairs=8)),
    # the entry's noise (0.1), held for 0.01 s: at h = 1e-2 the entry's draws
    "ctddpg_exploration_held_0.01s": (CTDDPG, "ctddpg", dict(exploration_std=0.1, exploration_hold_time=0.01)),
    "dau": (DAU, "dau", {}),
    "dau_quadratic": (DAU, "dau", dict(policy_kwargs=dict(QUADRATIC_ADVANTAGE))),
    "dau_relu": (DAU, "dau", dict(RELU_ENTRY)),
    "dau_batch_1024": (DAU, "dau", dict(batch_size=1024)),
    "ctspg": (CTSPG, "ctspg", {}),
    # CT-SPG's consistency penalty estimated without bias, from two independent halves of the samples
    "ctspg_split": (CTSPG, "ctspg", dict(consistency_estimator="split")),
}


class OptimalFeedback:
    """``a*(t, x)`` of an LQ problem, read from the observation ``(x, cos, sin, 1 - t/T)``, with SB3's ``predict``."""

    def __init__(self, problem: LQProblem):
        self.problem = problem

    def predict(self, obs: np.ndarray, state=None, episode_start=None, deterministic: bool = True) -> tuple[np.ndarray, None]:
        t = (1.0 - obs[:, -1]) * self.problem.T
        return self.problem.optimal_action(t, obs[:, 0]).reshape(-1, 1), None


def optimality_gap(
    model: Any, problem: LQProblem, h: float, time_features: TimeFeatureKind, n_paths: int
) -> tuple[float, float, float]:
    """The deterministic policy's integral return minus ``a*``'s on the same ``n_paths`` paths; both returns."""
    paths = {key: getattr(problem, key) for key in PROBLEM_KEYS}
    learned, optimal = (
        evaluate_integral_return(
            policy,
            LQVecEnv(num_envs=n_paths, h=h, seed=777, time_features=time_features, **paths),
            n_paths,
            discount_rate=problem.beta,
        )[0]
        for policy in (model, OptimalFeedback(problem))
    )
    return learned - optimal, learned, optimal


class ActorAverages:
    """
    Exponential moving averages of the actor's weights, one per rate (per gradient step), kept beside training
    without changing it: whether the policy averaged over its recent iterates ends closer to ``a*`` than the last.
    """

    def __init__(self, model: Any, rates: list[float]):
        self.model = model
        self.averages = {rate: copy.deepcopy(model.actor.state_dict()) for rate in rates}
        self._n_updates = model._n_updates

    def update(self) -> None:
        """Fold in the updates since the last call (``k`` steps at rate ``r`` weigh the current weights ``1 - (1 - r)^k``)."""
        steps = self.model._n_updates - self._n_updates
        if steps == 0:
            return
        self._n_updates = self.model._n_updates
        current = self.model.actor.state_dict()
        with th.no_grad():
            for rate, average in self.averages.items():
                weight = 1.0 - (1.0 - rate) ** steps
                for key, value in average.items():
                    value.lerp_(current[key], weight) if value.is_floating_point() else value.copy_(current[key])

    @contextlib.contextmanager
    def loaded(self, rate: float):
        """The actor holds the average of ``rate`` inside the block, its own weights again after it."""
        own = copy.deepcopy(self.model.actor.state_dict())
        self.model.actor.load_state_dict(self.averages[rate])
        try:
            yield
        finally:
            self.model.actor.load_state_dict(own)


class GapAlongTraining(BaseCallback):
    """
    Score the policy against ``a*`` every ``eval_every`` env steps; the rows hold the gap and the policy's errors,
    and with ``average_rates`` the gap of each moving average of the actor's weights (``gap_average_<rate>``).
    """

    def __init__(
        self,
        problem: LQProblem,
        h: float,
        time_features: TimeFeatureKind,
        eval_every: int,
        n_paths: int,
        average_rates: list[float] | None = None,
    ):
        super().__init__()
        self.problem, self.h, self.time_features = problem, h, time_features
        self.eval_every, self.n_paths = eval_every, n_paths
        self.average_rates = average_rates or []
        self.averages: ActorAverages | None = None
        self.rows: list[dict[str, float]] = []
        self._next = eval_every

    def _on_training_start(self) -> None:
        if self.average_rates and getattr(self.model.policy, "actor_average", None) is not None:
            # the averages are scored by loading them into the live actor, which the package's average would bypass
            raise ValueError(
                "--average-rates averages the live actor, but this variant's predictions already come from the "
                "package's actor average: run a variant with actor_average_rate=None (ctddpg_white_0.02_centred_buffer_300k)."
            )
        # no averages, no per-step work: the actor's weights are read only when there is an average to fold them into
        self.averages = ActorAverages(self.model, self.average_rates) if self.average_rates else None

    def average_gaps(self, n_paths: int) -> dict[str, float]:
        """``gap_average_<rate>``: the gap of each moving average of the actor's weights, on ``n_paths`` paths."""
        if self.averages is None:
            return {}
        self.averages.update()
        gaps = {}
        for rate in self.average_rates:
            with self.averages.loaded(rate):
                gap, _, _ = optimality_gap(self.model, self.problem, self.h, self.time_features, n_paths)
            gaps[f"gap_average_{rate:g}"] = gap
        return gaps

    def _on_step(self) -> bool:
        if self.averages is not None:
            self.averages.update()
        if self.num_timesteps >= self._next:
            self._next += self.eval_every
            gap, _, _ = optimality_gap(self.model, self.problem, self.h, self.time_features, self.n_paths)
            errors = policy_errors(self.model, self.problem, self.h, self.time_features)
            average_gaps = self.average_gaps(self.n_paths)
            self.rows.append(dict(timesteps=self.num_timesteps, gap=gap, **errors, **average_gaps))
            averaged = ", ".join(f"{rate:g} {average_gaps[f'gap_average_{rate:g}']:.4f}" for rate in self.average_rates)
            print(
                f"  {self.num_timesteps} steps: gap {gap:.4f}, wrong signs {errors['wrong_sign']:.3f}, at the bound "
                f"{errors['at_bound']:.2f}, q curvature {errors['q_curvature']:+.3f} (true {errors['true_curvature']:+.3f})"
                + (f"; averaged {averaged}" if averaged else ""),
                flush=True,
            )
        return True


def variant_hyperparams(config: str, env_id: str, h: float, settings: dict[str, Any]) -> dict[str, Any]:
    """
    The entry with a variant's settings over it. A variant that sets its own exploration (``action_noise``, or
    ``exploration_std`` for the package's default Gaussian) replaces the entry's noise as the train command does
    (:func:`~sb3_ct.zoo.experiment_manager.replace_entry_noise`): with the ``sb3_ct/LQ-v0`` entry's white noise,
    ``exploration_std=0.2`` is i.i.d. Gaussian noise of 0.2 (the entry's ``exploration_intensity`` goes).
    """
    entry = zoo_entry(config, env_id, h)
    if "action_noise" in settings or "exploration_std" in settings:
        replace_entry_noise(entry, settings.get("action_noise", "default"))
    return {**entry, **settings}


def zoo_entry(config: str, env_id: str, h: float) -> dict[str, Any]:
    """The entry's hyperparameters as the algorithm takes them, its budget in env steps at ``h``."""
    entries = yaml.safe_load(default_config(config).read_text())
    hyperparams = budget_in_steps(dict(entries[env_id]), h, f"{config}.yml")
    hyperparams["policy_kwargs"] = parse_policy_kwargs(hyperparams["policy_kwargs"])
    if isinstance(hyperparams.get("window_length"), list):
        hyperparams["window_length"] = tuple(hyperparams["window_length"])
    for key in ("noise_type", "noise_std"):  # the package's default noise is the entry's (normal, 0.1)
        hyperparams.pop(key, None)
    return hyperparams


def advantage_curvature(model: Any, obs: th.Tensor, scaled_actions: th.Tensor, bound: float) -> np.ndarray:
    """
    The advantage network's curvature in the action at ``scaled_actions``, ``d^2 qbar / da^2 / 2`` by central
    differences of 0.1 in the scaled box, in env units (``-(R + D^2 k2)`` for the true ``q``).
    """
    step = 0.1
    with th.no_grad():
        up, down, mid = (model.critic.advantage_rate(obs, scaled_actions + shift) for shift in (step, -step, 0.0))
    return ((up + down - 2 * mid) / step**2 / 2).reshape(-1).numpy() / bound**2


def policy_errors(model: Any, problem: LQProblem, h: float, time_features: TimeFeatureKind) -> dict[str, float]:
    """
    On a grid of ``t`` in ``[0, T)`` and ``x`` in ``[-0.5, 1.5]``: the mean absolute action error, the share of
    wrong signs (where ``|a*| > 0.1``), the share of actions at the bound, and the advantage network's mean
    curvature in the action at the policy's action against the true one (a convex ``q``, curvature > 0, sends
    the actor to the bound; one far too concave keeps the critic's argmax next to the actor).
    """
    times = np.linspace(0.0, problem.T - h, 6)
    states = np.linspace(-0.5, 1.5, 9)
    env = LQVecEnv(num_envs=1, h=h, time_features=time_features, **{key: getattr(problem, key) for key in PROBLEM_KEYS})
    errors, wrong_sign, at_bound, curvature, true_curvature = [], [], [], [], []
    for t in times:
        env._k = round(t / h)
        features = env._obs()[0, 1:]
        obs = np.array([[x, *features] for x in states], dtype=np.float32)
        action, _ = model.predict(obs, deterministic=True)
        optimal = problem.optimal_action(t, states)
        errors.append(np.abs(action[:, 0] - optimal))
        # where a* is about 0 its sign says nothing (the model-agnostic problem's x = 0)
        wrong_sign.append((np.sign(action[:, 0]) != np.sign(optimal))[np.abs(optimal) > 0.1])
        at_bound.append(np.abs(action[:, 0]) > 0.99 * env.action_bound)
        if hasattr(model, "critic") and hasattr(model.critic, "advantage_rate"):
            scaled = th.as_tensor(action / env.action_bound, dtype=th.float32)
            curvature.append(advantage_curvature(model, th.as_tensor(obs), scaled, env.action_bound))
        true_curvature.append(-(problem.R + problem.D**2 * problem.riccati(t)[0]))
    return dict(
        action_error=float(np.mean(errors)),
        wrong_sign=float(np.mean(np.concatenate(wrong_sign))),
        at_bound=float(np.mean(at_bound)),
        q_curvature=float(np.mean(curvature)) if curvature else float("nan"),
        true_curvature=float(np.mean(true_curvature)),
    )


PROBLEM_KEYS = ("A", "B", "C", "D", "Q", "R", "S", "G", "w", "beta", "T", "x_low", "x_high")


def run(
    problem_name: str,
    h: float,
    seed: int,
    variant: str,
    n_timesteps: int | None = None,
    n_eval_paths: int = 4096,
    save_dir: Path | None = None,
    eval_every: int | None = None,
    n_trajectory_paths: int = 1024,
    average_rates: list[float] | None = None,
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    env_id, coefficients = PROBLEMS[problem_name]
    algorithm, config, settings = VARIANTS[variant]
    hyperparams = variant_hyperparams(config, env_id, h, settings)
    entry_timesteps = hyperparams.pop("n_timesteps")
    total = int(entry_timesteps if n_timesteps is None else n_timesteps)
    n_envs = int(hyperparams.pop("n_envs"))
    policy = hyperparams.pop("policy")
    hyperparams["discount_rate"] = coefficients["beta"]  # the problem's discount: J* is defined with it
    variant_env_kwargs = hyperparams.pop("env_kwargs", {})
    env_kwargs = dict(h=h, **({} if problem_name == "model_agnostic" else coefficients), **variant_env_kwargs)
    env = make_vec_env(env_id, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs)
    hold_time = hyperparams.pop("exploration_hold_time", None)
    model = algorithm(policy, env, seed=seed, **hyperparams)
    if hold_time is not None:
        assert isinstance(model.action_noise, NormalActionNoise)  # the package's "default" noise
        model.action_noise = HeldNormalNoise(model.action_noise, n_envs, steps_of_duration(hold_time, h))
    problem = env.get_attr("problem")[0]
    time_features = env.get_attr("time_feature_kind")[0]
    trajectory = (
        None
        if eval_every is None
        else GapAlongTraining(problem, h, time_features, eval_every, n_trajectory_paths, average_rates)
    )
    start = time.time()
    model.learn(total, callback=trajectory)
    seconds = time.time() - start
    if save_dir is not None:  # for benchmarks/lq_diagnostics.py
        model.save(save_dir / f"{problem_name}_h{h:g}_{variant}_s{seed}.zip")
    gap, learned, optimal = optimality_gap(model, problem, h, time_features, n_eval_paths)
    averaged_gaps = {} if trajectory is None else trajectory.average_gaps(n_eval_paths)
    run_key = dict(problem=problem_name, h=h, variant=variant, seed=seed, n_timesteps=total)
    trajectory_rows = [] if trajectory is None else [{**run_key, **row} for row in trajectory.rows]
    return dict(
        problem=problem_name,
        h=h,
        variant=variant,
        seed=seed,
        n_timesteps=total,
        gap=gap,
        learned=learned,
        optimal_on_paths=optimal,
        j_star=problem.optimal_value(),
        seconds=seconds,
        **policy_errors(model, problem, h, time_features),
        **averaged_gaps,
    ), trajectory_rows


def read_table(path: Path | None) -> pd.DataFrame:
    return pd.read_csv(path) if path is not None and path.is_file() else pd.DataFrame()


def write_table(table: pd.DataFrame, path: Path) -> None:
    """Write through a temporary file, so that a run stopped while writing leaves the table whole."""
    path.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(f"{path}.{os.getpid()}.tmp", index=False)
    os.replace(f"{path}.{os.getpid()}.tmp", path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--problems", nargs="+", default=list(PROBLEMS), choices=list(PROBLEMS))
    parser.add_argument("--h", nargs="+", type=float, default=[1e-2, 1e-3])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--variants", nargs="+", default=["ctddpg", "dau"], choices=list(VARIANTS))
    parser.add_argument("--n-timesteps", type=int, default=None, help="training steps (default: the zoo entry's)")
    parser.add_argument("--output", type=Path, default=None, help="a CSV table, appended to and resumed from")
    parser.add_argument("--save-dir", type=Path, default=None, help="save each trained model here (lq_diagnostics.py)")
    parser.add_argument("--eval-every", type=int, default=None, help="also score the policy every N env steps")
    parser.add_argument("--eval-paths", type=int, default=1024, help="paths per score along training")
    parser.add_argument(
        "--trajectory-output", type=Path, default=None, help="a CSV table of the gap along training (with --eval-every)"
    )
    parser.add_argument(
        "--average-rates",
        nargs="+",
        type=float,
        default=None,
        help="with --eval-every, also score moving averages of the actor's weights at these rates per gradient step",
    )
    args = parser.parse_args()
    if args.eval_every is not None and args.trajectory_output is None:
        parser.error("--eval-every needs --trajectory-output, the table the gap along training goes to")
    if args.average_rates and args.eval_every is None:
        parser.error("--average-rates needs --eval-every (and --trajectory-output): the averages are kept by that callback")
    th.set_num_threads(1)
    rows = read_table(args.output).to_dict("records")
    for problem_name in args.problems:
        for h in args.h:
            for variant in args.variants:
                for seed in args.seeds:
                    env_id, _ = PROBLEMS[problem_name]
                    _, config, settings = VARIANTS[variant]
                    total = args.n_timesteps or int(variant_hyperparams(config, env_id, h, settings)["n_timesteps"])
                    key = (problem_name, h, variant, seed, total)
                    if any((r["problem"], r["h"], r["variant"], r["seed"], r["n_timesteps"]) == key for r in rows):
                        continue
                    row, trajectory = run(
                        problem_name,
                        h,
                        seed,
                        variant,
                        total,
                        save_dir=args.save_dir,
                        eval_every=args.eval_every,
                        n_trajectory_paths=args.eval_paths,
                        average_rates=args.average_rates,
                    )
                    rows.append(row)
                    print({k: round(v, 4) if isinstance(v, float) else v for k, v in row.items()}, flush=True)
                    if args.output is not None:
                        write_table(pd.DataFrame(rows), args.output)
                    if trajectory:
                        appended = read_table(args.trajectory_output).to_dict("records") + trajectory
                        write_table(pd.DataFrame(appended), args.trajectory_output)
    table = pd.DataFrame(rows)
    summary = table.groupby(["problem", "h", "variant", "n_timesteps"])["gap"].agg(["mean", "min", "max", "count"])
    print(summary.to_string())


if __name__ == "__main__":
    main()
