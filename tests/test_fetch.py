"""The gymnasium-robotics backend (envs/fetch/): its ids, experts, goal marker, trajectory and camera matrices.

The checks every id passes (check_env, the observation contract, determinism, re-rendering, pickling, make_vec) are in
tests/test_registry.py, which runs them on one id of every backend.
"""

import numpy as np
import pytest

from mvbench.sim.cameras import project

pytest.importorskip("gymnasium_robotics", reason="the Fetch backend needs gymnasium-robotics 1.4.2")

PICK, PUSH, REACH = "MultiView-FetchPickAndPlace-v0", "MultiView-FetchPush-v0", "MultiView-FetchReach-v0"


@pytest.fixture(scope="module")
def pick():
    import gymnasium as gym

    env = gym.make(PICK, views=["front", "left", "wrist"], width=96, height=96)
    yield env
    env.close()


@pytest.mark.parametrize("env_id", [PICK, PUSH, REACH])
def test_the_experts_succeed(env_id, make_env, run_expert):
    env = make_env(env_id, views=["front"])
    results = [run_expert(env, seed) for seed in range(4)]
    assert all(ok for ok, _ in results), results


def test_success_and_reward_are_gymnasium_robotics_own(pick):
    """success: the block within 5 cm of the goal; reward: minus that distance (gymnasium-robotics takes
    the block's position one physics substep before the step's end, so it differs a little from the
    privileged state's)."""
    obs, info = pick.reset(seed=2)
    obs, reward, *_, info = pick.step(np.zeros(4, np.float32))
    s = info["privileged_state"]
    dist = np.linalg.norm(s[3:6] - s[25:28])
    assert reward == pytest.approx(-dist, abs=1e-4) and info["success"] == (dist < 0.05)


def _centroid_error(mask, point, cam):
    ys, xs = np.nonzero(mask)
    uv = project(point, cam["intrinsics"], cam["extrinsics"])[0]
    return np.linalg.norm(uv - [xs.mean() + 0.5, ys.mean() + 0.5])


def test_the_goal_and_the_block_project_where_they_are_rendered(make_env):
    """Both are visible in the third-person views, and the matrices put them where they are drawn: the
    red goal marker (a half-transparent sphere at the success radius) and the black block (on the white
    table, the only dark pixels inside its projected box)."""
    env = make_env(PICK, views=["front", "right"], width=128, height=128)
    checked = 0
    for seed in range(3):
        obs, info = env.reset(seed=seed)
        s = info["privileged_state"]
        block, goal = s[3:6], s[25:28]
        for view in ("front", "right"):
            img, cam = obs["pixels"][view].astype(int), info["cameras"][view]
            r, g, b = img[..., 0], img[..., 1], img[..., 2]
            red = (r > 120) & (r > g + 60) & (r > b + 60)
            assert red.sum() >= 4, (view, seed)
            # the marker is a 5 cm sphere, at times partly behind the arm: its centroid lies within half
            # its projected radius of the goal's projection
            depth = (cam["extrinsics"] @ np.append(goal, 1.0))[2]
            radius_px = cam["intrinsics"][1, 1] * 0.05 / depth
            assert _centroid_error(red, goal, cam) < radius_px / 2, (view, seed)
            u, v = project(block, cam["intrinsics"], cam["extrinsics"])[0]
            win = (slice(int(v) - 6, int(v) + 7), slice(int(u) - 6, int(u) + 7))
            dark = np.zeros_like(red)
            dark[win] = (img[win].max(axis=-1) < 90)
            assert dark.sum() >= 6, (view, seed)
            assert _centroid_error(dark, block, cam) < 2.5, (view, seed)
            checked += 1
    assert checked == 6


def test_block_and_goal_vary_with_the_seed(pick):
    states = [pick.reset(seed=s)[1]["privileged_state"] for s in range(4)]
    assert len({tuple(np.round(st[3:6], 4)) for st in states}) == 4
    assert len({tuple(np.round(st[25:28], 4)) for st in states}) == 4


def test_bench_baseline_draws_the_same_cameras(make_env):
    from mvbench.diagnostics.bench import _same_cameras_check
    from mvbench.envs.fetch.bench import FetchBaseline

    env = make_env(PUSH, views=["front", "top"])
    env.reset(seed=3)
    for a in np.random.default_rng(1).uniform(-1, 1, size=(5, 4)).astype(np.float32):
        env.step(a)
    base = FetchBaseline(env.unwrapped, seed=0)
    try:
        assert _same_cameras_check(env.unwrapped, base) < 0.5  # mean |diff| /255 against mvbench's full quality
    finally:
        base.close()


@pytest.mark.parametrize("env_id", [PICK, PUSH, REACH])
def test_the_trajectory_is_gymnasium_robotics_own(env_id, make_env):
    """Same seed, same actions: mvbench's env and gymnasium-robotics' own stay bit-identical. (mvbench
    brings the kinematics up to date after each step for rendering; gymnasium-robotics' next action
    reads the stale body poses and the solver's warm start, which mvbench keeps for it.)"""
    from gymnasium.utils.seeding import np_random

    from mvbench.envs.fetch.env import fetch_class

    env = make_env(env_id, views=["front"], max_episode_steps=1000, terminate_on_success=False)
    ours = env.unwrapped
    env.reset(seed=7)
    task_seed = int(np_random(7)[0].integers(0, 2**63 - 1, size=2)[0])  # the contract's layout stream
    theirs = fetch_class(ours.task)(reward_type="dense")
    theirs.reset(seed=task_seed)
    assert np.array_equal(ours.data.qpos, theirs.data.qpos) and np.array_equal(ours._fetch.goal, theirs.goal)
    for a in np.random.default_rng(0).uniform(-1, 1, size=(30, 4)).astype(np.float32):
        _, reward, *_ = env.step(a)
        _, their_reward, *_ = theirs.step(a.astype(np.float64))
        assert np.array_equal(ours.data.qpos, theirs.data.qpos) and np.array_equal(ours.data.qvel, theirs.data.qvel)
        assert reward == their_reward
    theirs.close()
