"""Base class of the continuous-time off-policy algorithms (CT-DDPG, DAU, CT-SPG)."""

from __future__ import annotations

import io
import math
import pathlib
from collections import deque
from typing import Any, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import safe_mean

from sb3_ct.common.buffers import SequenceReplayBuffer, TerminalSamples, WindowSamples
from sb3_ct.common.checks import check_arguments, check_saved_algorithm, check_spaces, warn_if_actor_untrained
from sb3_ct.common.integral_return import INTEGRAL_EPISODE_KEY, with_integral_return
from sb3_ct.common.noise import vectorize_action_noise
from sb3_ct.common.policies import polyak_update_
from sb3_ct.common.timing import (
    FollowsEnvTiming,
    WindowLength,
    check_discount_rate,
    env_attribute,
    gamma_hint,
    resolve_discount_rate,
    resolve_dt,
    window_range,
)

SelfContinuousTimeAlgorithm = TypeVar("SelfContinuousTimeAlgorithm", bound="ContinuousTimeAlgorithm")


class ContinuousTimeAlgorithm(FollowsEnvTiming, OffPolicyAlgorithm):
    """
    Shared machinery of the continuous-time algorithms on top of SB3's ``OffPolicyAlgorithm``.

    It resolves the step size ``h`` (``dt``), turns the discount rate ``beta`` into SB3's per-step
    ``gamma = exp(-beta h)``, defaults to :class:`SequenceReplayBuffer`, draws window lengths,
    checks the spaces, and logs the integral return of each episode::

        sum_k exp(-beta t_k) r_k h + exp(-beta T) g(x_T)      (rollout/ep_integral_return_mean)
        sum_k r_k h + g(x_T)                                   (rollout/ep_undiscounted_return_mean)

    Subclasses implement ``train``. Parameters are documented on the subclasses.
    """

    replay_buffer: SequenceReplayBuffer  # type: ignore[assignment]
    value_target: th.nn.Module

    def __new__(cls, *args: Any, **kwargs: Any):
        # before Python's bare "unexpected keyword argument 'gamma'": say what the discount is here
        if "gamma" in kwargs:
            raise TypeError(gamma_hint(cls.__name__, kwargs["gamma"], kwargs.get("dt")))
        return super().__new__(cls)

    def __init__(
        self,
        policy: str | type[BasePolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule,
        buffer_size: int,
        learning_starts: int,
        batch_size: int,
        tau: float,
        train_freq: int | tuple[int, str],
        gradient_steps: int,
        action_noise: ActionNoise | None,
        replay_buffer_class: type[ReplayBuffer] | None,
        replay_buffer_kwargs: dict[str, Any] | None,
        window_length: WindowLength,
        window_time: float | tuple[float, float] | None,
        discount_rate: float | None,
        terminal_weight: float,
        advantage_gradient: str,
        dt: float | None,
        policy_kwargs: dict[str, Any] | None,
        stats_window_size: int,
        tensorboard_log: str | None,
        verbose: int,
        seed: int | None,
        device: th.device | str,
        sde_support: bool = False,
        critic_warmup_steps: int = 0,
        train_time: float | None = None,
        buffer_time: float | None = None,
    ):
        name = type(self).__name__
        if not isinstance(env, str) and env is not None:
            # before SB3's own checks, whose messages do not say what to do
            self.check_spaces(env.observation_space, env.action_space)
        check_arguments(discount_rate, advantage_gradient, terminal_weight, critic_warmup_steps, train_time, buffer_time)
        super().__init__(
            policy,
            env,
            learning_rate,
            buffer_size,
            learning_starts,
            batch_size,
            tau,
            1.0,  # gamma, set from discount_rate and dt below
            train_freq,
            gradient_steps,
            action_noise=action_noise,
            replay_buffer_class=replay_buffer_class,
            replay_buffer_kwargs=replay_buffer_kwargs,
            optimize_memory_usage=False,
            policy_kwargs=policy_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            seed=seed,
            sde_support=sde_support,
            supported_action_spaces=None,  # checked below, with a message that says what to do
            support_multi_env=True,
        )
        self.check_spaces(getattr(self, "observation_space", None), getattr(self, "action_space", None))
        self.discount_rate = resolve_discount_rate(self.env, discount_rate, name)
        # an explicit rate stays when the env changes (set_env, load: refused if the new env states another);
        # otherwise the rate follows the env's, as dt does
        self.discount_rate_is_explicit = discount_rate is not None
        self.terminal_weight = float(terminal_weight)
        self.advantage_gradient = advantage_gradient
        self.critic_warmup_steps = critic_warmup_steps
        self.dt = resolve_dt(self.env, dt, name)
        # an explicit dt stays when the env changes (set_env, load); otherwise dt follows the env's
        self.dt_is_explicit = dt is not None
        self.saved_by = name  # read back by load(), which refuses models of other algorithms
        self.window_length = window_length
        self.window_time = window_time
        self.train_time = train_time
        self.buffer_time = buffer_time
        self._window_range: tuple[int, int] | None = None
        if self.dt is not None:
            self._window_range = window_range(window_length, window_time, self.dt)
        # integral returns of the last finished episodes, and how many episodes finished in all
        self.ep_integral_buffer: deque[dict[str, float]] = deque(maxlen=stats_window_size)
        self.n_integral_episodes = 0

    @classmethod
    def check_spaces(cls, observation_space: spaces.Space | None, action_space: spaces.Space | None) -> None:
        """Fail with a message that says what to use instead where the algorithm cannot take these spaces."""
        check_spaces(cls.__name__, observation_space, action_space)

    def _setup_model(self) -> None:
        name = type(self).__name__
        if self.dt is None:
            raise ValueError(f"{name} has no step size: pass dt=... or an env with a `dt` attribute.")
        # re-derived on every set-up, so that overrides given to load() (window_length=...) take effect
        self._window_range = window_range(self.window_length, self.window_time, self.dt)
        self.gamma = math.exp(-self.discount_rate * self.dt)
        if self.replay_buffer_class is None:
            self.replay_buffer_class = SequenceReplayBuffer
        elif not issubclass(self.replay_buffer_class, SequenceReplayBuffer):
            raise ValueError(
                f"{name} samples windows of transitions and needs replay_buffer_class=SequenceReplayBuffer "
                f"(or a subclass), got {self.replay_buffer_class.__name__}."
            )
        self._apply_buffer_time()
        super()._setup_model()
        self._apply_train_time()
        # every policy of the package has an actor, a critic (advantage or q, and value) and a target value
        self.actor = self.policy.actor  # type: ignore[assignment]
        self.critic = self.policy.critic  # type: ignore[assignment]
        self.value_target = self.policy.value_target  # type: ignore[assignment]

    # --- saving and loading ----------------------------------------------------------------

    @classmethod
    def load(  # type: ignore[override]
        cls: type[SelfContinuousTimeAlgorithm],
        path: str | pathlib.Path | io.BufferedIOBase,
        env: GymEnv | None = None,
        device: th.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs,
    ) -> SelfContinuousTimeAlgorithm:
        """
        Load a model, as SB3's ``load``. With ``env``, the step size follows that env's (see :meth:`set_env`);
        keyword arguments override saved attributes and take effect (``window_length=3`` draws ``L = 3``; an
        explicit ``buffer_size``, as ``buffer_size=1`` to predict only, wins over a saved ``buffer_time``).

        :raises ValueError: if ``path`` holds a model saved by another algorithm (or by SB3)
        """
        check_saved_algorithm(path, cls, custom_objects)
        if "buffer_size" in kwargs:
            kwargs.setdefault("buffer_time", None)
        model = super().load(path, env, device, custom_objects, print_system_info, force_reset, **kwargs)
        if "discount_rate" in kwargs:
            model.discount_rate = check_discount_rate(kwargs["discount_rate"])
            model.discount_rate_is_explicit = True
        if "dt" in kwargs:
            model.dt_is_explicit = True
        if env is not None:
            model._follow_env_timing()
        return model

    def draw_window_length(self) -> int:
        """Window length ``L`` for one gradient step, uniform on the configured range."""
        assert self._window_range is not None
        low, high = self._window_range
        return low if low == high else int(np.random.randint(low, high + 1))

    # --- pieces of every train step ---------------------------------------------------------

    def sample_windows_and_terminals(
        self, batch_size: int, window_length: int | None = None
    ) -> tuple[int, WindowSamples, TerminalSamples | None]:
        """Draw ``L`` (unless given) and sample ``batch_size`` windows of ``L`` steps and ``batch_size`` episode ends."""
        if window_length is None:
            window_length = self.draw_window_length()
        windows = self.replay_buffer.sample_windows(batch_size, window_length, env=self._vec_normalize_env)
        terminal = self.replay_buffer.sample_terminal(batch_size, env=self._vec_normalize_env)
        return window_length, windows, terminal

    def window_start_target(self, windows: WindowSamples) -> th.Tensor:
        """
        ``(B,)`` target of ``V(x_k)`` at the window starts in the martingale loss, with the current policy
        (used by the gradient noise-to-signal measurements). Implemented by each algorithm.
        """
        raise NotImplementedError

    def _actor_step_due(self) -> bool:
        """Whether this gradient step (``self._n_updates``, counted from 1) also updates the actor."""
        return self._n_updates > self.critic_warmup_steps

    @property
    def actor_updates(self) -> int:
        """The actor's gradient steps so far: one with each critic step after the first ``critic_warmup_steps``."""
        return max(0, self._n_updates - self.critic_warmup_steps)

    def learn(  # type: ignore[override]
        self: SelfContinuousTimeAlgorithm,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfContinuousTimeAlgorithm:
        """
        SB3's ``learn`` (``tb_log_name`` defaults to the algorithm's name); warns where it ends before the actor's
        first update (see :attr:`actor_updates`).
        """
        super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name or type(self).__name__,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )
        warn_if_actor_untrained(self)
        return self

    def _advantage_loss_key(self) -> str | None:
        """The log key (under ``train/``) of the advantage's loss beyond ``L_M`` (the first step's), if any."""
        return "first_step_loss" if self.advantage_gradient == "first_step" else None

    def _update_value_target(self, value_net: th.nn.Module, value_target: th.nn.Module) -> None:
        """Polyak averaging of the target value network, ``theta' <- (1 - tau) theta' + tau theta``."""
        polyak_update_(value_target, value_net, self.tau)

    def _check_finite(self, loss: th.Tensor, name: str) -> None:
        """Stop training on a non-finite loss, before it reaches the networks' weights."""
        if not th.isfinite(loss):
            raise FloatingPointError(
                f"{type(self).__name__}: the {name} is {loss.item()} at gradient step {self._n_updates} "
                f"(timestep {self.num_timesteps}); training stopped before the networks were corrupted. "
                "Lower the learning rate, check the env's rewards and observations, or normalize them with VecNormalize."
            )

    def _record_train_logs(self, logs: dict[str, list[float]]) -> None:
        """Log the mean of each per-step list under ``train/<key>``, plus SB3's ``train/n_updates``."""
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        for key, values in logs.items():
            if values:
                self.logger.record(f"train/{key}", float(np.mean(values)))

    # --- integral return of each episode -------------------------------------------------

    def _setup_learn(self, total_timesteps, callback=None, reset_num_timesteps=True, tb_log_name="run", progress_bar=False):
        self._check_window_fits_episode()
        assert self.env is not None and self.dt is not None
        # before SB3's set-up, which resets the env through the wrapper
        self.env = with_integral_return(self.env, self.dt, self.discount_rate)
        self.action_noise = vectorize_action_noise(self.action_noise, self.env.num_envs)
        return super()._setup_learn(total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar)

    def _episode_steps(self) -> int | None:
        """Steps in an episode of the training env, where it says (time limit or LQ horizon)."""
        assert self.env is not None and self.dt is not None
        horizon_steps = env_attribute(self.env, "horizon_steps")
        time_limit = env_attribute(self.env, "_max_episode_steps")  # the outermost TimeLimit's
        if isinstance(horizon_steps, int) and isinstance(time_limit, int) and time_limit != horizon_steps:
            raise ValueError(
                f"The env's episodes last {horizon_steps} steps of h={self.dt} s (its horizon T), but a TimeLimit "
                f"wrapped around it says max_episode_steps={time_limit}: the time features and the terminal payoff "
                f"follow T. Set the episode length in seconds with the env's horizon=... kwarg "
                f"(horizon={time_limit * self.dt:g} for {time_limit} steps) instead of max_episode_steps."
            )
        for steps in (horizon_steps, time_limit):
            if isinstance(steps, int) and steps > 0:
                return steps
        return None

    def _check_window_fits_episode(self) -> None:
        assert self._window_range is not None and self.dt is not None
        shortest_window = self._window_range[0]
        steps = self._episode_steps() if self.env is not None else None
        if steps is not None and shortest_window > steps:
            raise ValueError(
                f"window_length {shortest_window} is longer than the env's episodes ({steps} steps of h={self.dt} s): "
                f"every window would be cut at the episode end. Use window_length <= {steps} "
                f"(or window_time <= {steps * self.dt:g} s)."
            )

    def _check_finite_transition(self, new_obs: Any, reward: np.ndarray) -> None:
        """Reject NaN or infinite rewards and observations before they reach the buffer."""
        observations = new_obs.values() if isinstance(new_obs, dict) else [new_obs]
        if np.all(np.isfinite(reward)) and all(np.all(np.isfinite(obs)) for obs in observations):
            return
        assert self.env is not None
        spec = env_attribute(self.env, "spec")
        name = spec.id if spec is not None else type(self.env.unwrapped).__name__
        what = "reward" if not np.all(np.isfinite(reward)) else "observation"
        raise ValueError(
            f"The env {name} returned a non-finite {what} at timestep {self.num_timesteps} "
            f"(rewards {reward}); {type(self).__name__} stopped before storing it. "
            "Fix the env, or clip its outputs with a wrapper."
        )

    def _store_transition(self, replay_buffer, buffer_action, new_obs, reward, dones, infos) -> None:
        self._check_finite_transition(new_obs, reward)
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)

    def _update_info_buffer(self, infos: list[dict[str, Any]], dones: np.ndarray | None = None) -> None:
        super()._update_info_buffer(infos, dones)
        for info in infos:
            episode = info.get(INTEGRAL_EPISODE_KEY)
            if episode is not None:
                self.ep_integral_buffer.append({**episode, "timesteps": self.num_timesteps})
                self.n_integral_episodes += 1

    def dump_logs(self) -> None:
        if len(self.ep_integral_buffer) > 0:
            for key in ("integral_return", "undiscounted_return"):
                self.logger.record(f"rollout/ep_{key}_mean", safe_mean([ep[key] for ep in self.ep_integral_buffer]))
        super().dump_logs()

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "actor", "critic", "value_target"]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return ["policy", "actor.optimizer", "critic.optimizer"], []
