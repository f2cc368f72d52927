"""CT-DDPG: Continuous Time Deep Deterministic Policy Gradient (Algorithm 1 of Cheng, Guo, Zhang)."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import torch as th
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.noise import (
    ActionNoise,
    NormalActionNoise,
    OrnsteinUhlenbeckActionNoise,
    VectorizedActionNoise,
)
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.preprocessing import get_action_dim
from stable_baselines3.common.type_aliases import GymEnv, Schedule
from stable_baselines3.td3.policies import Actor

from sb3_ct.common.buffers import TerminalSamples, WindowSamples
from sb3_ct.common.martingale import (
    advantage_gradient_for,
    sample_later_steps,
    target_and_first_step_loss,
    value_losses,
    window_targets,
)
from sb3_ct.common.noise import GaussianActionNoise, bind_action_noise, set_noise_step_size
from sb3_ct.common.off_policy import ContinuousTimeAlgorithm
from sb3_ct.common.policies import ValueNetwork, frozen, polyak_update_
from sb3_ct.common.timing import WindowLength
from sb3_ct.ctddpg.lq_policies import LinearQuadraticPolicy
from sb3_ct.ctddpg.policies import AdvantageValueCritic, CTDDPGPolicy, MlpPolicy

# the paper's exploration, sigma_explore = 0.1 per step in the scaled action (sized by the algorithm)
PAPER_EXPLORATION = GaussianActionNoise(std=0.1)
DEFAULT_CRITIC_WARMUP_STEPS = 500
DEFAULT_PRE_TANH_PENALTY = 1e-3
# a scaled action beyond this is counted as at the bound (tanh' < 0.02)
SATURATION_THRESHOLD = 0.99


class CTDDPG(ContinuousTimeAlgorithm):
    """
    Continuous Time Deep Deterministic Policy Gradient (CT-DDPG), Algorithm 1 of "Deterministic Policy Gradient
    for Reinforcement Learning with Continuous Time and State" (Cheng, Guo, Zhang).

    Learns a deterministic policy ``mu_phi``, an advantage rate ``q_psi(x~, a) = qbar_psi(x~, a) - qbar_psi(x~,
    mu_phi(x~))`` and a value ``V_theta`` from the martingale characterization of the advantage rate, with a windowed
    temporal-difference loss whose gradient variance stays bounded as ``h`` shrinks when ``L h`` is held fixed
    (Theorem 4.3). Rewards are *rates* (the loss multiplies them by ``h``); the terminal payoff ``g(x_T)`` is read
    from ``info["terminal_reward"]`` on an episode's last step. Choosing the arguments: docs/ctddpg.md.

    :param policy: the policy model to use (``"MlpPolicy"``, ``"LinearQuadraticPolicy"`` or a :class:`CTDDPGPolicy`)
    :param env: the environment to learn from (if registered in Gymnasium, can be str); its step size in seconds is
        its ``dt`` (``env.unwrapped.dt``) unless ``dt`` is given
    :param learning_rate: learning rate for Adam, the same for every network; can be a function of the progress
        remaining (from 1 to 0)
    :param buffer_size: size of the replay buffer (transitions over all envs)
    :param learning_starts: how many steps of the model to collect transitions for before learning starts
    :param batch_size: number of windows (and of terminal states) per gradient step
    :param tau: soft update coefficient of the target value network
    :param train_freq: update the model every ``train_freq`` steps (the paper's ``m``), or a tuple like ``(5, "step")``
    :param gradient_steps: gradient steps after each rollout; ``-1``: as many as env steps in the rollout
    :param action_noise: exploration added to the scaled action, an SB3 ``ActionNoise`` or ``None``; default
        ``GaussianActionNoise(std=0.1)``, the paper's. The noises of :mod:`sb3_ct.common.noise` are sized to the
        action space and follow the env's ``h`` (``WhiteActionNoise``: the same perturbation per second at any ``h``)
    :param replay_buffer_class: :class:`SequenceReplayBuffer` (default) or a subclass
    :param replay_buffer_kwargs: keyword arguments to pass to the replay buffer on creation
    :param train_time: seconds of experience between updates (default ``None``: ``train_freq``); overrides
        ``train_freq`` with ``round(train_time / h)`` steps, the same updates per second at any ``h``
    :param buffer_time: replay capacity in seconds of experience over all envs (default ``None``: ``buffer_size``);
        overrides ``buffer_size`` with ``round(buffer_time / h)`` transitions
    :param window_length: transitions ``L`` per window: an int, or a ``(low, high)`` pair drawn uniformly per
        gradient step (default and paper: ``(2, 10)``)
    :param window_time: window duration in seconds, or a ``(low, high)`` range (default ``None``); overrides
        ``window_length`` with ``L = round(delta / h)``, which keeps ``L h`` fixed as ``h`` changes
    :param discount_rate: discount rate ``beta`` per second, the per-step factor ``exp(-beta h)``; ``None`` (default):
        the env's own where it states one (``env.unwrapped.discount_rate``), else 0.8; another than the env's is refused
    :param terminal_weight: weight ``alpha`` of the terminal value constraint ``(V(x_T) - g(x_T))^2`` (0.002)
    :param advantage_gradient: which advantage rates carry the critic's gradient: ``"window_start"`` (default, the
        test function of the paper's Section 4), ``"window"`` (every step: Algorithm 1 read literally) or
        ``"first_step"`` (the first step's own residual); see docs/ctddpg.md
    :param later_step_samples: how many of a window's later steps the target evaluates, drawn and weighted so that it
        stays unbiased (default ``None``: every step); a cheaper gradient step, a noisier target
    :param centred_test_function: centre the advantage's test function on the exploration noise, so that a residual
        of the state alone leaves ``q``'s curvature in the action (default ``False``)
    :param critic_warmup_steps: gradient steps of the critic alone before the actor's first (default 500; 0: the
        paper's schedule)
    :param pre_tanh_penalty: weight ``lambda`` of ``h lambda mean(u^2)`` on the actor's pre-tanh output ``u``, which
        keeps it out of the tanh's saturation (default 1e-3; 0: the paper's actor)
    :param actor_average_rate: Polyak rate per gradient step of a moving average of the actor's weights that
        deterministic predictions use (default ``None``: the live actor); spans about ``1 / rate`` steps
    :param dt: step size ``h`` in seconds; overrides the env's ``dt``
    :param stats_window_size: window size for the rollout logging (episodes)
    :param tensorboard_log: the log location for tensorboard (if None, no logging)
    :param policy_kwargs: additional arguments to be passed to the policy on creation, e.g.
        ``dict(net_arch=dict(pi=[64, 64], qf=[64, 64], vf=[64, 64]))``
    :param verbose: verbosity level: 0 for no output, 1 for info messages, 2 for debug messages
    :param seed: seed for the pseudo random generators
    :param device: device (cpu, cuda, ...) to run on
    :param _init_setup_model: whether or not to build the network at the creation of the instance
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "MlpPolicy": MlpPolicy,
        "LinearQuadraticPolicy": LinearQuadraticPolicy,
    }
    policy: CTDDPGPolicy
    actor: Actor
    critic: AdvantageValueCritic
    value_target: ValueNetwork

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
        window_length: WindowLength = (2, 10),
        window_time: float | tuple[float, float] | None = None,
        discount_rate: float | None = None,
        terminal_weight: float = 0.002,
        advantage_gradient: str = "window_start",
        later_step_samples: int | None = None,
        centred_test_function: bool = False,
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
            learning_rate,
            buffer_size,
            learning_starts,
            batch_size,
            tau,
            train_freq,
            gradient_steps,
            action_noise=None,
            replay_buffer_class=replay_buffer_class,
            replay_buffer_kwargs=replay_buffer_kwargs,
            window_length=window_length,
            window_time=window_time,
            discount_rate=discount_rate,
            terminal_weight=terminal_weight,
            advantage_gradient=advantage_gradient,
            dt=dt,
            policy_kwargs=policy_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            seed=seed,
            device=device,
            critic_warmup_steps=critic_warmup_steps,
            train_time=train_time,
            buffer_time=buffer_time,
        )
        if not (isinstance(pre_tanh_penalty, (int, float)) and pre_tanh_penalty >= 0):
            raise ValueError(f"pre_tanh_penalty (lambda) must be a number >= 0, 0 for none, got {pre_tanh_penalty!r}.")
        self.pre_tanh_penalty = float(pre_tanh_penalty)
        self.later_step_samples = self._check_later_step_samples(later_step_samples, advantage_gradient)
        self.action_noise = self._bind_action_noise(action_noise)
        self.centred_test_function = bool(centred_test_function)
        if self.centred_test_function and getattr(self, "action_space", None) is not None:
            self._exploration_std()  # a clear error now rather than at the first gradient step
        self.actor_average_rate = self._check_actor_average_rate(actor_average_rate)
        if self.actor_average_rate is not None:
            self.policy_kwargs = {**self.policy_kwargs, "actor_average": True}
        if _init_setup_model:
            self._setup_model()

    @staticmethod
    def _check_actor_average_rate(actor_average_rate: float | None) -> float | None:
        if actor_average_rate is None:
            return None
        if not (isinstance(actor_average_rate, (int, float)) and 0 < actor_average_rate <= 1):
            raise ValueError(
                "actor_average_rate is the Polyak rate per gradient step of the actor's moving average and must be in "
                f"(0, 1] (1e-4 spans about 10,000 gradient steps), or None for no average, got {actor_average_rate!r}."
            )
        return float(actor_average_rate)

    @staticmethod
    def _check_later_step_samples(later_step_samples: int | None, advantage_gradient: str) -> int | None:
        if later_step_samples is None:
            return None
        if isinstance(later_step_samples, bool) or not (isinstance(later_step_samples, int) and later_step_samples >= 1):
            raise ValueError(f"later_step_samples must be an int >= 1, or None for every step, got {later_step_samples!r}.")
        if advantage_gradient not in ("window_start", "first_step"):
            raise ValueError(
                f"later_step_samples={later_step_samples} needs advantage_gradient='window_start' or 'first_step' (the "
                f"later steps' rates enter their targets as values); with {advantage_gradient!r} every step carries a "
                "gradient: pass None."
            )
        return later_step_samples

    def _bind_action_noise(self, action_noise: ActionNoise | None) -> ActionNoise | None:
        if not (action_noise is None or isinstance(action_noise, ActionNoise)):
            raise ValueError(
                f"action_noise must be an SB3 ActionNoise or None, got {action_noise!r}: for example "
                "sb3_ct.common.noise.GaussianActionNoise(std=0.1) or WhiteActionNoise(intensity=0.02)."
            )
        if getattr(self, "action_space", None) is None:
            return action_noise  # loading: the saved noise is restored
        return bind_action_noise(action_noise, get_action_dim(self.action_space), self.dt)

    def _follow_env_timing(self) -> None:
        super()._follow_env_timing()
        assert self.dt is not None
        set_noise_step_size(self.action_noise, self.dt)  # the noises given per second step with the new h

    def _advantage_rates(self, windows: WindowSamples, start_policy_actions: th.Tensor) -> th.Tensor:
        """
        ``q_psi(x~, a) = qbar_psi(x~, a) - qbar_psi(x~, mu_phi(x~))`` on every window step (eq. 4.1),
        the policy output detached.

        Only the steps whose ``q`` carries a gradient go through autograd: with ``"window_start"`` the window
        starts (``2 B`` rows of the advantage network), the later steps (all, or a weighted draw of
        ``later_step_samples`` per window) in one pass without gradient.

        :param windows: the sampled windows
        :param start_policy_actions: ``mu_phi`` at the window starts, already computed for the actor step
        """
        batch, length = windows.mask.shape
        if advantage_gradient_for(self.advantage_gradient, length) in ("window_start", "first_step") and length > 1:
            start_rates = self._recentred_advantage_rates(
                windows.observations[:, 0], windows.actions[:, 0], start_policy_actions.detach()
            )
            with th.no_grad():
                later_rates = self._later_advantage_rates(windows)
            return th.cat([start_rates[:, None], later_rates], dim=1)
        obs = windows.observations.reshape(batch * length, *windows.observations.shape[2:])
        policy_actions = start_policy_actions.detach()
        if length > 1:
            with th.no_grad():
                later_policy_actions = self.actor(obs.reshape(batch, length, -1)[:, 1:].reshape(batch * (length - 1), -1))
            policy_actions = th.cat(
                [policy_actions[:, None], later_policy_actions.reshape(batch, length - 1, -1)], dim=1
            ).reshape(batch * length, -1)
        return self._recentred_advantage_rates(obs, windows.actions.reshape(batch * length, -1), policy_actions).reshape(
            batch, length
        )

    def _later_advantage_rates(self, windows: WindowSamples) -> th.Tensor:
        """
        ``(B, L - 1)`` advantage rates of the later steps for the ``"window_start"`` target: of every step, or,
        with ``later_step_samples = m``, of ``m`` drawn steps per window weighted ``(n - 1) / m`` (0 elsewhere),
        whose discounted sum is an unbiased estimate of the full one (:func:`sample_later_steps`).
        """
        batch, length = windows.mask.shape
        obs_shape = windows.observations.shape[2:]
        samples = self.later_step_samples
        if samples is None or length - 1 <= samples:
            later_obs = windows.observations[:, 1:].reshape(batch * (length - 1), *obs_shape)
            later_actions = windows.actions[:, 1:].reshape(batch * (length - 1), -1)
            return self._recentred_advantage_rates(later_obs, later_actions, self.actor(later_obs)).reshape(batch, -1)
        steps, weights = sample_later_steps(windows.mask, samples)
        rows = th.arange(batch, device=steps.device)[:, None]
        drawn_obs = windows.observations[rows, steps].reshape(batch * samples, *obs_shape)
        drawn_actions = windows.actions[rows, steps].reshape(batch * samples, -1)
        drawn_rates = self._recentred_advantage_rates(drawn_obs, drawn_actions, self.actor(drawn_obs))
        rates = th.zeros(batch, length - 1, device=steps.device, dtype=drawn_rates.dtype)
        rates.scatter_(1, steps - 1, drawn_rates.reshape(batch, samples) * weights)
        return rates

    def _recentred_advantage_rates(self, obs: th.Tensor, actions: th.Tensor, policy_actions: th.Tensor) -> th.Tensor:
        """
        ``qbar(x, a) - qbar(x, mu(x))`` for ``(N, ...)`` rows, every evaluation in one batched pass.

        With ``centred_test_function`` (and gradients on) the value is the same and its gradient in ``psi`` is
        ``d qbar(x, a) - (d qbar(x, mu + e) + d qbar(x, mu - e)) / 2``, ``e`` a draw of the exploration noise.
        """
        centred = self.centred_test_function and th.is_grad_enabled()
        rows = [actions, policy_actions]
        if centred:
            noise = self._exploration_std() * th.randn(policy_actions.shape, device=self.device)
            rows += [th.clamp(policy_actions + noise, -1.0, 1.0), th.clamp(policy_actions - noise, -1.0, 1.0)]
        qbar = self.critic.advantage_rate(th.cat([obs] * len(rows)), th.cat(rows)).split(len(obs))
        if not centred:
            return (qbar[0] - qbar[1]).reshape(len(obs))
        # the test function's mean over the exploration at x taken out: a state-only error in the residual
        # then has no mean effect on psi (eq. 4.1's re-centring at mu(x) keeps the value)
        noise_mean = th.stack(qbar[2:]).mean(dim=0)
        return (qbar[0] - qbar[1].detach() - noise_mean + noise_mean.detach()).reshape(len(obs))

    def _exploration_std(self) -> th.Tensor:
        """Per action dimension, the stationary standard deviation of the exploration noise (scaled actions)."""
        noise = self.action_noise
        process = noise.base_noise if isinstance(noise, VectorizedActionNoise) else noise
        if isinstance(process, NormalActionNoise):
            std = process._sigma
        elif isinstance(process, OrnsteinUhlenbeckActionNoise):
            std = process._sigma / np.sqrt(2 * process._theta)
        else:
            raise ValueError(
                "centred_test_function=True draws the test function's reference actions from the exploration noise's "
                f"law and needs a Gaussian or Ornstein-Uhlenbeck action_noise, got {noise!r}: pass one of these, "
                "or centred_test_function=False."
            )
        return th.as_tensor(std, dtype=th.float32, device=self.device)

    def martingale_target(self, windows: WindowSamples, start_policy_actions: th.Tensor) -> th.Tensor:
        """
        Target of ``V(x_k)`` in the martingale loss (Algorithm 1), differentiable in ``psi``; with
        ``"first_step"`` the window's target and its first step's
        (:func:`~sb3_ct.common.martingale.first_step_martingale_targets`).

        :param windows: the sampled windows
        :param start_policy_actions: ``mu_phi`` at the window starts
        :return: ``(B,)`` targets, or ``(B, 2)`` first-step targets whose column 0 is the window's target
        """
        assert self.dt is not None
        rates = self._advantage_rates(windows, start_policy_actions)
        return window_targets(windows, rates, self.value_target, self.advantage_gradient, self.dt, self.discount_rate)

    def window_start_target(self, windows: WindowSamples) -> th.Tensor:
        target = self.martingale_target(windows, self.actor(windows.observations[:, 0]))
        return target[:, 0] if target.ndim == 2 else target

    def _policy_actions(self, states: th.Tensor) -> tuple[th.Tensor, th.Tensor | None]:
        """``mu_phi(x)`` and, for a tanh-squashed actor, its pre-tanh output (else ``None``)."""
        squash = self.actor.mu[-1] if isinstance(getattr(self.actor, "mu", None), th.nn.Sequential) else None
        if not isinstance(squash, th.nn.Tanh):
            return self.actor(states), None
        pre_tanh = self.actor.mu[:-1](self.actor.extract_features(states, self.actor.features_extractor))
        return squash(pre_tanh), pre_tanh

    def train(self, gradient_steps: int, batch_size: int = 256) -> None:
        assert self.dt is not None
        self.policy.set_training_mode(True)
        self._update_learning_rate(self._optimizers())
        logs: dict[str, list[float]] = {
            "martingale_loss": [],
            "terminal_loss": [],
            "critic_loss": [],
            "actor_loss": [],
            "window_length": [],
            "actions_at_bound": [],
            "pre_tanh_abs_mean": [],
            "inward_slope_at_bound": [],
        }
        advantage_loss_key = self._advantage_loss_key()
        if advantage_loss_key is not None:
            logs[advantage_loss_key] = []

        for _ in range(gradient_steps):
            self._n_updates += 1
            window_length, windows, terminal = self.sample_windows_and_terminals(batch_size)
            states = windows.observations[:, 0]
            # mu_phi(x_k) serves the critic's re-centring (detached) and the actor step: the critic
            # update does not change phi
            policy_actions, pre_tanh = self._policy_actions(states)

            # Critic: L_M + alpha L_C on (psi, theta)                        (Algorithm 1)
            targets = self.martingale_target(windows, policy_actions)
            target, advantage_loss = target_and_first_step_loss(windows, targets, self.value_target)
            martingale_loss, terminal_loss = self._critic_losses(windows, target, terminal, logs)
            critic_loss = martingale_loss + advantage_loss + self.terminal_weight * terminal_loss
            if advantage_loss_key is not None:
                logs[advantage_loss_key].append(advantage_loss.item())
            self._check_finite(critic_loss, "critic loss (martingale + terminal)")
            self.critic.optimizer.zero_grad()
            critic_loss.backward()
            self.critic.optimizer.step()

            actor_step = self._actor_step_due()
            if actor_step:
                # Actor: maximize h * mean qbar_psi(x, mu_phi(x)) with the critic frozen; freezing its
                # parameters also skips their gradients in this backward pass
                policy_actions.retain_grad()
                with frozen(self.critic.advantage):
                    actor_loss = -self.dt * self.critic.advantage_rate(states, policy_actions).mean()
                    if self.pre_tanh_penalty > 0 and pre_tanh is not None:
                        actor_loss = actor_loss + self.dt * self.pre_tanh_penalty * (pre_tanh**2).mean()
                    self._check_finite(actor_loss, "actor loss")
                    self.actor.optimizer.zero_grad()
                    actor_loss.backward()
                    self.actor.optimizer.step()
                logs["actor_loss"].append(actor_loss.item())
            log_saturation(policy_actions, pre_tanh, actor_step, logs)

            self._update_value_target(self.critic.value, self.value_target)

            logs["martingale_loss"].append(martingale_loss.item())
            logs["terminal_loss"].append(terminal_loss.item())
            logs["critic_loss"].append(critic_loss.item())  # the loss minimized, the advantage's extra loss included
            logs["window_length"].append(window_length)

        self._update_actor_average(gradient_steps)
        self._record_train_logs(logs)

    def _update_actor_average(self, gradient_steps: int) -> None:
        """Fold the actor after this call's ``k`` gradient steps into its average: ``k`` Polyak steps in one."""
        average = self.policy.actor_average
        if average is None or gradient_steps <= 0:
            return
        assert self.actor_average_rate is not None
        polyak_update_(average, self.actor, 1.0 - (1.0 - self.actor_average_rate) ** gradient_steps)

    def _optimizers(self) -> list[th.optim.Optimizer]:
        """The optimizers whose learning rate follows the schedule."""
        return [self.actor.optimizer, self.critic.optimizer]

    def _critic_losses(
        self, windows: WindowSamples, target: th.Tensor, terminal: TerminalSamples | None, logs: dict[str, list[float]]
    ) -> tuple[th.Tensor, th.Tensor]:
        """
        ``L_M`` and ``L_C`` on a batch (:func:`~sb3_ct.common.martingale.value_losses`), the paper's equal weights.
        The train step's one extension point: a subclass may weight the windows' residuals here.
        """
        martingale_loss, terminal_loss, _ = value_losses(self.critic.value, windows.observations[:, 0], target, terminal)
        return martingale_loss, terminal_loss


def log_saturation(
    policy_actions: th.Tensor, pre_tanh: th.Tensor | None, actor_step: bool, logs: dict[str, list[float]]
) -> None:
    """
    The saturation diagnostics of a train step: ``actions_at_bound`` (share of ``|mu(x)| > 0.99``), ``pre_tanh_abs_mean``
    and, after an actor step, ``inward_slope_at_bound``: among the saturated actions, the share whose critic slope
    ``d qbar / d a`` (``-grad / h`` up to a positive factor) points back into the box.
    """
    with th.no_grad():
        at_bound = policy_actions.abs() > SATURATION_THRESHOLD
        logs["actions_at_bound"].append(at_bound.float().mean().item())
        if pre_tanh is not None:
            logs["pre_tanh_abs_mean"].append(pre_tanh.abs().mean().item())
        if actor_step and at_bound.any():
            assert policy_actions.grad is not None
            inward = (policy_actions.grad * policy_actions.sign() > 0)[at_bound]
            logs["inward_slope_at_bound"].append(inward.float().mean().item())
