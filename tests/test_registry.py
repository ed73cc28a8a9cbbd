"""Every registered id: check_env, pickling, make_vec, determinism, re-rendering, contract of obs and info."""

import pickle
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from conftest import BACKEND_IDS, ENV_PARAMS, NOT_ROBOSUITE, per_backend, view_pair
from gymnasium.utils.env_checker import check_env


@pytest.mark.parametrize("env_id", ENV_PARAMS)
def test_check_env(env_id, make_env):
    env = make_env(env_id, render_mode="rgb_array")
    check_env(env.unwrapped, skip_render_check=False)


@pytest.mark.parametrize("env_id", ENV_PARAMS)
def test_observation_contract(env_id, make_env):
    env = make_env(env_id)
    spec = env.unwrapped.task_spec
    obs, info = env.reset(seed=3)
    assert set(obs) == {"pixels", "state"}
    assert set(obs["pixels"]) == set(spec.views)
    for img in obs["pixels"].values():
        assert img.shape == (64, 64, 3) and img.dtype == np.uint8
        assert img.std() > 5, "a view rendered a blank image"
    assert obs["state"].shape == (env.unwrapped.STATE_DIM,) and obs["state"].dtype == np.float32
    if spec.planar_pose:  # a mobile robot: the goal in its frame, then its velocity (privileged: pose, velocity, ...)
        np.testing.assert_allclose(obs["state"][2:4], info["privileged_state"][3:5], atol=1e-6)
    else:  # proprioception only: hand position first (and gripper), not the object or goal
        np.testing.assert_allclose(obs["state"][:3], info["privileged_state"][:3], atol=1e-6)
    assert info["privileged_state"].shape == (spec.privileged_dim,)
    assert isinstance(info["success"], bool)
    assert isinstance(env.unwrapped.metadata["instruction"], str) and env.unwrapped.metadata["instruction"]
    for _view, cam in info["cameras"].items():
        assert cam["intrinsics"].shape == (3, 3) and cam["extrinsics"].shape == (4, 4)
        assert cam["angular_distance"] == pytest.approx(0.0, abs=1e-6)


def _actions(env, n: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1, 1, size=(n, *env.action_space.shape)).astype(np.float32)


@pytest.mark.parametrize("env_id", BACKEND_IDS)
def test_same_seed_same_pixels_and_states(env_id, make_env):
    a, b = make_env(env_id, jitter="medium", shake=0.5), make_env(env_id, jitter="medium", shake=0.5)
    actions = _actions(a, 15)
    for env in (a, b):
        env.reset(seed=123)
    oa, ia = a.reset(seed=7)
    ob, ib = b.reset(seed=7)
    for act in actions:
        for v in oa["pixels"]:
            assert np.array_equal(oa["pixels"][v], ob["pixels"][v])
        assert np.array_equal(oa["state"], ob["state"])
        assert np.array_equal(ia["sim_state"], ib["sim_state"])
        oa, *_, ia = a.step(act)
        ob, *_, ib = b.step(act)


@pytest.mark.parametrize("env_id", BACKEND_IDS)
def test_different_seeds_differ(env_id, make_env):
    env = make_env(env_id, jitter="small")
    o1, i1 = env.reset(seed=1)
    o2, i2 = env.reset(seed=2)
    assert not np.array_equal(i1["privileged_state"], i2["privileged_state"])
    view = view_pair(env_id)[0]
    assert i1["cameras"][view]["offset"] != i2["cameras"][view]["offset"]


@pytest.mark.parametrize("env_id", BACKEND_IDS)
def test_layout_does_not_depend_on_jitter(env_id, make_env):
    """Object/goal layout comes from its own RNG stream: the same seed gives the same task under any jitter."""
    _, a = make_env(env_id, jitter="none").reset(seed=5)
    _, b = make_env(env_id, jitter="large").reset(seed=5)
    np.testing.assert_array_equal(a["privileged_state"], b["privileged_state"])


@pytest.mark.parametrize("env_id", BACKEND_IDS)
def test_a_stored_state_re_renders_exactly(env_id, make_env):
    """``info["sim_state"]`` restores everything that is drawn, after another episode has moved the arm,
    the objects and the goal (for Fetch, the goal marker's ``site_pos``: ``SIM_MODEL_FIELDS``)."""
    env = make_env(env_id, views=view_pair(env_id))  # no jitter: the cameras are the same in both episodes
    base = env.unwrapped
    obs, info = env.reset(seed=4)
    for a in np.random.default_rng(0).uniform(-1, 1, size=(6, *env.action_space.shape)).astype(np.float32):
        obs, *_, info = env.step(a)
    state, pixels = info["sim_state"], obs["pixels"]
    env.reset(seed=5)
    base.set_sim_state(state)
    again = base.render_views(base.camera_poses())
    for v in pixels:
        assert np.array_equal(pixels[v], again[v]), v


@pytest.mark.parametrize("env_id", per_backend(BACKEND_IDS, keep=NOT_ROBOSUITE))
def test_pickle_roundtrip_mid_episode(env_id, make_env):
    env = make_env(env_id, jitter="small").unwrapped
    env.reset(seed=11)
    for act in _actions(env, 5):
        env.step(act)
    clone = pickle.loads(pickle.dumps(env))
    try:
        for act in _actions(env, 3, seed=1):  # the copy steps on bit-identically
            o1, r1, *_ = env.step(act)
            o2, r2, *_ = clone.step(act)
            assert r1 == r2 and np.array_equal(o1["state"], o2["state"])
            for v in o1["pixels"]:
                assert np.array_equal(o1["pixels"][v], o2["pixels"][v])
    finally:
        clone.close()


@pytest.mark.parametrize("env_id", per_backend(["MultiView-Reach-v0", *BACKEND_IDS[1:]], keep=["MultiView-Reach-v0"]))
def test_make_vec(env_id):
    envs = gym.make_vec(env_id, num_envs=2, vectorization_mode="sync", views=view_pair(env_id))
    try:
        obs, info = envs.reset(seed=0)
        assert obs["pixels"][view_pair(env_id)[0]].shape == (2, 64, 64, 3)
        obs, rew, term, trunc, info = envs.step(envs.action_space.sample())
        assert obs["state"].shape == (2, envs.single_observation_space["state"].shape[0])
        assert info["success"].shape == (2,)
    finally:
        envs.close()


def test_make_without_import():
    code = "import gymnasium as g; e = g.make('mvbench:MultiView-PickPlace-v0', views=['front']); o, _ = e.reset(seed=0); print(o['pixels']['front'].shape)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "(64, 64, 3)" in out.stdout
    assert "Error" not in out.stderr, out.stderr


def test_registering_imports_no_simulator_package():
    """``import mvbench`` registers every backend's ids from their task tables alone: building an env is
    what imports its simulator (robosuite and gymnasium-robotics take seconds and print at import)."""
    code = ("import sys, mvbench; from mvbench.envs.registry import TASKS; "
            "print(','.join(sorted({s.backend for s in TASKS.values()})), "
            "*(m in sys.modules for m in ('robosuite', 'gymnasium_robotics', 'metaworld')))")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.stdout.split() == ["fetch,metaworld,navigation,robosuite", "False", "False", "False"], out.stderr


def test_truncation_and_termination(make_env):
    env = make_env("MultiView-Reach-v0", views=["front"], max_episode_steps=3)
    env.reset(seed=0)
    flags = [env.step(np.zeros(4, np.float32))[3] for _ in range(3)]
    assert flags == [False, False, True]


def test_docstring_sections():
    from mvbench.envs.metaworld.env import MultiViewMetaWorldEnv

    doc = MultiViewMetaWorldEnv.__doc__
    for section in ("Views", "Observation", "Action", "Success", "Episode end", "Arguments", "Version history"):
        assert f"**{section}**" in doc
