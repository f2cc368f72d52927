"""DAU: Deep Advantage Updating (Tallec, Blier, Ollivier 2019) as CT-DDPG's code path with L = 1."""

from __future__ import annotations

from typing import Any

import torch as th
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.type_aliases import GymEnv, Schedule

from sb3_ct.ctddpg.ctddpg import (
    CTDDPG,
    DEFAULT_CRITIC_WARMUP_STEPS,
    DEFAULT_PRE_TANH_PENALTY,
    PAPER_EXPLORATION,
)
from sb3_ct.ctddpg.policies import CTDDPGPolicy


class DAU(CTDDPG):
    """
    Deep Advantage Updating (DAU), the paper's one-step baseline.

    DAU is CT-DDPG with windows of one transition: ``Q = V + h A`` with
    ``A(x, a) = Abar(x, a) - Abar(x, mu(x))``, critic target ``(r - A) h + exp(-beta h) V_target(x')``
    and an actor that maximizes ``Abar(x, mu(x))``. This is how the paper runs it (CT-DDPG's code with
    ``L = 1``), and Theorem 4.2 is about it: its value-gradient variance grows like ``1/h``.

    The original (Tallec, Blier, Ollivier 2019, "Making Deep Q-learning methods robust to time
    discretization") scales its RMSprop rate by ``h`` (``learning_rate=lambda p: rate * h`` and
    ``policy_kwargs=dict(optimizer_class=th.optim.RMSprop, optimizer_kwargs=dict(alpha=1 - h))``) and explores
    with ``action_noise=OrnsteinUhlenbeckTimeNoise()`` (:mod:`sb3_ct.common.noise`): Ornstein-Uhlenbeck noise in
    physical time (``theta = 7.5``, ``sigma = 1.5``, increments ``sigma sqrt(h)``).

    Parameters are CT-DDPG's (see :class:`~sb3_ct.ctddpg.CTDDPG`) without the window options.
    """

    def __init__(
        self,
        policy: str | type[CTDDPGPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 3e-4,
        buffer_size: int = 1_000_000,
        learning_starts: int = 100,
        batch_size: int = 256,
        tau: float = 0.005,
        train_freq: int | tuple[int, str] = 1,
        gradient_steps: int = 1,
        action_noise: ActionNoise | None = PAPER_EXPLORATION,
        replay_buffer_class: type[ReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        train_time: float | None = None,
        buffer_time: float | None = None,
        discount_rate: float | None = None,
        terminal_weight: float = 0.002,
        critic_warmup_steps: int = DEFAULT_CRITIC_WARMUP_STEPS,
        pre_tanh_penalty: float = DEFAULT_PRE_TANH_PENALTY,
        actor_average_rate: float | None = None,
        dt: float | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ):
        super().__init__(
            policy,
            env,
            learning_rate=learning_rate,
            buffer_size=buffer_size,
            learning_starts=learning_starts,
            batch_size=batch_size,
            tau=tau,
            train_freq=train_freq,
            gradient_steps=gradient_steps,
            action_noise=action_noise,
            replay_buffer_class=replay_buffer_class,
            replay_buffer_kwargs=replay_buffer_kwargs,
            train_time=train_time,
            buffer_time=buffer_time,
            window_length=1,
            window_time=None,
            discount_rate=discount_rate,
            terminal_weight=terminal_weight,
            critic_warmup_steps=critic_warmup_steps,
            pre_tanh_penalty=pre_tanh_penalty,
            actor_average_rate=actor_average_rate,
            dt=dt,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=_init_setup_model,
        )
