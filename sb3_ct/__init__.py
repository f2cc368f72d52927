"""sb3-ct: continuous-time reinforcement learning for Stable-Baselines3."""

import os

import sb3_ct.envs  # noqa: F401  (registers the sb3_ct/... Gymnasium IDs)
from sb3_ct.common.buffers import SequenceReplayBuffer
from sb3_ct.ctddpg import CTDDPG
from sb3_ct.ctspg import CTSPG
from sb3_ct.dau import DAU
from sb3_ct.qlearning import QLearningLQ

with open(os.path.join(os.path.dirname(__file__), "version.txt")) as file_handler:
    __version__ = file_handler.read().strip()

__all__ = ["CTDDPG", "CTSPG", "DAU", "QLearningLQ", "SequenceReplayBuffer", "__version__"]
