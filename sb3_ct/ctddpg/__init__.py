from sb3_ct.ctddpg.ctddpg import CTDDPG
from sb3_ct.ctddpg.policies import CTDDPGPolicy, MlpPolicy

__all__ = ["CTDDPG", "CTDDPGPolicy", "MlpPolicy"]
