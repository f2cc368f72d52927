"""
rl_zoo3's train command with this package's algorithms, envs and hyperparameters.

    sb3-ct-train --algo ctddpg --env sb3_ct/Pendulum-v1 -n 20000 -P
    python -m sb3_ct.zoo.train --algo ctddpg --env sb3_ct/HalfCheetah-v5 --env-kwargs h:0.01 sigma:1.0
    python -m sb3_ct.zoo.train --algo ctddpg --env sb3_ct/Pendulum-v1 -optimize --n-trials 20 \\
        --sampler tpe --pruner median --storage logs/ctddpg.log --study-name ctddpg-pendulum

Every rl_zoo3 flag works as in ``python -m rl_zoo3.train``. ``--conf-file`` defaults to the
package's ``zoo_configs/<algo>.yml`` for ``ctddpg``, ``dau`` and ``ctspg``, and for SB3's algorithms
(``ddpg``, ``sac``, ...) when that file has an entry for the env; ``--gym-packages`` always
includes ``sb3_ct``; torch runs on one thread unless ``--num-threads`` says otherwise. The experiment manager
is :class:`sb3_ct.zoo.experiment_manager.ContinuousTimeExperimentManager`: evaluation (``--eval-freq``,
``best_model.zip``) and tuning score the integral return, ``--trial-id N`` retrains trial N exactly, and the
``gamma`` of SB3's algorithms follows ``--env-kwargs h:...``.
"""

from __future__ import annotations

import re
import sys

import rl_zoo3.utils
import yaml

from sb3_ct.zoo.registration import ALGORITHMS, default_config

CONF_FLAGS = ("-conf", "--conf-file")
# a value of --env-kwargs / --hyperparams read as a string where Python cannot read it: brownian, per_step, my.xml
BARE_WORD = re.compile(r"[A-Za-z_][\w.\-/]*")


def option_value(argv: list[str], *names: str) -> str | None:
    """The value of the first of ``names`` in ``argv`` (``--name value`` or ``--name=value``)."""
    for index, argument in enumerate(argv):
        for name in names:
            if argument == name and index + 1 < len(argv):
                return argv[index + 1]
            if argument.startswith(name + "="):
                return argument.split("=", 1)[1]
    return None


def with_package_defaults(argv: list[str]) -> list[str]:
    """``argv`` plus ``--conf-file`` (the package's YAML, where it applies) and ``--gym-packages sb3_ct``."""
    argv = list(argv)
    algo = option_value(argv, "--algo") or "ppo"
    env_id = option_value(argv, "--env")
    if option_value(argv, *CONF_FLAGS) is None:
        path = default_config(algo)
        if algo in ALGORITHMS:
            argv += ["--conf-file", str(path)]
        elif path.is_file() and env_id is not None:
            with open(path) as file:
                if env_id in (yaml.safe_load(file) or {}):
                    argv += ["--conf-file", str(path)]
    packages = option_value(argv, "--gym-packages", "--gym-package")
    if packages is None:
        argv += ["--gym-packages", "sb3_ct"]
    if option_value(argv, "--num-threads") is None:
        # torch's default threading is much slower for these small networks on a shared machine
        argv += ["--num-threads", "1"]
    return argv


class StoreDict(rl_zoo3.utils.StoreDict):
    """
    rl_zoo3's ``key:value`` arguments (``--env-kwargs``, ``--hyperparams``), where a bare word is a string:
    ``noise_scaling:brownian`` reads as rl_zoo3's ``noise_scaling:"'brownian'"``. A value that is neither a Python
    expression nor a bare word stops the command with one line that shows how to quote it.
    """

    def __call__(self, parser, namespace, values, option_string=None):  # type: ignore[no-untyped-def]
        arguments = {}
        for argument in values:
            key, _, value = argument.partition(":")
            try:
                arguments[key] = eval(value, vars(rl_zoo3.utils))  # rl_zoo3's reading of the value
            except (NameError, SyntaxError) as error:
                if BARE_WORD.fullmatch(value):
                    arguments[key] = value
                else:
                    parser.error(
                        f"{option_string} {argument}: {value!r} is not a Python value ({error}); quote a string, "
                        f"e.g. {key}:\"'{value}'\""
                    )
        setattr(namespace, self.dest, arguments)


def pop_option(argv: list[str], name: str) -> str | None:
    """Remove ``--name value`` (or ``--name=value``) from ``argv`` and return the value (the last one given)."""
    value = None
    while (found := option_value(argv, name)) is not None:
        value = found
        index = next(i for i, argument in enumerate(argv) if argument == name or argument.startswith(name + "="))
        del argv[index : index + (1 if "=" in argv[index] else 2)]
    return value


# Options of this command that rl_zoo3's parser does not know: (flag, attribute of the experiment manager)
OWN_OPTIONS = (("--heartbeat-interval", "heartbeat_interval"), ("--grace-period", "grace_period"))


def main(argv: list[str] | None = None) -> None:
    """
    Run rl_zoo3's ``train()`` with the package registered. Besides rl_zoo3's flags it takes
    ``--heartbeat-interval S`` and ``--grace-period S`` (tuning on a database storage: a trial whose worker
    has sent no heartbeat for ``S`` seconds is failed; defaults 60 and 180).
    """
    import rl_zoo3.train

    from sb3_ct.zoo.experiment_manager import ContinuousTimeExperimentManager, register

    register()
    rl_zoo3.train.StoreDict = StoreDict  # type: ignore[misc]

    arguments = list(sys.argv[1:] if argv is None else argv)
    for flag, attribute in OWN_OPTIONS:
        value = pop_option(arguments, flag)
        if value is not None:
            setattr(ContinuousTimeExperimentManager, attribute, int(value))
    arguments = with_package_defaults(arguments)
    sys.argv = ["sb3-ct-train", *arguments]
    rl_zoo3.train.train()


if __name__ == "__main__":
    main()
