"""CT-SPG: continuous-time q-learning with stochastic policies (Jia & Zhou 2023), with windowed targets."""

from __future__ import annotations

from typing import Any, ClassVar

import torch as th
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, Schedule
from stable_baselines3.sac.policies import Actor as GaussianActor

from sb3_ct.common.buffers import WindowSamples
from sb3_ct.common.martingale import target_and_first_step_loss, value_losses, window_targets
from sb3_ct.common.off_policy import ContinuousTimeAlgorithm
from sb3_ct.common.policies import ValueNetwork, frozen
from sb3_ct.common.timing import WindowLength
from sb3_ct.ctddpg.policies import AdvantageValueCritic
from sb3_ct.ctspg.policies import CTSPGPolicy, MlpPolicy


class CTSPG(ContinuousTimeAlgorithm):
    """
    Continuous-time stochastic policy gradient / q-learning (CT-SPG, Jia & Zhou 2023).

    A Gaussian policy ``pi_phi`` with entropy temperature ``gamma``, a q-function ``q_psi`` and a value
    function ``V_theta``. The critic minimizes the same windowed martingale loss as CT-DDPG (with
    ``q_psi`` in place of the re-centred advantage; ``window_length=1`` is the original, ``L > 1``
    the paper's extension), plus the consistency penalty of eq. (3.3), estimated with
    ``n_action_samples`` actions ``a_i ~ pi(. | x~)`` per state::

        P = mean_batch ( (1/n) sum_i [ q_psi(x~, a_i) - gamma log pi(a_i | x~) ] )^2

    and the terminal constraint. The square of a sample mean is a biased estimate of the squared expectation:
    its gradient also holds ``(1/(2n)) d/dpsi Var_{a ~ pi}(q - gamma log pi)``, which pulls ``q`` towards
    ``gamma log pi + c``, i.e. towards copying the current policy, and which at small ``h`` outweighs the
    martingale signal on ``q`` (it enters ``L_M`` at scale ``h^2``); an unbiased split-sample estimate did no better
    (docs/experiment-log.md#ct-spgs-consistency-penalty).
    The policy moves towards ``pi ∝ exp(q / gamma)`` by minimizing
    ``h E_{a ~ pi}[ gamma log pi(a | x~) - q_psi(x~, a) ]`` with the reparameterization trick.
    The Gaussian is tanh-squashed into the action space as SB3's SAC does, with the tanh correction
    in ``log pi``. Deterministic predictions use the mean action.

    Parameters shared with :class:`~sb3_ct.ctddpg.CTDDPG` are documented there; in addition:

    :param advantage_gradient: ``"window_start"`` (default), ``"window"`` or ``"first_step"``, as CT-DDPG's
    :param critic_warmup_steps: gradient steps of the critic alone before the policy's first step
        (default 0 here: the entropy term keeps the Gaussian policy from saturating; see CT-DDPG's)
    :param temperature: entropy temperature ``gamma`` (paper: 0.1)
    :param n_action_samples: actions per state ``n`` in the consistency penalty (paper: 20)
    :param window_length: ``1`` (default, the original one-step target), an int ``L > 1``, or a
        ``(low, high)`` pair drawn per gradient step
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MlpPolicy}
    policy: CTSPGPolicy
    actor: GaussianActor
    critic: AdvantageValueCritic
    value_target: ValueNetwork

    def __init__(
        self,
        policy: str | type[CTSPGPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 3e-4,
        buffer_size: int = 1_000_000,
        learning_starts: int = 100,
        batch_size: int = 256,
        tau: float = 0.005,
        train_freq: int | tuple[int, str] = 1,
        gradient_steps: int = 1,
        replay_buffer_class: type[ReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        train_time: float | None = None,
        buffer_time: float | None = None,
        window_length: WindowLength = 1,
        window_time: float | tuple[float, float] | None = None,
        discount_rate: float | None = None,
        terminal_weight: float = 0.002,
        advantage_gradient: str = "window_start",
        critic_warmup_steps: int = 0,
        temperature: float = 0.1,
        n_action_samples: int = 20,
        dt: float | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ):
        if not temperature > 0:
            raise ValueError(f"temperature (gamma) must be positive (paper: 0.1), got {temperature}.")
        if int(n_action_samples) < 1:
            raise ValueError(f"n_action_samples must be >= 1 (paper: 20), got {n_action_samples}.")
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
        self.temperature = float(temperature)
        self.n_action_samples = int(n_action_samples)
        if _init_setup_model:
            self._setup_model()

    def martingale_target(self, windows: WindowSamples) -> th.Tensor:
        """
        Target of ``V(x_k)`` in the martingale loss, with ``q_psi`` of the taken actions (differentiable);
        ``(B, 2)`` with ``"first_step"``, as CT-DDPG's.
        """
        assert self.dt is not None
        batch, length = windows.mask.shape
        obs = windows.observations.reshape(batch * length, *windows.observations.shape[2:])
        q_taken = self.critic.advantage_rate(obs, windows.actions.reshape(batch * length, -1)).reshape(batch, length)
        assert self.dt is not None
        return window_targets(windows, q_taken, self.value_target, self.advantage_gradient, self.dt, self.discount_rate)

    def window_start_target(self, windows: WindowSamples) -> th.Tensor:
        target = self.martingale_target(windows)
        return target[:, 0] if target.ndim == 2 else target

    def consistency_penalty(self, states: th.Tensor) -> th.Tensor:
        """
        The consistency penalty of eq. (3.3), ``mean_batch (E_{a ~ pi}[q(x~, a) - gamma log pi(a | x~)])^2``,
        from ``n`` actions ``a_i ~ pi(. | x~)`` per state: the square of their mean.

        Differentiable in ``psi`` only: the actions and their log-probabilities are sampled without gradient.
        """
        repeated = states.repeat_interleave(self.n_action_samples, dim=0)
        with th.no_grad():
            actions, log_prob = self.actor.action_log_prob(repeated)
        q_values = self.critic.advantage_rate(repeated, actions)
        residual = (q_values - self.temperature * log_prob).reshape(len(states), self.n_action_samples)
        return (residual.mean(dim=1) ** 2).mean()

    def train(self, gradient_steps: int, batch_size: int = 256) -> None:
        assert self.dt is not None
        self.policy.set_training_mode(True)
        self._update_learning_rate([self.actor.optimizer, self.critic.optimizer])
        logs: dict[str, list[float]] = {
            "martingale_loss": [],
            "terminal_loss": [],
            "consistency_penalty": [],
            "actor_loss": [],
            "entropy": [],
            "window_length": [],
        }
        advantage_loss_key = self._advantage_loss_key()
        if advantage_loss_key is not None:
            logs[advantage_loss_key] = []
        for _ in range(gradient_steps):
            self._n_updates += 1
            window_length, windows, terminal = self.sample_windows_and_terminals(batch_size)
            states = windows.observations[:, 0]

            # Critic: L_M + alpha L_C + consistency penalty on (psi, theta)
            target, advantage_loss = target_and_first_step_loss(windows, self.martingale_target(windows), self.value_target)
            martingale_loss, terminal_loss, _ = value_losses(self.critic.value, states, target, terminal)
            penalty = self.consistency_penalty(states)
            critic_loss = (
                martingale_loss + advantage_loss + self.terminal_weight * terminal_loss + penalty
            )
            if advantage_loss_key is not None:
                logs[advantage_loss_key].append(advantage_loss.item())
            self._check_finite(critic_loss, "critic loss (martingale + terminal + consistency)")
            self.critic.optimizer.zero_grad()
            critic_loss.backward()
            self.critic.optimizer.step()

            # Policy towards exp(q / gamma): minimize h E[gamma log pi - q], critic frozen
            if self._actor_step_due():
                with frozen(self.critic.advantage):
                    actions, log_prob = self.actor.action_log_prob(states)
                    q_values = self.critic.advantage_rate(states, actions)
                    actor_loss = self.dt * (self.temperature * log_prob - q_values).mean()
                    self._check_finite(actor_loss, "actor loss")
                    self.actor.optimizer.zero_grad()
                    actor_loss.backward()
                    self.actor.optimizer.step()
                logs["actor_loss"].append(actor_loss.item())
                logs["entropy"].append(-log_prob.mean().item())

            self._update_value_target(self.critic.value, self.value_target)

            logs["martingale_loss"].append(martingale_loss.item())
            logs["terminal_loss"].append(terminal_loss.item())
            logs["consistency_penalty"].append(penalty.item())
            logs["window_length"].append(window_length)
        self._record_train_logs(logs)
