"""Every env has a scripted expert that solves it (a few episodes here; 10 per preset in the slow test)."""

import gymnasium as gym
import pytest
from conftest import ENV_IDS, ENV_PARAMS, view_pair

from mvbench.envs.spec import expert_for
from mvbench.sim.jitter import TRAIN_PRESETS


def _success_rate(env_id, episodes, jitter="none"):
    env = gym.make(env_id, views=view_pair(env_id)[:1], jitter=jitter)
    wins = 0
    for seed in range(episodes):
        obs, info = env.reset(seed=seed)
        expert, done = expert_for(env), False  # an expert is made for one episode
        while not done:
            obs, _, term, trunc, info = env.step(expert(obs, info))
            done = term or trunc
        wins += info["success"]
    env.close()
    return wins / episodes


@pytest.mark.parametrize("env_id", ENV_PARAMS)
def test_expert_solves_env(env_id):
    assert _success_rate(env_id, 3) == 1.0


#: Episodes per (env, preset) in the slow lane: 10 keeps the lane within CI's time (robosuite's Stack takes ~9 s an
#: episode); the 50-episode rates of docs/experts.md come from scripts/expert_success.py (docs/evidence/).
SLOW_EPISODES = 10


@pytest.mark.slow
@pytest.mark.parametrize("jitter", TRAIN_PRESETS)
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_expert_success_under_every_training_preset(env_id, jitter):
    assert _success_rate(env_id, SLOW_EPISODES, jitter) >= 0.9
