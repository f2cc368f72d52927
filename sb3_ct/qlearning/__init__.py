from sb3_ct.qlearning.qlearning_lq import QLearningLQ

__all__ = ["QLearningLQ"]
