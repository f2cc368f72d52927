"""
rl_zoo3's enjoy command for this package's algorithms: load a trained agent and run it.

    sb3-ct-enjoy --algo ctddpg --env sb3_ct/Pendulum-v1 -f logs --no-render -n 1000

rl_zoo3 loads off-policy models with ``buffer_size=1`` only for a hard-coded list of names; the
package's algorithms are loaded the same way here, so enjoying a model never allocates its
training replay buffer.
"""

from __future__ import annotations

import sys

from sb3_ct.zoo.registration import ALGORITHMS, register


def small_buffer_loader(algorithm: type) -> type:
    """A subclass of ``algorithm`` whose ``load`` defaults to ``buffer_size=1``."""

    class Loader(algorithm):  # type: ignore[valid-type, misc]
        @classmethod
        def load(cls, path, *args, **kwargs):
            kwargs.setdefault("buffer_size", 1)
            return algorithm.load(path, *args, **kwargs)

    Loader.__name__ = Loader.__qualname__ = algorithm.__name__
    return Loader


def main(argv: list[str] | None = None) -> None:
    """Run rl_zoo3's ``enjoy()`` with the package registered."""
    register()
    import rl_zoo3.enjoy
    from rl_zoo3.utils import ALGOS

    for name, algorithm in ALGORITHMS.items():
        ALGOS[name] = small_buffer_loader(algorithm)
    arguments = list(sys.argv[1:] if argv is None else argv)
    if "--gym-packages" not in arguments:
        arguments += ["--gym-packages", "sb3_ct"]
    sys.argv = ["sb3-ct-enjoy", *arguments]
    rl_zoo3.enjoy.enjoy()


if __name__ == "__main__":
    main()
