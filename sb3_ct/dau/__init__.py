from sb3_ct.dau.dau import DAU

__all__ = ["DAU"]
