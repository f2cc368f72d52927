"""Learning-rate schedules of the continuous-time algorithms."""

from __future__ import annotations

from stable_baselines3.common.type_aliases import Schedule


class StepScaledSchedule:
    """
    A learning-rate schedule multiplied by the step size ``h``, as in the original DAU
    (Tallec, Blier, Ollivier 2019), where learning rates scale with the time discretization.

    :param schedule: the unscaled schedule, a function of the progress remaining (1 to 0)
    :param dt: the step size ``h`` in seconds
    """

    def __init__(self, schedule: Schedule, dt: float):
        self.schedule = schedule
        self.dt = dt

    def __call__(self, progress_remaining: float) -> float:
        return float(self.schedule(progress_remaining)) * self.dt

    def __repr__(self) -> str:
        return f"StepScaledSchedule({self.schedule!r}, dt={self.dt})"
