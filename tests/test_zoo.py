"""The rl_zoo3 integration: train, enjoy, tuning (also distributed), configs and their errors."""

import os
import subprocess
import sys
from pathlib import Path

import optuna
import pytest
import yaml
from optuna.trial import TrialState

from sb3_ct import CTDDPG, CTSPG, DAU
from sb3_ct.envs import ENV_IDS
from sb3_ct.zoo.hyperparams_opt import convert_ct_params
from sb3_ct.zoo.registration import ZOO_CONFIGS, check_hyperparameters, register
from sb3_ct.zoo.train import with_package_defaults

ENV = "sb3_ct/ModelAgnosticLQ-v0"
FAST = ["-params", "learning_starts:50", "n_envs:1", "batch_size:32", "policy_kwargs:dict(net_arch=[16])", "--eval-freq", "-1"]


def run(module: str, *args: str, cwd: Path, timeout: int = 300) -> subprocess.CompletedProcess:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    return subprocess.run(
        [sys.executable, "-m", module, *args], cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env
    )


def journal(path: Path) -> optuna.storages.JournalStorage:
    return optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(path)))


@pytest.mark.parametrize("algo,algorithm", [("ctddpg", CTDDPG), ("dau", DAU), ("ctspg", CTSPG)])
def test_train_then_enjoy(algo, algorithm, tmp_path):
    result = run("sb3_ct.zoo.train", "--algo", algo, "--env", ENV, "-n", "300", "-f", "logs", *FAST, cwd=tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]
    model_path = tmp_path / "logs" / algo / "sb3_ct-ModelAgnosticLQ-v0_1" / "sb3_ct-ModelAgnosticLQ-v0.zip"
    assert model_path.is_file()
    model = algorithm.load(model_path, buffer_size=1)
    assert model.num_timesteps >= 300
    enjoyed = run("sb3_ct.zoo.enjoy", "--algo", algo, "--env", ENV, "-f", "logs", "--no-render", "-n", "150", cwd=tmp_path)
    assert enjoyed.returncode == 0, enjoyed.stderr[-3000:]
    assert "Episode Reward" in enjoyed.stdout


def test_env_kwargs_reach_the_env(tmp_path):
    args = ["--algo", "ctddpg", "--env", "sb3_ct/Pendulum-v1", "-n", "200", "-f", "logs", *FAST]
    result = run("sb3_ct.zoo.train", *args, "--env-kwargs", "h:0.01", "sigma:1.0", cwd=tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]
    run_dir = tmp_path / "logs" / "ctddpg" / "sb3_ct-Pendulum-v1_1"
    model = CTDDPG.load(run_dir / "sb3_ct-Pendulum-v1.zip", buffer_size=1)
    assert model.dt == pytest.approx(0.01)  # h reached the env, which set its dt
    saved_args = yaml.unsafe_load((run_dir / "sb3_ct-Pendulum-v1" / "args.yml").read_text())
    assert dict(saved_args)["env_kwargs"] == {"h": 0.01, "sigma": 1.0}


def test_two_trial_optimization_and_loading_trial_zero(tmp_path):
    storage = tmp_path / "study.log"
    tune = ["--algo", "ctddpg", "--env", ENV, "-n", "300", "-f", "logs", *FAST[:-2], "-optimize", "--n-trials", "2"]
    tune += ["--sampler", "tpe", "--pruner", "median", "--n-evaluations", "1", "--eval-episodes", "2"]
    tune += ["--storage", str(storage), "--study-name", "ctddpg-lq"]
    result = run("sb3_ct.zoo.train", *tune, cwd=tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]
    study = optuna.load_study(study_name="ctddpg-lq", storage=journal(storage))
    assert len(study.trials) == 2
    learning_rate = study.trials[0].params["learning_rate"]
    # --trial-id 0 loads trial 0 (rl_zoo3 alone skips it)
    train = ["--algo", "ctddpg", "--env", ENV, "-n", "100", "-f", "trained", "--eval-freq", "-1"]
    train += ["--storage", str(storage), "--study-name", "ctddpg-lq", "--trial-id", "0"]
    result = run("sb3_ct.zoo.train", *train, cwd=tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]
    config = tmp_path / "trained" / "ctddpg" / "sb3_ct-ModelAgnosticLQ-v0_1" / "sb3_ct-ModelAgnosticLQ-v0" / "config.yml"
    saved = dict(yaml.unsafe_load(config.read_text()))
    assert saved["learning_rate"] == pytest.approx(learning_rate)
    assert "noise_type" not in saved or saved["noise_type"] is not None


def test_distributed_tuning_on_one_storage(tmp_path):
    storage = tmp_path / "shared.log"
    tune = ["--algo", "dau", "--env", ENV, "-n", "200", "-f", "logs", *FAST[:-2], "-optimize", "--n-trials", "2"]
    tune += ["--n-evaluations", "1", "--eval-episodes", "1", "--storage", str(storage), "--study-name", "shared"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    workers = [
        subprocess.Popen(
            [sys.executable, "-m", "sb3_ct.zoo.train", *tune, "--seed", str(seed)],
            cwd=tmp_path,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for seed in (1, 2)
    ]
    for worker in workers:
        _, stderr = worker.communicate(timeout=400)
        assert worker.returncode == 0, stderr[-3000:]
    study = optuna.load_study(study_name="shared", storage=journal(storage))
    numbers = [trial.number for trial in study.trials]
    assert sorted(numbers) == [0, 1, 2, 3]  # every trial recorded once, none lost
    assert all(trial.state in (TrialState.COMPLETE, TrialState.PRUNED) for trial in study.trials)


def test_yaml_errors_are_clear(tmp_path):
    typo = tmp_path / "typo.yml"
    typo.write_text(yaml.safe_dump({ENV: {"n_timesteps": 100, "policy": "MlpPolicy", "windw_length": 3}}))
    result = run("sb3_ct.zoo.train", "--algo", "ctddpg", "--env", ENV, "-conf", str(typo), "-f", "logs", cwd=tmp_path)
    assert result.returncode != 0
    assert "windw_length" in result.stderr and "did you mean 'window_length'" in result.stderr
    assert not (tmp_path / "logs" / "ctddpg").exists() or not any((tmp_path / "logs" / "ctddpg").iterdir())

    other = tmp_path / "other.yml"
    other.write_text(yaml.safe_dump({"sb3_ct/Pendulum-v1": {"n_timesteps": 100, "policy": "MlpPolicy"}}))
    result = run("sb3_ct.zoo.train", "--algo", "ctddpg", "--env", ENV, "-conf", str(other), "-f", "logs", cwd=tmp_path)
    assert result.returncode != 0
    assert f"has no entry for {ENV}" in result.stderr


def test_every_config_entry_is_valid():
    register()
    from rl_zoo3.utils import ALGOS

    for algo in ("ctddpg", "dau", "ctspg", "ddpg", "sac"):
        entries = yaml.safe_load((ZOO_CONFIGS / f"{algo}.yml").read_text())
        assert "default" in entries
        for env_id in ENV_IDS:
            assert env_id in entries, (algo, env_id)
            check_hyperparameters(algo, entries[env_id], f"{algo}.yml")
            assert entries[env_id]["policy"] in ALGOS[algo].policy_aliases or entries[env_id]["policy"] == "MlpPolicy"


def test_package_defaults_for_the_train_command():
    argv = with_package_defaults(["--algo", "ctddpg", "--env", ENV])
    assert argv[argv.index("--conf-file") + 1] == str(ZOO_CONFIGS / "ctddpg.yml")
    assert "sb3_ct" in argv
    argv = with_package_defaults(["--algo", "sac", "--env", "sb3_ct/Pendulum-v1"])
    assert str(ZOO_CONFIGS / "sac.yml") in argv
    argv = with_package_defaults(["--algo", "sac", "--env", "Pendulum-v1"])  # rl_zoo3's own file
    assert "--conf-file" not in argv
    argv = with_package_defaults(["--algo", "ctddpg", "--env", ENV, "-conf", "mine.yml"])
    assert "--conf-file" not in argv


def test_converter_never_leaks_noise_type():
    converted = convert_ct_params(dict(learning_rate=1e-3, batch_size_pow=6, net_width=32, noise_type=None, noise_std=0.2))
    assert "noise_type" not in converted and "noise_std" not in converted
    assert converted["action_noise"] is None
    assert converted["batch_size"] == 64 and converted["policy_kwargs"] == dict(net_arch=[32, 32])
    converted = convert_ct_params(dict(noise_type="normal", noise_std=0.2, window_low=2, window_span=3))
    assert converted["noise_type"] == "normal" and converted["window_length"] == (2, 5)
