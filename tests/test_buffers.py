"""SequenceReplayBuffer against a brute-force reference built from the raw history of each env."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from gymnasium import spaces

from sb3_ct import SequenceReplayBuffer

OBS_SPACE = spaces.Box(-np.inf, np.inf, shape=(2,), dtype=np.float32)
ACTION_SPACE = spaces.Box(-1, 1, shape=(1,), dtype=np.float32)


def fill_buffer(buffer_size: int, n_envs: int, n_steps: int, seed: int, handle_timeout_termination: bool = True):
    """
    Add ``n_steps`` vector steps with random episode ends; each transition's observation encodes
    (env, global step) so windows can be checked against the history.
    """
    rng = np.random.default_rng(seed)
    buffer = SequenceReplayBuffer(
        buffer_size * n_envs,
        OBS_SPACE,
        ACTION_SPACE,
        device="cpu",
        n_envs=n_envs,
        handle_timeout_termination=handle_timeout_termination,
    )
    history: list[list[dict]] = [[] for _ in range(n_envs)]
    for step in range(n_steps):
        obs = np.array([[env, step] for env in range(n_envs)], dtype=np.float32)
        next_obs = obs + np.array([0, 0.5], dtype=np.float32)
        end = rng.random(n_envs)
        terminated = end < 0.08
        truncated = (end >= 0.08) & (end < 0.16)
        dones = terminated | truncated
        infos = []
        for env in range(n_envs):
            info: dict = {}
            if truncated[env]:
                info["TimeLimit.truncated"] = True
            if dones[env]:
                info["terminal_reward"] = float(100 * env + step)
            infos.append(info)
            history[env].append(
                dict(
                    obs=obs[env],
                    next_obs=next_obs[env],
                    reward=float(step),
                    terminated=terminated[env],
                    truncated=truncated[env],
                    payoff=info.get("terminal_reward", 0.0),
                )
            )
        buffer.add(obs, next_obs, rng.uniform(-1, 1, size=(n_envs, 1)), np.arange(n_envs) + step, dones, infos)
    return buffer, history


def reference_window(
    buffer: SequenceReplayBuffer, history, pos: int, env: int, length: int, handle_timeout_termination: bool = True
):
    n_stored = buffer.size()
    chronological = (pos - buffer.pos) % buffer.buffer_size if buffer.full else pos
    stored = history[env][len(history[env]) - n_stored :]
    steps = []
    for offset in range(length):
        if chronological + offset >= n_stored:
            break
        transition = stored[chronological + offset]
        steps.append(transition)
        if transition["terminated"] or transition["truncated"]:
            break
    last = steps[-1]
    ended = last["terminated"] or last["truncated"]
    truncated = last["truncated"] and handle_timeout_termination
    terminated = ended and not truncated
    return steps, last, terminated, truncated


@pytest.mark.parametrize(
    "buffer_size,n_envs,n_steps,seed",
    [(50, 1, 30, 0), (50, 1, 137, 1), (16, 3, 16, 2), (23, 4, 200, 3), (7, 2, 61, 4)],
)
@pytest.mark.parametrize("handle_timeout_termination", [True, False])
def test_windows_match_brute_force(buffer_size, n_envs, n_steps, seed, handle_timeout_termination):
    buffer, history = fill_buffer(buffer_size, n_envs, n_steps, seed, handle_timeout_termination)
    length = 6
    positions, envs = np.meshgrid(np.arange(buffer.size()), np.arange(n_envs), indexing="ij")
    positions, envs = positions.ravel(), envs.ravel()
    windows = buffer._get_windows(positions, envs, length)
    assert windows.observations.shape == (len(positions), length, 2)
    assert windows.actions.shape == (len(positions), length, 1)
    for b, (pos, env) in enumerate(zip(positions, envs, strict=False)):
        steps, last, terminated, truncated = reference_window(buffer, history, pos, env, length, handle_timeout_termination)
        n_valid = len(steps)
        expected_mask = np.zeros(length)
        expected_mask[:n_valid] = 1
        np.testing.assert_array_equal(windows.mask[b].numpy(), expected_mask)
        np.testing.assert_array_equal(windows.observations[b, :n_valid].numpy(), np.stack([s["obs"] for s in steps]))
        np.testing.assert_array_equal(windows.rewards[b, :n_valid].numpy(), [s["reward"] + env for s in steps])
        np.testing.assert_array_equal(windows.rewards[b, n_valid:].numpy(), 0.0)
        np.testing.assert_array_equal(windows.next_observations[b].numpy(), last["next_obs"])
        assert windows.terminated[b].item() == float(terminated)
        assert windows.truncated[b].item() == float(truncated)
        assert windows.terminal_rewards[b].item() == pytest.approx(last["payoff"])
        # consecutive steps of one env
        assert np.all(windows.observations[b, :n_valid, 0].numpy() == env)
        assert np.all(np.diff(windows.observations[b, :n_valid, 1].numpy()) == 1)


@pytest.mark.parametrize("buffer_size,n_envs,n_steps,seed", [(40, 1, 25, 0), (40, 2, 173, 5), (9, 3, 100, 6)])
def test_terminal_samples_are_the_stored_episode_ends(buffer_size, n_envs, n_steps, seed):
    buffer, history = fill_buffer(buffer_size, n_envs, n_steps, seed)
    n_stored = buffer.size()
    expected = {
        (env, float(t["next_obs"][1])): t["payoff"]
        for env in range(n_envs)
        for t in history[env][len(history[env]) - n_stored :]
        if t["terminated"] or t["truncated"]
    }
    assert buffer.n_episode_ends == len(expected)
    samples = buffer.sample_terminal(2000)
    assert samples is not None
    seen = set()
    for obs, payoff in zip(samples.observations.numpy(), samples.terminal_rewards.numpy(), strict=False):
        key = (int(obs[0]), float(obs[1]))
        assert key in expected
        assert payoff == pytest.approx(expected[key])
        seen.add(key)
    assert seen == set(expected)  # every stored end can be drawn


def test_sampling_shapes_and_no_terminal_before_any_episode_end():
    buffer = SequenceReplayBuffer(100, OBS_SPACE, ACTION_SPACE, device="cpu", n_envs=2)
    assert buffer.sample_terminal(4) is None
    for step in range(10):
        obs = np.full((2, 2), step, dtype=np.float32)
        buffer.add(obs, obs + 1, np.zeros((2, 1)), np.ones(2), np.zeros(2), [{}, {}])
    windows = buffer.sample_windows(32, 4)
    assert windows.observations.shape == (32, 4, 2)
    assert windows.mask.shape == (32, 4)
    assert windows.next_observations.shape == (32, 2)
    assert windows.mask[:, 0].eq(1).all()
    assert buffer.sample_terminal(4) is None
    # the one-step SB3 interface still works
    assert buffer.sample(8).observations.shape == (8, 2)


def test_no_length_assertion_against_buffer_size():
    # rl_zoo3 loads models with buffer_size=1: construction must not check L against it
    buffer = SequenceReplayBuffer(1, OBS_SPACE, ACTION_SPACE, device="cpu")
    obs = np.zeros((1, 2), dtype=np.float32)
    buffer.add(obs, obs, np.zeros((1, 1)), np.zeros(1), np.zeros(1), [{}])
    windows = buffer.sample_windows(3, 10)
    assert windows.mask.sum(dim=1).eq(1).all()


def test_vecnormalize_is_applied():
    class FakeNormalize:
        def normalize_obs(self, obs):
            return obs * 2

        def normalize_reward(self, reward):
            return reward / 4

    buffer = SequenceReplayBuffer(10, OBS_SPACE, ACTION_SPACE, device="cpu")
    for step in range(3):
        obs = np.full((1, 2), step, dtype=np.float32)
        info = {"terminal_reward": 8.0, "TimeLimit.truncated": True} if step == 2 else {}
        buffer.add(obs, obs + 1, np.zeros((1, 1)), np.full(1, 4.0), np.array([step == 2]), [info])
    windows = buffer._get_windows(np.array([0]), np.array([0]), 5, env=FakeNormalize())
    th.testing.assert_close(windows.observations[0, :3, 0], th.tensor([0.0, 2.0, 4.0]))
    th.testing.assert_close(windows.rewards[0], th.tensor([1.0, 1.0, 1.0, 0.0, 0.0]))
    th.testing.assert_close(windows.next_observations[0], th.tensor([6.0, 6.0]))
    terminal = buffer.sample_terminal(2, env=FakeNormalize())
    assert terminal is not None
    th.testing.assert_close(terminal.terminal_rewards, th.tensor([2.0, 2.0]))


def test_rejects_unsupported_configurations():
    with pytest.raises(ValueError, match="FlattenObservation"):
        SequenceReplayBuffer(10, spaces.Dict({"a": OBS_SPACE}), ACTION_SPACE)
    with pytest.raises(ValueError, match="optimize_memory_usage"):
        SequenceReplayBuffer(10, OBS_SPACE, ACTION_SPACE, optimize_memory_usage=True, handle_timeout_termination=False)
    buffer = SequenceReplayBuffer(10, OBS_SPACE, ACTION_SPACE)
    with pytest.raises(RuntimeError, match="empty"):
        buffer.sample_windows(2, 3)


