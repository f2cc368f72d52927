"""
rl_zoo3's enjoy command for this package's algorithms: load a trained agent, run it, and score it in
continuous time.

    sb3-ct-enjoy --algo ctddpg --env sb3_ct/Pendulum-v1 -f logs --no-render -n 1000

Besides rl_zoo3's ``Mean reward`` (the plain sum of reward *rates*, which depends on ``h`` and misses the
terminal payoff), it prints the mean integral return of the finished episodes, discounted with the model's
discount rate and undiscounted (:mod:`sb3_ct.common.integral_return`), for the package's algorithms and for
SB3's alike. Torch runs on one thread unless ``--num-threads`` says otherwise.

rl_zoo3 loads off-policy models with ``buffer_size=1`` only for a hard-coded list of names; the
package's algorithms are loaded the same way here, so enjoying a model never allocates its
training replay buffer.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any

import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecEnv

from sb3_ct.common.evaluation import integral_return_rates
from sb3_ct.common.integral_return import VecIntegralReturn
from sb3_ct.common.timing import env_attribute
from sb3_ct.zoo.experiment_manager import register
from sb3_ct.zoo.registration import ALGORITHMS
from sb3_ct.zoo.train import StoreDict, option_value


def reporting_loader(algorithm: type, on_load: Callable[[Any], None], **defaults: Any) -> type:
    """A subclass of ``algorithm`` whose ``load`` takes ``defaults`` (unless given) and hands the model to ``on_load``."""

    class Loader(algorithm):  # type: ignore[valid-type, misc]
        @classmethod
        def load(cls, path, *args, **kwargs):
            for key, value in defaults.items():
                kwargs.setdefault(key, value)
            model = algorithm.load(path, *args, **kwargs)
            on_load(model)
            return model

    Loader.__name__ = Loader.__qualname__ = algorithm.__name__
    return Loader


class EnjoyScores:
    """The integral returns of the episodes that rl_zoo3's enjoy loop runs, printed at the end."""

    def __init__(self) -> None:
        self.recorder: VecIntegralReturn | None = None

    def recording(self, create_test_env: Callable[..., VecEnv]) -> Callable[..., VecEnv]:
        """``create_test_env`` whose env records integral returns (when it has a step size ``dt``)."""

        def create(*args: Any, **kwargs: Any) -> VecEnv:
            env = create_test_env(*args, **kwargs)
            dt = env_attribute(env, "dt")
            if dt is None:
                return env
            # the discount rate is the model's, known once it is loaded (after the env)
            self.recorder = VecIntegralReturn(env, float(dt), 0.0, keep_episodes=True)
            return self.recorder

        return create

    def model_loaded(self, model: BaseAlgorithm) -> None:
        if self.recorder is not None:
            _, self.recorder.accumulator.discount_rate = integral_return_rates(model, self.recorder)

    def report(self) -> None:
        if self.recorder is None:
            print("The env has no step size dt: no integral return to report.")
            return
        episodes = self.recorder.episodes
        if not episodes:
            print("No episode finished: run more steps (-n) to get an integral return.")
            return
        returns = np.array([episode["integral_return"] for episode in episodes])
        undiscounted = np.array([episode["undiscounted_return"] for episode in episodes])
        print(
            f"Integral return over {len(episodes)} episodes: {returns.mean():.4f} +/- {returns.std():.4f} "
            f"(discount rate {self.recorder.discount_rate:g}/s, h={self.recorder.dt:g} s); "
            f"undiscounted: {undiscounted.mean():.4f} +/- {undiscounted.std():.4f}"
        )


def main(argv: list[str] | None = None) -> None:
    """Run rl_zoo3's ``enjoy()`` with the package registered, and print the integral return."""
    register()
    import rl_zoo3.enjoy
    from rl_zoo3.utils import ALGOS

    arguments = list(sys.argv[1:] if argv is None else argv)
    if "--gym-packages" not in arguments:
        arguments += ["--gym-packages", "sb3_ct"]
    if option_value(arguments, "--num-threads") is None:
        arguments += ["--num-threads", "1"]
    scores = EnjoyScores()
    algo = option_value(arguments, "--algo") or "ppo"
    if algo in ALGOS:
        # the package's algorithms are not in rl_zoo3's list of off-policy names that get buffer_size=1
        defaults = {"buffer_size": 1} if algo in ALGORITHMS else {}
        ALGOS[algo] = reporting_loader(ALGORITHMS.get(algo, ALGOS[algo]), scores.model_loaded, **defaults)
    rl_zoo3.enjoy.StoreDict = StoreDict  # type: ignore[misc]
    original_create_test_env = rl_zoo3.enjoy.create_test_env
    rl_zoo3.enjoy.create_test_env = scores.recording(original_create_test_env)  # type: ignore[assignment]
    sys.argv = ["sb3-ct-enjoy", *arguments]
    try:
        rl_zoo3.enjoy.enjoy()
    finally:
        rl_zoo3.enjoy.create_test_env = original_create_test_env  # type: ignore[assignment]
    scores.report()


if __name__ == "__main__":
    main()
