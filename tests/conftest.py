import gymnasium as gym
import pytest

import mvbench  # noqa: F401 - registers the envs
from mvbench.envs.registry import TASKS

pytest_plugins = ["no_skips"]  # tests/no_skips.py: in CI a skipped test fails

ENV_IDS = list(TASKS)
#: One id per backend (its first), for the checks every backend must pass but that cost too much per id.
BACKEND_IDS = list({spec.backend: spec.env_id for spec in reversed(TASKS.values())}.values())[::-1]


def per_backend(ids=ENV_IDS, keep=BACKEND_IDS):
    """``ids`` as parameters: those in ``keep`` (one per backend) in the default lane, the rest in the
    integration lane (``-m integration``), so the default run checks every backend and CI every id."""
    return [pytest.param(i, marks=() if i in keep else pytest.mark.integration) for i in ids]


#: Every registered id, one per backend in the default lane (:func:`per_backend`).
ENV_PARAMS = per_backend()

#: For code that does not depend on the backend (a wrapper, pickling): one id per backend but robosuite's in the
#: default lane, every id in the integration lane. A robosuite env takes about 2 s to make and 1.4 s to reset
#: once, which made these tests 5-11 s each there (docs/evidence/test-lanes.json).
NOT_ROBOSUITE = [i for i in BACKEND_IDS if TASKS[i].backend != "robosuite"]


def view_pair(env_id: str) -> list[str]:
    """A third-person view and a mounted one of ``env_id`` (manipulation: front, wrist; navigation: top, ego)."""
    views = TASKS[env_id].views
    orbit = [n for n, v in views.items() if v.kind == "orbit"]
    mount = [n for n, v in views.items() if v.kind == "mount"]
    return [orbit[0], mount[0]] if orbit and mount else list(views)[:2]


@pytest.fixture
def make_env():
    """gym.make that closes every env it made at the end of the test."""
    made = []

    def _make(env_id="MultiView-PickPlace-v0", **kwargs):
        env = gym.make(env_id, **kwargs)
        made.append(env)
        return env

    yield _make
    for env in made:
        env.close()


@pytest.fixture(scope="session")
def tiny_demos(tmp_path_factory):
    """Four paired expert episodes of Reach (front + wrist), shared by the pretraining tests."""
    from mvbench.data.collect import CollectConfig, collect

    root = tmp_path_factory.mktemp("demos") / "reach"
    collect(CollectConfig(env="MultiView-Reach-v0", episodes=4, out=str(root), views=["front", "wrist"],
                          jitter="small"), progress=False)  # fmt: skip
    return root


@pytest.fixture(scope="module")
def module_cache(tmp_path_factory):
    """One MVBENCH_CACHE per test module (demos recorded once per module)."""
    return tmp_path_factory.mktemp("cache")


@pytest.fixture
def mvbench_cache(module_cache, monkeypatch):
    """Point mvbench's cache (demos, features, default checkpoints) at the module's directory."""
    monkeypatch.setenv("MVBENCH_CACHE", str(module_cache))
    return module_cache


@pytest.fixture(scope="module")
def one_torch_thread():
    """Two cores shared by several processes: one torch thread avoids spin-waiting (restored afterwards)."""
    import torch

    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture
def run_expert():
    """``run_expert(env, seed) -> (success, steps)``: one episode of the task's scripted expert."""
    from mvbench.envs.spec import expert_for

    def _run(env, seed):
        obs, info = env.reset(seed=seed)
        expert, done, t = expert_for(env), False, 0
        while not done:
            obs, _, term, trunc, info = env.step(expert(obs, info))
            done, t = term or trunc, t + 1
        return info["success"], t

    return _run


