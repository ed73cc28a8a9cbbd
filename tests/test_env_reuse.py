"""An env reused for another episode, with other jitter, gives the episode a fresh env gives: so the closed loop keeps
its envs across a config's cells (mvbench/evaluation/env_pool.py) and makes each only once."""

import gymnasium as gym
import numpy as np
import pytest

from mvbench.envs.registry import TASKS
from mvbench.errors import MvbenchError
from mvbench.evaluation.evaluate import EvalConfig, evaluate

pytestmark = pytest.mark.usefixtures("mvbench_cache")

# an env of three backends in the default lane (a robosuite env takes seconds to make), every one in integration
ONE_PER_BACKEND = ["MultiView-Reach-v0", "MultiView-FetchReach-v0", "MultiView-SocialNav-v0"]  # robosuite: integration
VOLATILE = ("date", "wall_s", "git_sha")


def _episode(env, seed: int, steps: int) -> list:
    """Every image, state, reward and camera matrix of ``steps`` steps of seeded random actions from ``seed``."""
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    frames = [(obs, 0.0, info["cameras"])]
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(rng.uniform(-1, 1, env.action_space.shape))
        frames.append((obs, reward, info["cameras"]))
        if terminated or truncated:
            break
    return frames


def _same(a: list, b: list) -> bool:
    def flat(x):
        if isinstance(x, dict):
            return [v for k in sorted(x) for v in flat(x[k])]
        if isinstance(x, list | tuple):
            return [v for item in x for v in flat(item)]
        return [np.asarray(x)]

    return len(a) == len(b) and all(
        len(flat(x)) == len(flat(y)) and all(np.array_equal(u, v) for u, v in zip(flat(x), flat(y), strict=True))
        for x, y in zip(a, b, strict=True)
    )


def _check_reuse(env_id: str, steps: int) -> None:
    views = list(TASKS[env_id].views)[:2]
    reused = gym.make(env_id, views=views, jitter="large", render_threads=1)
    fresh = gym.make(env_id, views=views, jitter="small", render_threads=1)
    try:
        _episode(reused, 11, steps)  # an earlier episode under other jitter
        reused.unwrapped.set_jitter("small")
        assert _same(_episode(reused, 12, steps), _episode(fresh, 12, steps)), env_id
    finally:
        reused.close()
        fresh.close()


@pytest.mark.parametrize("env_id", ONE_PER_BACKEND)
def test_a_reused_env_gives_a_fresh_envs_episode(env_id):
    _check_reuse(env_id, steps=12)


@pytest.mark.integration
@pytest.mark.parametrize("env_id", sorted(set(TASKS) - set(ONE_PER_BACKEND)))
def test_every_registered_env_gives_a_fresh_envs_episode_when_reused(env_id):
    _check_reuse(env_id, steps=40)


def test_set_jitter_takes_the_constructors_forms_and_refuses_bad_ones(make_env):
    env = make_env("MultiView-Reach-v0", views=["front", "wrist"], render_threads=1)
    env.unwrapped.set_jitter({"front": "azimuth=30:30"})
    env.reset(seed=0)
    assert env.unwrapped.current_offsets()["front"].azimuth == 30 and env.unwrapped.current_offsets()["wrist"].azimuth == 0
    with pytest.raises(MvbenchError, match="'huge'"):
        env.unwrapped.set_jitter("huge")
    with pytest.raises(MvbenchError, match="view in jitter 'left'"):
        env.unwrapped.set_jitter({"left": "small"})
    assert env.unwrapped.jitters["front"].ranges["azimuth"] == ((30.0, 30.0),)  # a refused change changes nothing


def test_evaluate_makes_each_views_envs_once_and_its_cells_are_unchanged(tmp_path, monkeypatch):
    """Three conditions of two view names: two groups of envs, not three; every cell as with envs made per cell."""
    from mvbench.evaluation import env_pool

    made = []
    real_init = env_pool.EnvPool.__init__

    def counted(self, *args, **kwargs):
        real_init(self, *args, **kwargs)
        made.append(self)

    monkeypatch.setattr(env_pool.EnvPool, "__init__", counted)
    alive, real_envs = [], env_pool.EnvPool.envs

    def envs_alive(self, vs):  # robosuite envs are large: one group at a time
        group = real_envs(self, vs)
        alive.append(len(self._groups))
        return group

    monkeypatch.setattr(env_pool.EnvPool, "envs", envs_alive)
    cfg = EvalConfig(encoder="state", env="MultiView-Reach-v0", train_views="front",
                     eval_views="front,front@+30,left", demos=2, episodes=1, budget=50, out=str(tmp_path / "pooled"))  # fmt: skip
    pooled = evaluate(cfg, progress=False)
    assert len(pooled) == 3 and [p.made for p in made] == [2]  # 2 view sets x 1 env for the 3 conditions
    assert alive == [1, 1, 1]

    def fresh_envs(self, vs):  # the old way: a new group for every cell
        self.close()
        return real_envs(self, vs)

    monkeypatch.setattr(env_pool.EnvPool, "envs", fresh_envs)
    per_cell = evaluate(EvalConfig(**{**vars(cfg), "out": str(tmp_path / "per-cell")}), progress=False)
    assert made[-1].made == 3
    strip = [{k: v for k, v in r.items() if k not in VOLATILE} for r in pooled]
    assert strip == [{k: v for k, v in r.items() if k not in VOLATILE} for r in per_cell]
