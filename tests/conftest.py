import gymnasium as gym
import pytest

import mvbench  # noqa: F401 - registers the envs
from mvbench.envs.tasks import TASKS

ENV_IDS = list(TASKS)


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
