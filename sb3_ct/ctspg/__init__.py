from sb3_ct.ctspg.ctspg import CTSPG
from sb3_ct.ctspg.policies import CTSPGPolicy, MlpPolicy

__all__ = ["CTSPG", "CTSPGPolicy", "MlpPolicy"]
