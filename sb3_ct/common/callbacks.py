"""Callbacks that record what the continuous-time algorithms log."""

from __future__ import annotations

from stable_baselines3.common.callbacks import BaseCallback

from sb3_ct.common.off_policy import ContinuousTimeAlgorithm


class IntegralReturnCallback(BaseCallback):
    """
    Record the integral return of every finished training episode.

    After training, ``self.episodes`` holds one dict per episode with the keys ``episode``,
    ``timesteps`` (env steps when it ended), ``integral_return`` (discounted) and
    ``undiscounted_return``.

    :param verbose: Verbosity level
    """

    def __init__(self, verbose: int = 0):
        super().__init__(verbose)
        self.episodes: list[dict[str, float]] = []
        self._seen = 0

    def _on_training_start(self) -> None:
        if not isinstance(self.model, ContinuousTimeAlgorithm):
            raise TypeError(f"IntegralReturnCallback needs an algorithm of sb3_ct, got {type(self.model).__name__}.")
        self._seen = self.model.n_integral_episodes

    def _collect(self) -> None:
        assert isinstance(self.model, ContinuousTimeAlgorithm)
        new = min(self.model.n_integral_episodes - self._seen, len(self.model.ep_integral_buffer))
        if new > 0:
            for record in list(self.model.ep_integral_buffer)[-new:]:
                self.episodes.append({"episode": len(self.episodes) + 1, **record})
        self._seen = self.model.n_integral_episodes

    def _on_step(self) -> bool:
        # the algorithm records an episode right after this hook, so this sees the previous step's
        self._collect()
        return True

    def _on_training_end(self) -> None:
        self._collect()
