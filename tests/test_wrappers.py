"""FlattenViews and FrozenFeatures: SB3 takes every id; the features are the harness's own."""

import gymnasium as gym
import numpy as np
import pytest
import torch
from conftest import BACKEND_IDS, NOT_ROBOSUITE, per_backend, view_pair
from gymnasium.utils.env_checker import check_env
from stable_baselines3 import PPO
from stable_baselines3.common.env_checker import check_env as sb3_check_env
from stable_baselines3.common.vec_env import SubprocVecEnv

from mvbench.data import dataset as ds
from mvbench.data.collect import CollectConfig, collect
from mvbench.envs.registry import get_task
from mvbench.errors import MvbenchError
from mvbench.evaluation.features import episode_features
from mvbench.evaluation.frozen import load_frozen
from mvbench.wrappers import FlattenViews, FrozenFeatures, FrozenFeaturesVector


@pytest.mark.parametrize("env_id", per_backend(keep=NOT_ROBOSUITE))
def test_flatten_views_passes_both_checkers_and_trains_ppo(env_id, make_env):
    env = FlattenViews(make_env(env_id, views=view_pair(env_id), render_threads=1))
    assert set(env.observation_space) == {*view_pair(env_id), "state"}  # gymnasium sorts a Dict's keys
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    sb3_check_env(env, warn=True)
    check_env(env, skip_render_check=True)
    model = PPO("MultiInputPolicy", env, n_steps=8, batch_size=8, n_epochs=1, seed=0, device="cpu")
    model.learn(8)
    action, _ = model.predict(env.reset(seed=1)[0], deterministic=True)
    assert env.action_space.contains(action)


def test_the_raw_nested_dict_is_what_sb3_refuses(make_env):
    """Why FlattenViews exists: PPO on the env as registered fails (and SB3's checker does not say so)."""
    env = make_env("MultiView-Reach-v0", views=["front"])
    with pytest.raises(NotImplementedError, match="Nested observation spaces"):
        PPO("MultiInputPolicy", env, n_steps=8, batch_size=8, device="cpu")


@pytest.mark.parametrize("env_id", per_backend(BACKEND_IDS, keep=NOT_ROBOSUITE))
def test_frozen_features_equal_the_harness_features_of_the_same_episode(env_id, tmp_path, make_env, mvbench_cache):
    """An expert episode collected as the harness collects demos, encoded as the harness encodes them,
    against the same seed and actions replayed through FrozenFeatures: the same features, step by step."""
    views = view_pair(env_id)[:1]
    root = collect(CollectConfig(env=env_id, episodes=1, out=str(tmp_path / "demos"), views=views,
                                 jitter="small", seed=3), progress=False)  # fmt: skip
    (_, ep), = list(ds.iter_episodes(root))
    for enc_id in ("random-cnn", "state"):
        enc = load_frozen(enc_id, task=get_task(env_id))
        want = episode_features(enc, root, views, progress=False)[0]
        env = FrozenFeatures(make_env(env_id, views=views, jitter="small"), enc)
        assert env.observation_space.shape == (want.shape[1] + ep.proprio.shape[1],)
        obs, _ = env.reset(seed=3)
        got = [obs]
        for a in ep.actions[:-1]:
            got.append(env.step(a)[0])
        got = np.stack(got)
        np.testing.assert_allclose(got[:, : want.shape[1]], want, rtol=1e-5, atol=1e-6)
        np.testing.assert_array_equal(got[:, want.shape[1] :], ep.proprio)
        assert got.dtype == np.float32 and env.observation_space.contains(got[0])
        assert not any(p.requires_grad for p in enc.parameters()) and not enc.training


def test_frozen_features_refuses_views_the_env_does_not_render(make_env):
    with pytest.raises(MvbenchError, match="'wrist' is not rendered by the env; it renders: front"):
        FrozenFeatures(make_env("MultiView-Reach-v0", views=["front"]), load_frozen("random-cnn"), views=["wrist"])
    with pytest.raises(MvbenchError, match="MultiView env's observation space"):
        FrozenFeatures(gym.make("CartPole-v1"), load_frozen("random-cnn"))


@pytest.mark.parametrize("mode", ["sync", pytest.param("async", marks=pytest.mark.integration)])  # spawn: seconds
def test_frozen_features_under_make_vec_batched_and_per_env(mode):
    """Async workers are started with ``spawn``: a process that has rendered holds software-GL threads, and
    a forked child of it can deadlock in Mesa (docs/wrappers.md)."""
    enc = load_frozen("random-cnn")
    kw = {"views": ["front"], "render_threads": 1}
    vec = {"vector_kwargs": {"context": "spawn"}} if mode == "async" else {}
    batched = FrozenFeaturesVector(gym.make_vec("MultiView-Reach-v0", 2, vectorization_mode=mode, **vec, **kw), enc)
    per_env = gym.make_vec("MultiView-Reach-v0", 2, vectorization_mode=mode, wrappers=[lambda e: FrozenFeatures(e, enc)],
                           **vec, **kw)  # fmt: skip
    try:
        a, _ = batched.reset(seed=5)
        b, _ = per_env.reset(seed=5)
        assert a.shape == b.shape == (2, enc.fused_dim(["front"]) + 4) and batched.observation_space.contains(a)
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)
        actions = np.zeros((2, 4), dtype=np.float32)
        for _ in range(3):
            a = batched.step(actions)[0]
            b = per_env.step(actions)[0]
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)
    finally:
        batched.close()
        per_env.close()


def _features_env():
    import mvbench  # noqa: F401  (registers the ids in the subprocess)

    return FrozenFeatures(gym.make("MultiView-Reach-v0", views=["front"], render_threads=1), load_frozen("random-cnn"))


def _flat_env():
    import mvbench  # noqa: F401

    return FlattenViews(gym.make("MultiView-Reach-v0", views=["front"], render_threads=1))


@pytest.mark.integration  # four spawned workers that each import torch and mujoco
def test_sb3_subproc_vec_env_trains_on_both_wrappers():
    torch.manual_seed(0)
    for fn, policy in ((_features_env, "MlpPolicy"), (_flat_env, "MultiInputPolicy")):
        venv = SubprocVecEnv([fn, fn])
        try:
            PPO(policy, venv, n_steps=8, batch_size=16, n_epochs=1, seed=0, device="cpu").learn(16)
        finally:
            venv.close()
