"""Replay buffer that samples windows of consecutive transitions (Algorithm 1 of the paper)."""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.vec_env import VecNormalize

TERMINAL_REWARD_KEY = "terminal_reward"


class WindowSamples(NamedTuple):
    """
    A batch of ``B`` windows of ``L`` consecutive transitions, each from one env's trajectory.

    Step ``l`` of window ``b`` is real data where ``mask[b, l] == 1``; a window is cut short
    (masked, not dropped) at an episode end or at the buffer's write head.

    :param observations: ``(B, L, *obs_shape)`` states ``x_k ... x_{k+L-1}``
    :param actions: ``(B, L, action_dim)`` actions ``a_k ... a_{k+L-1}`` (scaled to [-1, 1])
    :param rewards: ``(B, L)`` reward *rates* ``r_k ... r_{k+L-1}``
    :param mask: ``(B, L)`` 1.0 for valid steps, 0.0 past the end of the window
    :param next_observations: ``(B, *obs_shape)`` the state after the last valid step,
        to bootstrap from
    :param terminated: ``(B,)`` 1.0 when the last valid step ended the episode by termination:
        the bootstrap value is then the terminal payoff, not the value network
    :param truncated: ``(B,)`` 1.0 when the last valid step ended the episode by truncation
        (time limit): the bootstrap value is the value network at ``next_observations``
    :param terminal_rewards: ``(B,)`` terminal payoff ``g`` paid at the last valid step (0 if none)
    """

    observations: th.Tensor
    actions: th.Tensor
    rewards: th.Tensor
    mask: th.Tensor
    next_observations: th.Tensor
    terminated: th.Tensor
    truncated: th.Tensor
    terminal_rewards: th.Tensor


class TerminalSamples(NamedTuple):
    """
    A batch of episode-end states with their terminal payoff.

    :param observations: ``(B, *obs_shape)`` the last state of an episode ``x_T``
    :param terminal_rewards: ``(B,)`` the terminal payoff ``g(x_T)``
    """

    observations: th.Tensor
    terminal_rewards: th.Tensor


class SequenceReplayBuffer(ReplayBuffer):
    """
    Replay buffer that returns windows of ``L`` consecutive transitions.

    It stores what SB3's :class:`~stable_baselines3.common.buffers.ReplayBuffer` stores, plus the
    terminal payoff ``info["terminal_reward"]`` of each transition, and keeps an index of episode
    ends so that :meth:`sample_terminal` is cheap. It can be passed to any off-policy algorithm as
    ``replay_buffer_class``; :meth:`sample` still returns SB3's one-step samples.

    Windows are drawn from one env's column of the buffer: a start transition is chosen uniformly
    among the stored ones, and the window runs forward in time from it until ``L`` steps, an
    episode end (included) or the newest transition, whichever comes first.

    :param buffer_size: Max number of transitions in the buffer (over all envs)
    :param observation_space: Observation space (a ``Box``)
    :param action_space: Action space
    :param device: PyTorch device
    :param n_envs: Number of parallel environments
    :param optimize_memory_usage: Not supported (windows need the stored next observations)
    :param handle_timeout_termination: Treat time-limit truncations as truncations (bootstrap with
        the value network) rather than terminations
    """

    terminal_rewards: np.ndarray

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        device: th.device | str = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
    ):
        if isinstance(observation_space, spaces.Dict):
            raise ValueError(
                "SequenceReplayBuffer does not support Dict observation spaces: "
                "wrap the env in gymnasium.wrappers.FlattenObservation."
            )
        if optimize_memory_usage:
            raise ValueError(
                "SequenceReplayBuffer does not support optimize_memory_usage=True: windows bootstrap "
                "from the stored next observation of each transition. Pass optimize_memory_usage=False."
            )
        super().__init__(
            buffer_size,
            observation_space,
            action_space,
            device=device,
            n_envs=n_envs,
            optimize_memory_usage=False,
            handle_timeout_termination=handle_timeout_termination,
        )
        self.terminal_rewards = np.zeros((self.buffer_size, self.n_envs), dtype=np.float32)
        # Flat indices (pos * n_envs + env) of episode ends, oldest first, in a ring.
        # The buffer overwrites transitions oldest first too, so the entries of an overwritten
        # position are always at the front of the ring.
        self._episode_ends = np.zeros(self.buffer_size * self.n_envs, dtype=np.int64)
        self._episode_ends_start = 0
        self._n_episode_ends = 0

    def reset(self) -> None:
        super().reset()
        self._episode_ends_start = 0
        self._n_episode_ends = 0

    def add(
        self,
        obs: np.ndarray,
        next_obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        pos = self.pos
        self._forget_episode_ends_at(pos)
        self.terminal_rewards[pos] = [float(info.get(TERMINAL_REWARD_KEY, 0.0)) for info in infos]
        super().add(obs, next_obs, action, reward, done, infos)
        ended = np.flatnonzero(np.asarray(done).reshape(self.n_envs))
        if len(ended) > 0:
            capacity = len(self._episode_ends)
            slots = (self._episode_ends_start + self._n_episode_ends + np.arange(len(ended))) % capacity
            self._episode_ends[slots] = pos * self.n_envs + ended
            self._n_episode_ends += len(ended)

    def _forget_episode_ends_at(self, pos: int) -> None:
        """Drop the indexed episode ends stored at ``pos``, which is about to be overwritten."""
        if not self.full:
            return
        capacity = len(self._episode_ends)
        while self._n_episode_ends > 0 and self._episode_ends[self._episode_ends_start] // self.n_envs == pos:
            self._episode_ends_start = (self._episode_ends_start + 1) % capacity
            self._n_episode_ends -= 1

    @property
    def n_episode_ends(self) -> int:
        """Number of stored transitions that end an episode (termination or truncation)."""
        return self._n_episode_ends

    def _chronological_index(self, positions: np.ndarray) -> np.ndarray:
        """Age rank of buffer positions: 0 for the oldest stored transition."""
        if self.full:
            return (positions - self.pos) % self.buffer_size
        return positions

    @staticmethod
    def _as_network_input(observations) -> np.ndarray:
        """Float observations as float32: the networks compute in float32, and converting here
        (once per sample) saves a conversion in every network call of the gradient step."""
        observations = np.asarray(observations)
        if np.issubdtype(observations.dtype, np.floating):
            return observations.astype(np.float32, copy=False)
        return observations

    def sample_windows(self, batch_size: int, window_length: int, env: VecNormalize | None = None) -> WindowSamples:
        """
        Sample ``batch_size`` windows of (up to) ``window_length`` consecutive transitions.

        :param batch_size: Number of windows ``B``
        :param window_length: Number of transitions ``L`` in a full window
        :param env: associated VecNormalize env, to normalize observations and rewards
        :return: the windows, see :class:`WindowSamples`
        """
        if window_length < 1:
            raise ValueError(f"window_length must be at least 1, got {window_length}.")
        n_stored = self.size()
        if n_stored == 0:
            raise RuntimeError("Cannot sample windows from an empty SequenceReplayBuffer: collect transitions first.")
        if self.full:
            start_pos = np.random.randint(0, self.buffer_size, size=batch_size)
        else:
            start_pos = np.random.randint(0, self.pos, size=batch_size)
        env_indices = np.random.randint(0, self.n_envs, size=batch_size)
        return self._get_windows(start_pos, env_indices, window_length, env=env)

    def _get_windows(
        self,
        start_pos: np.ndarray,
        env_indices: np.ndarray,
        window_length: int,
        env: VecNormalize | None = None,
    ) -> WindowSamples:
        steps = np.arange(window_length)
        positions = (start_pos[:, None] + steps) % self.buffer_size  # (B, L)
        envs = env_indices[:, None]
        # A step is stored if it is not newer than the newest transition ...
        stored = self._chronological_index(start_pos)[:, None] + steps < self.size()
        # ... and it belongs to the start's episode if no earlier step of the window ended it.
        dones = self.dones[positions, envs] * stored
        ended_before = np.cumsum(dones, axis=1) - dones
        mask = stored & (ended_before == 0)

        last = mask.sum(axis=1) - 1
        batch = np.arange(len(start_pos))
        last_pos = positions[batch, last]
        episode_end = self.dones[last_pos, env_indices]
        timeout = self.timeouts[last_pos, env_indices] if self.handle_timeout_termination else 0.0
        terminated = episode_end * (1.0 - timeout)
        truncated = episode_end * timeout

        obs_shape = self.obs_shape
        observations = self._normalize_obs(self.observations[positions, envs].reshape(-1, *obs_shape), env)
        next_observations = self._normalize_obs(self.next_observations[last_pos, env_indices], env)
        rewards = self._normalize_reward(self.rewards[positions, envs], env)
        terminal_rewards = self._normalize_reward(self.terminal_rewards[last_pos, env_indices], env) * episode_end
        data = (
            self._as_network_input(observations).reshape(*positions.shape, *obs_shape),
            self.actions[positions, envs],
            rewards * mask,
            mask.astype(np.float32),
            self._as_network_input(next_observations),
            terminated.astype(np.float32),
            truncated.astype(np.float32),
            terminal_rewards.astype(np.float32),
        )
        return WindowSamples(*(self.to_torch(array) for array in data))

    def sample_terminal(self, batch_size: int, env: VecNormalize | None = None) -> TerminalSamples | None:
        """
        Sample ``batch_size`` episode-end states ``x_T`` with their terminal payoff ``g(x_T)``.

        :param batch_size: Number of states
        :param env: associated VecNormalize env, to normalize observations and payoffs
        :return: the samples, or ``None`` while no episode has ended yet
        """
        if self._n_episode_ends == 0:
            return None
        picks = (self._episode_ends_start + np.random.randint(0, self._n_episode_ends, size=batch_size)) % len(
            self._episode_ends
        )
        flat = self._episode_ends[picks]
        positions, env_indices = flat // self.n_envs, flat % self.n_envs
        data = (
            self._as_network_input(self._normalize_obs(self.next_observations[positions, env_indices], env)),
            self._normalize_reward(self.terminal_rewards[positions, env_indices], env),
        )
        return TerminalSamples(*(self.to_torch(array) for array in data))
