"""The ``sb3_ct/...`` IDs in ``SubprocVecEnv`` workers, with SB3's default start method and with ``spawn``."""

import subprocess
import sys
import textwrap

import numpy as np
import pytest
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

from sb3_ct import CTDDPG, CTSPG, DAU
from sb3_ct.common.evaluation import evaluate_integral_return

ALGORITHMS = [CTDDPG, DAU, CTSPG]

# A user's script: sb3_ct imported inside a function (as in a notebook cell or a `python -c`), so that a worker
# process never imports it through the main module; trains on worker processes and scores on them.
USER_SCRIPT = """
import sys

def main(env_id, start_method):
    import sb3_ct  # noqa: F401
    from sb3_ct import CTDDPG
    from sb3_ct.common.evaluation import evaluate_integral_return
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    kwargs = {} if start_method == "default" else {"start_method": start_method}
    env = make_vec_env(env_id, n_envs=2, seed=0, vec_env_cls=SubprocVecEnv, vec_env_kwargs=kwargs)
    model = CTDDPG("MlpPolicy", env, learning_starts=50, batch_size=32, policy_kwargs=dict(net_arch=[8]), seed=0)
    model.learn(150)
    mean, _ = evaluate_integral_return(model, env, n_eval_episodes=2)
    env.close()
    print("trained", model.num_timesteps, "dt", model.dt, "score", mean)

if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
"""


def run_user_script(tmp_path, env_id: str, start_method: str, top_level_import: bool = False):
    script = USER_SCRIPT if not top_level_import else "import sb3_ct  # noqa: F401\n" + USER_SCRIPT
    path = tmp_path / "user_script.py"
    path.write_text(textwrap.dedent(script))
    return subprocess.run(
        [sys.executable, str(path), env_id, start_method], capture_output=True, text=True, timeout=300, cwd=tmp_path
    )


def test_plain_id_with_the_default_start_method_from_a_fresh_interpreter(tmp_path):
    # forkserver on Linux: the package asks the forkserver to import it, so the workers know the IDs
    result = run_user_script(tmp_path, "sb3_ct/Pendulum-v1", "default")
    assert result.returncode == 0, result.stderr[-3000:]
    assert "trained 150 dt 0.05 score" in result.stdout


def test_spawn_with_the_prefix_or_a_top_level_import(tmp_path):
    # spawn (macOS and Windows' default) imports only the main module in a worker: the IDs are known where the
    # script imports sb3_ct at its top, and the "sb3_ct:" prefix makes Gymnasium import the package anywhere
    prefixed = run_user_script(tmp_path, "sb3_ct:sb3_ct/Pendulum-v1", "spawn")
    assert prefixed.returncode == 0, prefixed.stderr[-3000:]
    assert "trained 150 dt 0.05 score" in prefixed.stdout
    top_level = run_user_script(tmp_path, "sb3_ct/Pendulum-v1", "spawn", top_level_import=True)
    assert top_level.returncode == 0, top_level.stderr[-3000:]
    assert "trained 150 dt 0.05 score" in top_level.stdout


@pytest.mark.parametrize("algorithm", ALGORITHMS)
@pytest.mark.parametrize("task,episode_steps", [("sb3_ct/Pendulum-v1", 200), ("sb3_ct/HalfCheetah-v5", 1000)])
def test_learns_on_subprocess_envs(algorithm, task, episode_steps, tiny_kwargs):
    # SB3's default start method; attribute probes must not raise inside the workers (which would kill them)
    env = make_vec_env(task, n_envs=2, vec_env_cls=SubprocVecEnv)
    try:
        model = algorithm("MlpPolicy", env, **tiny_kwargs)
        model.learn(120)
        assert model.dt == env.get_attr("dt")[0]
        assert model.num_timesteps >= 120
        assert model._episode_steps() == episode_steps
    finally:
        env.close()


def test_integral_return_on_subprocess_envs_equals_in_process(tiny_kwargs):
    model = CTDDPG("MlpPolicy", "sb3_ct/Pendulum-v1", **tiny_kwargs)
    scores = []
    for vec_env_cls in (SubprocVecEnv, DummyVecEnv):
        env = make_vec_env("sb3_ct/Pendulum-v1", n_envs=2, seed=3, vec_env_cls=vec_env_cls, env_kwargs=dict(sigma=1.0))
        try:
            scores.append(evaluate_integral_return(model, env, n_eval_episodes=2, return_episode_returns=True))
        finally:
            env.close()
    in_workers, in_process = ([episode["integral_return"] for episode in episodes] for episodes in scores)
    assert len(in_workers) == 2 and np.allclose(in_workers, in_process)
