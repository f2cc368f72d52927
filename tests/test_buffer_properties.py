"""Property-based tests of SequenceReplayBuffer (hypothesis)."""

import numpy as np
from gymnasium import spaces
from hypothesis import given, settings
from hypothesis import strategies as st

from sb3_ct import SequenceReplayBuffer

OBS_SPACE = spaces.Box(-np.inf, np.inf, shape=(3,), dtype=np.float32)
ACTION_SPACE = spaces.Box(-1, 1, shape=(1,), dtype=np.float32)


@st.composite
def histories(draw):
    n_envs = draw(st.integers(1, 4))
    buffer_size = draw(st.integers(1, 30))
    n_steps = draw(st.integers(1, 80))
    # per env and step: 0 continue, 1 terminate, 2 truncate
    ends = draw(
        st.lists(
            st.lists(st.sampled_from([0, 0, 0, 1, 2]), min_size=n_steps, max_size=n_steps), min_size=n_envs, max_size=n_envs
        )
    )
    window_length = draw(st.integers(1, 12))
    seed = draw(st.integers(0, 2**16))
    return n_envs, buffer_size, n_steps, np.array(ends).T, window_length, seed


@settings(max_examples=150, deadline=None)
@given(histories())
def test_every_window_is_consecutive_within_one_episode_and_behind_the_write_head(history):
    n_envs, buffer_size, n_steps, ends, window_length, seed = history
    buffer = SequenceReplayBuffer(buffer_size * n_envs, OBS_SPACE, ACTION_SPACE, device="cpu", n_envs=n_envs)
    episode = np.zeros(n_envs, dtype=int)
    for step in range(n_steps):
        # observation: (env, global step, episode index of that env)
        obs = np.array([[env, step, episode[env]] for env in range(n_envs)], dtype=np.float32)
        dones = ends[step] > 0
        infos = [{"TimeLimit.truncated": True} if ends[step, env] == 2 else {} for env in range(n_envs)]
        buffer.add(obs, obs + np.array([0, 0.5, 0]), np.zeros((n_envs, 1)), np.zeros(n_envs), dones, infos)
        episode += dones

    np.random.seed(seed)
    windows = buffer.sample_windows(64, window_length)
    newest_step = n_steps - 1
    oldest_step = n_steps - buffer.size()
    for b in range(64):
        mask = windows.mask[b].numpy()
        n_valid = int(mask.sum())
        assert n_valid >= 1 and np.all(mask[:n_valid] == 1) and np.all(mask[n_valid:] == 0)
        obs = windows.observations[b, :n_valid].numpy()
        env, steps, episodes = obs[:, 0], obs[:, 1].astype(int), obs[:, 2]
        assert np.all(env == env[0])  # one env
        assert np.all(np.diff(steps) == 1)  # consecutive
        assert np.all(episodes == episodes[0])  # one episode
        assert oldest_step <= steps[0] and steps[-1] <= newest_step  # stored, not past the write head
        last_end = ends[steps[-1], int(env[0])]
        # cut short only by an episode end or the newest transition
        assert n_valid == window_length or last_end > 0 or steps[-1] == newest_step
        # no episode end inside the window, except at its last step
        assert np.all(ends[steps[:-1], int(env[0])] == 0)
        assert windows.terminated[b].item() == float(last_end == 1)
        assert windows.truncated[b].item() == float(last_end == 2)
        np.testing.assert_array_equal(windows.next_observations[b].numpy(), obs[-1] + np.array([0, 0.5, 0]))
