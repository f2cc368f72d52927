"""The rl_zoo3 integration: train, enjoy, tuning (also distributed), configs and their errors."""

import math
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import optuna
import pytest
import yaml
from optuna.trial import TrialState
from sweep_workers import run_tuning_workers
from torch import nn

from sb3_ct import CTDDPG, CTSPG, DAU
from sb3_ct.common.noise import GaussianActionNoise, WhiteActionNoise
from sb3_ct.envs import ENV_IDS
from sb3_ct.zoo.experiment_manager import keep_entry_policy_kwargs, register, replace_entry_noise
from sb3_ct.zoo.hyperparams_opt import convert_ct_params
from sb3_ct.zoo.registration import (
    ZOO_CONFIGS,
    budget_in_steps,
    check_hyperparameters,
    parse_policy_kwargs,
    per_step_gamma,
)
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
    assert "Integral return over 1 episodes" in enjoyed.stdout  # the continuous-time score, beside rl_zoo3's


def test_env_kwargs_reach_the_env(tmp_path):
    args = ["--algo", "ctddpg", "--env", "sb3_ct/Pendulum-v1", "-n", "200", "-f", "logs", *FAST]
    result = run("sb3_ct.zoo.train", *args, "--env-kwargs", "h:0.01", "sigma:1.0", cwd=tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]
    run_dir = tmp_path / "logs" / "ctddpg" / "sb3_ct-Pendulum-v1_1"
    model = CTDDPG.load(run_dir / "sb3_ct-Pendulum-v1.zip", buffer_size=1)
    assert model.dt == pytest.approx(0.01)  # h reached the env, which set its dt
    saved_args = yaml.unsafe_load((run_dir / "sb3_ct-Pendulum-v1" / "args.yml").read_text())
    assert dict(saved_args)["env_kwargs"] == {"h": 0.01, "sigma": 1.0}


def test_env_kwargs_merge_with_the_entrys(tmp_path):
    # CT-DDPG's sb3_ct/LQ-v0 entry observes time as the remaining fraction (env_kwargs: time_features); a problem's
    # coefficients from --env-kwargs keep it (rl_zoo3 alone would replace the entry's env_kwargs), and the eval env
    # is built with the same kwargs (else its observations would not fit the policy)
    args = ["--algo", "ctddpg", "--env", "sb3_ct/LQ-v0", "-n", "200", "-f", "logs", *FAST[:-2]]
    args += ["--eval-freq", "100", "--eval-episodes", "1", "--env-kwargs", "h:0.1", "G:2.0"]
    result = run("sb3_ct.zoo.train", *args, cwd=tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]
    run_dir = tmp_path / "logs" / "ctddpg" / "sb3_ct-LQ-v0_1"
    model = CTDDPG.load(run_dir / "sb3_ct-LQ-v0.zip", buffer_size=1)
    assert model.observation_space.shape == (2,)  # (x, 1 - t/T)
    config = dict(yaml.unsafe_load((run_dir / "sb3_ct-LQ-v0" / "config.yml").read_text()))
    assert config["env_kwargs"] == {"time_features": "fraction", "h": 0.1, "G": 2.0}
    # --env-kwargs win key by key
    result = run("sb3_ct.zoo.train", *args, "time_features:'sinusoid+fraction'", cwd=tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]
    model = CTDDPG.load(tmp_path / "logs" / "ctddpg" / "sb3_ct-LQ-v0_2" / "sb3_ct-LQ-v0.zip", buffer_size=1)
    assert model.observation_space.shape == (4,)


def test_budget_in_physical_seconds(tmp_path):
    # n_seconds: 30 s of experience is 300 env steps at h = 0.1 and 600 at h = 0.05; train_time keeps the updates
    # per second of experience
    entry = {"n_seconds": 30, "policy": "MlpPolicy", "n_envs": 1, "train_time": 0.1, "learning_starts": 50}
    entry.update(batch_size=32, policy_kwargs="dict(net_arch=[16])")
    config = tmp_path / "seconds.yml"
    config.write_text(yaml.safe_dump({ENV: entry}))
    name = ENV.replace("/", "-")
    for run_id, h in enumerate((0.1, 0.05), start=1):
        args = ["--algo", "ctddpg", "--env", ENV, "-conf", str(config), "-f", "logs", "--eval-freq", "-1"]
        result = run("sb3_ct.zoo.train", *args, "--env-kwargs", f"h:{h}", cwd=tmp_path)
        assert result.returncode == 0, result.stderr[-3000:]
        assert f"n_seconds=30: training for {round(30 / h)} env steps of h={h} s" in result.stdout
        model = CTDDPG.load(tmp_path / "logs" / "ctddpg" / f"{name}_{run_id}" / f"{name}.zip")
        assert model.num_timesteps == round(30 / h)
        assert model.train_freq.frequency == round(0.1 / h)
    # -n (env steps) still wins, as in rl_zoo3
    result = run("sb3_ct.zoo.train", *args, "--env-kwargs", "h:0.1", "-n", "120", cwd=tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]
    assert CTDDPG.load(tmp_path / "logs" / "ctddpg" / f"{name}_3" / f"{name}.zip").num_timesteps == 120
    # -params n_seconds:... replaces an entry's budget in env steps
    seconds_args = ["--algo", "ctddpg", "--env", ENV, *FAST[:-2], "n_seconds:5", "--eval-freq", "-1", "-f", "logs"]
    result = run("sb3_ct.zoo.train", *seconds_args, cwd=tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]
    h = gym.make(ENV).unwrapped.dt
    assert CTDDPG.load(tmp_path / "logs" / "ctddpg" / f"{name}_4" / f"{name}.zip").num_timesteps == round(5 / h)
    with pytest.raises(ValueError, match=r"both n_timesteps .* and n_seconds"):
        budget_in_steps({"n_seconds": 30, "n_timesteps": 100}, 0.1, "seconds.yml")
    with pytest.raises(ValueError, match="must be > 0"):
        budget_in_steps({"n_seconds": 0}, 0.1, "seconds.yml")
    assert budget_in_steps({"n_timesteps": 100}, 0.1, "seconds.yml") == {"n_timesteps": 100}


def test_two_trial_optimization_and_loading_trial_zero(tmp_path):
    storage = tmp_path / "study.log"
    tune = ["--algo", "ctddpg", "--env", ENV, "-n", "300", "-f", "logs", *FAST[:-2], "critic_warmup_steps:100"]
    tune += ["-optimize", "--n-trials", "2", "--sampler", "tpe", "--pruner", "median", "--n-evaluations", "1"]
    tune += ["--eval-episodes", "2"]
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
    # the trial's network width over the entry's SiLU, not in place of it
    width = study.trials[0].params["net_width"]
    assert parse_policy_kwargs(saved["policy_kwargs"]) == dict(net_arch=[width, width], activation_fn=nn.SiLU)


def test_sampled_policy_kwargs_add_to_the_entrys():
    entry = {"policy_kwargs": "dict(net_arch=[32, 32], activation_fn=nn.SiLU)"}
    merged = keep_entry_policy_kwargs(entry, {"policy_kwargs": dict(net_arch=[64, 64]), "batch_size": 64})
    assert isinstance(merged["policy_kwargs"], str) and merged["batch_size"] == 64
    assert parse_policy_kwargs(merged["policy_kwargs"]) == dict(net_arch=[64, 64], activation_fn=nn.SiLU)
    evaluated = keep_entry_policy_kwargs({"policy_kwargs": dict(activation_fn=nn.SiLU)}, {"policy_kwargs": dict(net_arch=[8])})
    assert evaluated["policy_kwargs"] == dict(activation_fn=nn.SiLU, net_arch=[8])
    assert keep_entry_policy_kwargs({}, {"policy_kwargs": dict(net_arch=[8])}) == {"policy_kwargs": dict(net_arch=[8])}


def test_distributed_tuning_on_one_storage(tmp_path):
    storage = tmp_path / "shared.log"
    run_tuning_workers(str(storage), tmp_path)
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

    for algo in ("ctddpg", "dau", "ctspg", "ddpg", "sac", "td3"):
        entries = yaml.safe_load((ZOO_CONFIGS / f"{algo}.yml").read_text())
        assert "default" in entries
        for env_id in ENV_IDS:
            assert env_id in entries, (algo, env_id)
            check_hyperparameters(algo, entries[env_id], f"{algo}.yml")
            assert entries[env_id]["policy"] in ALGOS[algo].policy_aliases or entries[env_id]["policy"] == "MlpPolicy"
            # every entry's policy_kwargs reads as rl_zoo3 reads it (nn in scope), in sweeps and benchmarks too
            assert isinstance(parse_policy_kwargs(entries[env_id].get("policy_kwargs", "dict()")), dict)
    lq_entry = yaml.safe_load((ZOO_CONFIGS / "ctddpg.yml").read_text())["sb3_ct/LQ-v0"]
    assert parse_policy_kwargs(lq_entry["policy_kwargs"]) == dict(net_arch=[32, 32], activation_fn=nn.SiLU)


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
    assert converted["window_time"] is None  # an entry's window in seconds would override the sampled one
    converted = convert_ct_params(dict(train_freq=4))
    assert converted["train_freq"] == converted["gradient_steps"] == 4
    assert converted["train_time"] is None  # as would an entry's update interval in seconds


def learning_rate_of(model) -> float:
    rate = model.learning_rate
    return float(rate(1.0) if callable(rate) else rate)


def test_tuning_model_aware_lq_scores_integral_returns_and_retrains_each_trial_exactly(tmp_path):
    storage = tmp_path / "study.log"
    tune = ["--algo", "ctddpg", "--env", "sb3_ct/ModelAwareLQ-v0", "-n", "6000", "-f", "logs", "--seed", "0"]
    tune += ["-optimize", "--n-trials", "2", "--sampler", "random", "--pruner", "none", "--eval-episodes", "5"]
    tune += ["--storage", str(storage), "--study-name", "lq", "--no-optim-plots"]
    tune += ["-params", "learning_starts:400", "critic_warmup_steps:50"]
    result = run("sb3_ct.zoo.train", *tune, cwd=tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]  # LinearQuadraticPolicy has no width to sample
    study = optuna.load_study(study_name="lq", storage=journal(storage))
    values = [trial.value for trial in study.trials]
    # all reward is the terminal payoff: SB3's score was 0.0 for every trial
    assert len(values) == 2 and all(math.isfinite(v) and v < 0 for v in values) and values[0] != values[1], values
    noise_types = [trial.params["noise_type"] for trial in study.trials]
    assert None in noise_types and any(noise_types), noise_types  # seed 0 draws one trial without noise

    for trial in study.trials:
        train = ["--algo", "ctddpg", "--env", "sb3_ct/ModelAwareLQ-v0", "-n", "50", "-f", f"trial{trial.number}"]
        train += ["--storage", str(storage), "--study-name", "lq", "--trial-id", str(trial.number), "--eval-freq", "-1"]
        result = run("sb3_ct.zoo.train", *train, cwd=tmp_path)
        assert result.returncode == 0, result.stderr[-3000:]
        assert f"Retraining with trial {trial.number} of study 'lq'" in result.stdout
        assert f"--trial-id {study.best_trial.number}" in result.stdout  # how to pick the best trial
        model = CTDDPG.load(
            tmp_path / f"trial{trial.number}" / "ctddpg" / "sb3_ct-ModelAwareLQ-v0_1" / "sb3_ct-ModelAwareLQ-v0.zip",
            buffer_size=1,
        )
        expected = convert_ct_params(trial.params)
        assert learning_rate_of(model) == pytest.approx(expected["learning_rate"])
        assert (model.batch_size, model.gradient_steps, model.train_freq.frequency) == (
            expected["batch_size"],
            expected["gradient_steps"],
            expected["train_freq"],
        )
        assert model.tau == pytest.approx(expected["tau"])
        assert model.terminal_weight == pytest.approx(expected["terminal_weight"])
        assert tuple(model.window_length) == expected["window_length"]
        if trial.params["noise_type"] is None:
            assert model.action_noise is None  # not the entry's NormalActionNoise(0.1)
        else:
            noise = model.action_noise.noises[0]
            kinds = {"normal": "NormalActionNoise", "ornstein-uhlenbeck": "OrnsteinUhlenbeckActionNoise"}
            assert type(noise).__name__ == kinds[trial.params["noise_type"]]
            assert noise._sigma == pytest.approx([trial.params["noise_std"]])

    base = ["--algo", "ctddpg", "--env", "sb3_ct/ModelAwareLQ-v0", "-n", "50", "-f", "bad", "--storage", str(storage)]
    result = run("sb3_ct.zoo.train", *base, "--study-name", "lq", "--trial-id", "99", cwd=tmp_path)
    assert result.returncode != 0 and "has no trial 99: its trials are numbered 0 to 1" in result.stderr
    result = run("sb3_ct.zoo.train", *base, "--study-name", "lqq", "--trial-id", "0", cwd=tmp_path)
    assert result.returncode != 0 and "No study 'lqq'" in result.stderr and "'lq'" in result.stderr
    result = run("sb3_ct.zoo.train", *base, "--study-name", "lq", cwd=tmp_path)
    assert result.returncode == 0 and "without --trial-id: training with the hyperparameters of" in result.stdout


@pytest.mark.parametrize("algo", ["ctddpg", "ddpg"])
def test_eval_freq_scores_integral_return_for_package_and_sb3_algorithms(algo, tmp_path):
    args = ["--algo", algo, "--env", "sb3_ct/Pendulum-v1", "-n", "800", "-f", "logs", "--eval-freq", "400"]
    args += ["--eval-episodes", "2", "-params", "learning_starts:200", "n_envs:2", "-tb", "tb"]
    result = run("sb3_ct.zoo.train", *args, cwd=tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]
    run_dir = tmp_path / "logs" / algo / "sb3_ct-Pendulum-v1_1"
    evaluations = np.load(run_dir / "evaluations.npz")
    assert list(evaluations["timesteps"]) == [400, 800]
    # integral returns (tens), not sums of reward rates (about -1000 an episode at h = 0.05)
    assert (-30 < evaluations["results"]).all() and (evaluations["results"] < 0).all()
    assert (evaluations["plain_results"] < -100).all()
    assert (run_dir / "best_model.zip").is_file()
    assert "eval/mean_integral_return" in result.stdout or "mean_integral_return" in result.stdout
    assert list((tmp_path / "tb").rglob("events.out.tfevents.*"))  # the tb extra is installed with the tests


def test_gamma_of_sb3_algorithms_follows_the_step_size(tmp_path):
    args = ["--algo", "ddpg", "--env", "sb3_ct/Pendulum-v1", "-n", "100", "-f", "logs", *FAST, "--env-kwargs", "h:0.01"]
    result = run("sb3_ct.zoo.train", *args, cwd=tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]
    config = tmp_path / "logs" / "ddpg" / "sb3_ct-Pendulum-v1_1" / "sb3_ct-Pendulum-v1" / "config.yml"
    gamma = dict(yaml.unsafe_load(config.read_text()))["gamma"]
    assert gamma == pytest.approx(0.96079 ** (0.01 / 0.05))  # the entry's gamma is per step at h = 0.05
    assert f"gamma={gamma:.6g} per step" in result.stdout
    assert per_step_gamma("sb3_ct/Hopper-v5", 0.99362, 0.008) == pytest.approx(0.99362)
    explicit = ["--algo", "ddpg", "--env", "sb3_ct/Pendulum-v1", "-n", "100", "-f", "mine", *FAST[:-2], "gamma:0.9"]
    explicit += ["--eval-freq", "-1", "--env-kwargs", "h:0.01"]
    result = run("sb3_ct.zoo.train", *explicit, cwd=tmp_path)  # an explicit gamma stays
    config = tmp_path / "mine" / "ddpg" / "sb3_ct-Pendulum-v1_1" / "sb3_ct-Pendulum-v1" / "config.yml"
    assert result.returncode == 0 and dict(yaml.unsafe_load(config.read_text()))["gamma"] == 0.9


def test_cli_errors_say_what_to_use_instead(tmp_path):
    result = run("sb3_ct.zoo.train", "--algo", "ctddpg", "--env", "CartPole-v1", "-n", "100", "-f", "logs", cwd=tmp_path)
    assert result.returncode != 0 and "needs a continuous (Box) action space" in result.stderr
    assert "Action noise can only be used" not in result.stderr
    with_gamma = tmp_path / "gamma.yml"
    with_gamma.write_text(yaml.safe_dump({ENV: {"n_timesteps": 100, "policy": "MlpPolicy", "gamma": 0.99}}))
    result = run("sb3_ct.zoo.train", "--algo", "ctddpg", "--env", ENV, "-conf", str(with_gamma), cwd=tmp_path)
    assert result.returncode != 0 and "takes no gamma" in result.stderr and "discount_rate=" in result.stderr
    args = ["--algo", "ctddpg", "--env", "sb3_ct/HalfCheetah-v5", "-n", "100", "-f", "logs", "--env-kwargs", "sigm:1.0"]
    result = run("sb3_ct.zoo.train", *args, cwd=tmp_path)
    assert result.returncode != 0 and "'sigm' (did you mean 'sigma'?)" in result.stderr
    assert "forward_reward_weight" in result.stderr  # the task's own keywords are listed


def test_command_line_noise_replaces_the_entrys_noise(tmp_path):
    # the entry asks for noise_type normal / noise_std 0.1; the command line's white noise replaces it
    white = [*FAST[:-2], "noise_type:white", "noise_std:0.02", "--eval-freq", "-1"]
    args = ["--algo", "ctddpg", "--env", ENV, "-n", "60", "-f", "logs", "--env-kwargs", "h:0.001", *white]
    result = run("sb3_ct.zoo.train", *args, cwd=tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]
    run_dir = tmp_path / "logs" / "ctddpg" / "sb3_ct-ModelAgnosticLQ-v0_1"
    model = CTDDPG.load(run_dir / "sb3_ct-ModelAgnosticLQ-v0.zip")
    # the white noise's std at h = 1e-3, not the entry's 0.1
    assert isinstance(model.action_noise, WhiteActionNoise)
    np.testing.assert_allclose(model.action_noise._sigma, 0.02 / math.sqrt(0.001), rtol=1e-6)
    saved = dict(yaml.unsafe_load((run_dir / "sb3_ct-ModelAgnosticLQ-v0" / "config.yml").read_text()))
    assert saved["noise_type"] == "white" and saved["noise_std"] == 0.02
    # no noise on the white-noise entry of sb3_ct/LQ-v0: its centring goes with the noise
    lq = ["--algo", "ctddpg", "--env", "sb3_ct/LQ-v0", "-n", "60", "-f", "lq", *FAST[:-2], "action_noise:None"]
    result = run("sb3_ct.zoo.train", *lq, "--eval-freq", "-1", cwd=tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "noise_type='white', noise_std=0.02, centred_test_function=True" in result.stdout
    model = CTDDPG.load(tmp_path / "lq" / "ctddpg" / "sb3_ct-LQ-v0_1" / "sb3_ct-LQ-v0.zip")
    assert model.action_noise is None and not model.centred_test_function
    # both on the command line, or both in an entry: an error that says what to do
    both = [*FAST[:-2], "action_noise:None", "noise_type:'normal'", "--eval-freq", "-1"]
    result = run("sb3_ct.zoo.train", "--algo", "ctddpg", "--env", ENV, "-n", "60", *both, cwd=tmp_path)
    assert result.returncode != 0 and "are both set on the command line" in result.stderr
    assert "noise_type:None" in result.stderr
    config = tmp_path / "both.yml"
    entry = {"n_timesteps": 60, "policy": "MlpPolicy", "action_noise": None, "noise_type": "normal", "noise_std": 0.1}
    config.write_text(yaml.safe_dump({ENV: entry}))
    result = run("sb3_ct.zoo.train", "--algo", "ctddpg", "--env", ENV, "-conf", str(config), cwd=tmp_path)
    assert result.returncode != 0 and f"are both set in the entry of {config}" in result.stderr


def test_a_replacing_noise_takes_the_entrys_noise_settings_with_it():
    centring = {"centred_test_function": True}
    white_entry = {"noise_type": "white", "noise_std": 0.02, **centring, "tau": 0.005}
    # a trial's Gaussian noise: the centring works with any Gaussian
    hyperparams = dict(white_entry)
    gaussian = GaussianActionNoise(0.1)
    assert replace_entry_noise(hyperparams, gaussian) == {"noise_type": "white", "noise_std": 0.02}
    assert hyperparams == {"action_noise": gaussian, **centring, "tau": 0.005}
    # no noise: nothing to centre on either
    hyperparams = dict(white_entry)
    assert replace_entry_noise(hyperparams, None) == {"noise_type": "white", "noise_std": 0.02, **centring}
    assert hyperparams == {"action_noise": None, "tau": 0.005}
    # keys given with the new noise stay
    hyperparams = dict(white_entry)
    assert replace_entry_noise(hyperparams, None, keep=("centred_test_function",)) == {
        "noise_type": "white",
        "noise_std": 0.02,
    }


def test_string_env_kwargs_as_bare_words(tmp_path):
    # rl_zoo3 alone evaluates every value as Python: noise_scaling:brownian died with NameError: name 'brownian'
    args = ["--algo", "ctddpg", "--env", "sb3_ct/Pendulum-v1", "-n", "100", "-f", "logs", *FAST]
    result = run("sb3_ct.zoo.train", *args, "--env-kwargs", "noise_scaling:brownian", "sigma:1.0", cwd=tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]
    run_dir = tmp_path / "logs" / "ctddpg" / "sb3_ct-Pendulum-v1_1"
    saved_args = dict(yaml.unsafe_load((run_dir / "sb3_ct-Pendulum-v1" / "args.yml").read_text()))
    assert saved_args["env_kwargs"] == {"noise_scaling": "brownian", "sigma": 1.0}
    # a value that is neither a Python value nor a bare word: one line that shows the quoting, no traceback
    result = run("sb3_ct.zoo.train", *args, "--env-kwargs", "noise_scaling:brown ian", cwd=tmp_path)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "quote a string, e.g. noise_scaling:\"'brown ian'\"" in result.stderr.strip().splitlines()[-1]


def test_the_discount_follows_the_envs_beta(tmp_path):
    # CT-DDPG's LQ entries take the env's beta (they hard-coded discount_rate: 0.0, whatever --env-kwargs beta said)
    args = ["--algo", "ctddpg", "--env", "sb3_ct/LQ-v0", "-n", "100", "-f", "logs", *FAST, "--env-kwargs", "beta:0.5"]
    result = run("sb3_ct.zoo.train", *args, cwd=tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]
    model = CTDDPG.load(tmp_path / "logs" / "ctddpg" / "sb3_ct-LQ-v0_1" / "sb3_ct-LQ-v0.zip", buffer_size=1)
    assert model.discount_rate == 0.5
    # SB3's per-step gamma is the env's rate at the env's h (the entries' gamma 1.0 was beta = 0 at any beta)
    args = ["--algo", "ddpg", "--env", "sb3_ct/LQ-v0", "-n", "100", "-f", "logs", *FAST, "--env-kwargs", "beta:0.5", "h:0.1"]
    result = run("sb3_ct.zoo.train", *args, cwd=tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]
    config = tmp_path / "logs" / "ddpg" / "sb3_ct-LQ-v0_1" / "sb3_ct-LQ-v0" / "config.yml"
    assert dict(yaml.unsafe_load(config.read_text()))["gamma"] == pytest.approx(math.exp(-0.5 * 0.1))
    assert "the env's discount rate 0.5 per second at h=0.1" in result.stdout


def test_a_trial_whose_actor_never_moved_is_pruned(tmp_path):
    # 300 timesteps are 250 gradient steps, fewer than the 500 of the critic warm-up: the score would be the initial
    # policy's for every trial, whatever it sampled
    storage = tmp_path / "study.log"
    tune = ["--algo", "ctddpg", "--env", ENV, "-n", "300", "-f", "logs", *FAST[:-2], "-optimize", "--n-trials", "2"]
    tune += ["--sampler", "random", "--pruner", "none", "--n-evaluations", "1", "--eval-episodes", "2"]
    tune += ["--storage", str(storage), "--study-name", "short", "--no-optim-plots"]
    result = run("sb3_ct.zoo.train", *tune, cwd=tmp_path)
    assert result.returncode == 1 and "Traceback" not in result.stderr  # rl_zoo3 alone: "No trials are completed yet"
    assert "all were pruned (2 of this run's because their actor never took a step)" in result.stderr
    study = optuna.load_study(study_name="short", storage=journal(storage))
    assert [trial.state for trial in study.trials] == [optuna.trial.TrialState.PRUNED] * 2
    assert all("never took a step" in trial.user_attrs["pruned_because"] for trial in study.trials)
    assert "learn() ended before its actor's first update" in result.stdout


def test_the_mujoco_entry_trains_at_a_small_step_with_noise(tmp_path):
    # the loop end to end on the robotic entry's recipe in seconds (no learning threshold): at h = 0.01 its windows
    # of 0.02-0.1 s are 2-10 steps, an update every 0.05 s is every 5 steps, the white noise's std is 0.22
    args = ["--algo", "ctddpg", "--env", "sb3_ct/HalfCheetah-v5", "-n", "4000", "-f", "logs", "--eval-freq", "-1"]
    env_kwargs = ["--env-kwargs", "h:0.01", "sigma:1.0", "noise_scaling:brownian"]
    params = ["-params", "learning_starts:1000", "critic_warmup_steps:20"]  # the actor steps within the run
    result = run("sb3_ct.zoo.train", *args, *env_kwargs, *params, cwd=tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]
    model = CTDDPG.load(tmp_path / "logs" / "ctddpg" / "sb3_ct-HalfCheetah-v5_1" / "sb3_ct-HalfCheetah-v5.zip")
    assert model.dt == 0.01 and model._window_range == (2, 10) and model.train_freq.frequency == 5
    assert model.buffer_size == 2_000_000 and model.actor_updates > 0  # 20,000 s of experience at h = 0.01
    noise = model.action_noise.base_noise  # vectorized over the 8 envs
    assert isinstance(noise, WhiteActionNoise) and np.allclose(noise._sigma, 0.22)
