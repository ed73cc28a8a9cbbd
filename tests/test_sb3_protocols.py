"""The ``ppo`` and ``sac`` protocols: tiny cells end to end, learning curves, seeding, resume after a kill."""

import gymnasium as gym
import numpy as np
import pytest

from mvbench.errors import MvbenchError
from mvbench.evaluation.evaluate import EvalConfig, evaluate
from mvbench.evaluation.policies import policy_class
from mvbench.evaluation.policies.base import EpisodeFeatures
from mvbench.evaluation.policies.sb3 import TRAIN_SEED, PPOPolicy
from mvbench.evaluation.results import read_rows

ENV = "MultiView-FetchReach-v0"
VOLATILE = ("date", "wall_s", "git_sha")

#: one torch thread, as the harness runs (EvalConfig.threads): on this busy 2-core machine two threads
#: made the SAC fit below ~20x slower (191 s against 11 s)
pytestmark = pytest.mark.usefixtures("mvbench_cache", "one_torch_thread")


def tiny(out, protocol, **kw) -> EvalConfig:
    base = dict(encoder="state", env=ENV, protocol=protocol, train_views="front", eval_views="front,front@+30",
                demos=3, episodes=2, budget=300, out=str(out))  # fmt: skip
    return EvalConfig(**{**base, **kw})


@pytest.mark.integration  # a whole online cell (~13 s): out of the 5-minute default lane
@pytest.mark.parametrize("protocol", ["ppo", "sac"])
def test_a_tiny_cell_end_to_end_with_its_learning_curve(tmp_path, protocol):
    rows = evaluate(tiny(tmp_path / "a", protocol), progress=False)
    assert [r["eval_view"] for r in rows] == ["front", "front@+30"]
    for r in rows:
        assert r["protocol"] == protocol and r["budget"] == r["env_steps"] == 300 and r["n"] == 2
        curve = r["learning_curve"]
        assert curve and all(set(c) == {"env_steps", "return", "length", "success"} for c in curve)
        steps = [c["env_steps"] for c in curve]
        assert steps == sorted(steps) and 0 < steps[-1] <= 300
        # an episode ends at success or at the env's horizon (50 steps for FetchReach)
        assert all(c["success"] or c["length"] == 50 for c in curve)
    assert not list((tmp_path / "a" / "policies").glob("*.run"))  # the run's save is gone once stored
    again = evaluate(tiny(tmp_path / "b", protocol), progress=False)
    strip = lambda rs: [{k: v for k, v in r.items() if k not in VOLATILE} for r in rs]  # noqa: E731
    assert strip(again) == strip(rows)  # seeded: the same rows from an empty results dir


def test_online_protocols_take_one_train_view_set(tmp_path):
    with pytest.raises(MvbenchError, match="trains in one env: give one train view set"):
        evaluate(tiny(tmp_path, "ppo", train_views="front,left"), progress=False)
    with pytest.raises(MvbenchError, match="writes its learning curve .* drop --curve 2"):
        evaluate(tiny(tmp_path, "sac", curve=2), progress=False)
    assert not tmp_path.exists() or not any(tmp_path.iterdir())  # refused before any work


class _Killed(Exception):
    pass


def _demos(n=3, t=10):
    rng = np.random.default_rng(0)
    return [EpisodeFeatures(rng.normal(size=(t, 6)).astype(np.float32), rng.normal(size=(t, 4)).astype(np.float32),
                            rng.uniform(-1, 1, (t, 4)).astype(np.float32)) for _ in range(n)]  # fmt: skip


class _Toy(gym.Env):
    """[features (6); proprio (4)] observations, 4-d actions, 20-step episodes, success at random."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (10,), dtype=np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (4,), dtype=np.float32)

    def __init__(self, kill_after=None, seeds=None):
        self.t, self.total, self.kill_after, self.seeds = 0, 0, kill_after, seeds

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        if seed is not None and self.seeds is not None:
            self.seeds.append(seed)
        self.t = 0
        return self.np_random.normal(size=10).astype(np.float32), {"success": False}

    def step(self, action):
        self.t, self.total = self.t + 1, self.total + 1
        if self.kill_after is not None and self.total > self.kill_after:
            raise _Killed
        ok = bool(self.np_random.uniform() < 0.02)
        obs = self.np_random.normal(size=10).astype(np.float32)
        return obs, -float(np.abs(action).sum()), ok, self.t >= 20, {"success": ok}


def test_a_killed_run_resumes_from_its_last_save(tmp_path, monkeypatch):
    monkeypatch.setattr(PPOPolicy, "save_every", 128)
    work = tmp_path / "run"
    pol = PPOPolicy(6, 4, 4)  # 1536 steps: two rollouts of 768; killed in the second
    with pytest.raises(_Killed):
        pol.fit(_demos(), 1536, seed=0, env_fn=lambda: _Toy(kill_after=1000), workdir=work)
    assert (work / "model.zip").exists()
    from stable_baselines3 import PPO

    saved = PPO.load(str(work / "model.zip"), device="cpu").num_timesteps
    assert saved == 768  # saved between the two rollouts, not inside one
    curve = PPOPolicy(6, 4, 4).fit(_demos(), 1536, seed=0, env_fn=_Toy, workdir=work)
    steps = [c["env_steps"] for c in curve]
    assert steps == sorted(steps) and len(steps) == len(set(steps)) and 1536 - 20 <= steps[-1] <= 1536
    assert sum(c["length"] for c in curve) <= 1536  # no env step counted twice
    assert not work.exists()


def test_training_envs_are_seeded_apart_from_demos_and_evaluation():
    seeds = []
    pol = policy_class("ppo")(6, 4, 4, n_envs=2)
    pol.fit(_demos(), 128, seed=1, env_fn=lambda: _Toy(seeds=seeds))
    assert seeds[:2] == [TRAIN_SEED + 1000, TRAIN_SEED + 1001]


def test_the_stored_policy_acts_like_the_trained_one(tmp_path):
    pol = policy_class("sac")(6, 4, 4)
    pol.fit(_demos(), 200, seed=0, env_fn=_Toy)
    again = policy_class("sac")(6, 4, 4, **{k: v for k, v in pol.config().items()})
    again.load_state_dict(pol.state_dict())
    x, p = np.ones((3, 6), np.float32), np.zeros((3, 4), np.float32)
    np.testing.assert_array_equal(pol.act(x, p), again.act(x, p))
    assert pol.act(x, p).shape == (3, 4) and np.abs(pol.act(x, p)).max() <= 1.0


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_kill_9_mid_training_then_rerun_resumes_from_the_save(tmp_path, mvbench_cache):
    """A real SIGKILL of ``mvbench evaluate --protocol ppo`` after its first save (5000 env steps): the re-run
    starts from the save, finishes, and stores one policy and one row per cell."""
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "mvbench.cli", "evaluate", "--encoder", "state", "--env", ENV, "--protocol", "ppo",
           "--demos", "3", "--episodes", "2", "--budget", "7000", "--eval-views", "front", "--out", str(out)]  # fmt: skip
    env = {**os.environ, "MVBENCH_CACHE": str(mvbench_cache)}
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 600
    while time.time() < deadline and not list((out / "policies").glob("*.run/model.zip")):
        assert proc.poll() is None, proc.stderr.read()
        time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    (run,) = list((out / "policies").glob("*.run"))
    from stable_baselines3 import PPO

    assert PPO.load(str(run / "model.zip"), device="cpu").num_timesteps >= 5000
    assert not list((out / "cells").glob("*.json"))
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)  # a hang fails here
    assert done.returncode == 0, done.stderr
    (row,) = read_rows([out])
    assert row["env_steps"] == 7000 and len(list((out / "policies").glob("*.safetensors"))) == 1
    assert not list((out / "policies").glob("*.run"))
    steps = [c["env_steps"] for c in row["learning_curve"]]
    assert steps == sorted(steps) and steps[-1] <= 7000 and any(s > 5000 for s in steps)


@pytest.mark.integration  # a whole evaluate or pretraining run (6-20 s): out of the 5-minute default lane
def test_the_docs_example_runs():
    """docs/rl.md's first example, as written (SB3 on FlattenViews and on FrozenFeatures)."""
    import re
    from pathlib import Path

    text = (Path(__file__).parents[1] / "docs" / "rl.md").read_text()
    code = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    exec(compile(code, "docs/rl.md", "exec"), {})


def test_ppo_bc_starts_from_the_demos_actions():
    """``ppo-bc`` clones the demos before any env step: its initial actions are the expert's, ``ppo``'s are not."""
    demos = _demos(n=4, t=30)
    x = np.concatenate([np.concatenate([d.features for d in demos]), np.concatenate([d.proprio for d in demos])], 1)
    want = np.concatenate([d.actions for d in demos])
    errors = {}
    for name in ("ppo", "ppo-bc"):
        pol = policy_class(name)(6, 4, 4)
        assert pol.config()["bc_steps"] == (1000 if name == "ppo-bc" else 0)
        pol.fit(demos, 0, seed=0, env_fn=_Toy)  # a zero budget: the start alone
        errors[name] = float(np.mean((pol.act(x[:, :6], x[:, 6:]) - want) ** 2))
    assert errors["ppo-bc"] < 0.5 * errors["ppo"], errors
