"""The robosuite backend (envs/robosuite/): its ids, experts, trajectory, bench cameras and camera matrices.

The checks every id passes (check_env, the observation contract, determinism, re-rendering, pickling, make_vec) are in
tests/test_registry.py, which runs them on every registered id. robosuite builds its model in ~7 s, so
the envs here are made once per module.
"""

import numpy as np
import pytest

from mvbench.sim.cameras import project

pytest.importorskip("robosuite", reason="the robosuite backend needs robosuite 1.5.2 (README install command)")

LIFT, STACK, CAN = "MultiView-Lift-v0", "MultiView-Stack-v0", "MultiView-PickPlaceCan-v0"


@pytest.fixture(scope="module")
def lift():
    import gymnasium as gym

    env = gym.make(LIFT, views=["front", "left", "wrist"], width=96, height=96)
    yield env
    env.close()


def test_lift_expert_lifts(lift, run_expert):
    results = [run_expert(lift, seed) for seed in range(3)]
    assert all(ok for ok, _ in results), results


def test_stack_expert_stacks(run_expert):
    import gymnasium as gym

    env = gym.make(STACK, views=["front"])
    try:
        assert run_expert(env, 0)[0]
    finally:
        env.close()


@pytest.mark.integration  # robosuite builds the bins' model in ~8 s and the expert takes ~160 steps
def test_can_expert_puts_the_can_in_its_bin_and_every_orbit_view_sees_both_bins(run_expert):
    import gymnasium as gym

    env = gym.make(CAN, views=["front", "left", "right", "top"])
    try:
        obs, info = env.reset(seed=0)
        target = env.unwrapped._rs.target_bin_placements[env.unwrapped._rs.object_id]
        for view in ("front", "left", "right", "top"):  # the can's start and its goal, inside the image
            cam = info["cameras"][view]
            uv = project(np.stack([info["privileged_state"][16:19], target]), cam["intrinsics"], cam["extrinsics"])
            assert np.all((uv > 2) & (uv < 62)), (view, uv)
        ok, steps = run_expert(env, 0)
        assert ok and steps < env.unwrapped.task_spec.max_episode_steps, steps  # it ends on success, before the horizon
    finally:
        env.close()


def test_the_cube_projects_where_it_is_rendered(lift):
    checked = 0
    for seed in range(3):
        obs, info = lift.reset(seed=seed)
        cube = info["privileged_state"][9:12]
        for view in ("front", "left"):
            img, cam = obs["pixels"][view], info["cameras"][view]
            r, g, b = (img[..., k].astype(int) for k in range(3))
            mask = (r > 60) & (r > 2 * g) & (r > 2 * b)  # the red cube
            assert mask.sum() >= 4, (view, seed)
            ys, xs = np.nonzero(mask)
            uv = project(cube, cam["intrinsics"], cam["extrinsics"])[0]
            assert np.linalg.norm(uv - [xs.mean() + 0.5, ys.mean() + 0.5]) < 2.0, (view, seed, uv)
            checked += 1
    assert checked == 6


def test_layouts_vary_with_the_seed(lift):
    cubes = [lift.reset(seed=s)[1]["privileged_state"][9:12] for s in range(4)]
    assert len({tuple(np.round(c, 4)) for c in cubes}) == 4


def test_meshes_with_texture_coordinates_but_no_texture_are_simplified(lift):
    """robosuite's Panda meshes carry texture coordinates under plain materials: the render model simplifies
    them too (keeping each kept face's texture coordinates), to the backend's triangle budget."""
    from mvbench.envs.robosuite.env import MultiViewRobosuiteEnv
    from mvbench.sim.render_model import _textured_meshes, decimated_copy

    m = lift.unwrapped.model
    fraction = MultiViewRobosuiteEnv.FAST_QUALITY["mesh_fraction"]
    big = [i for i in range(m.nmesh) if m.mesh_facenum[i] >= 1000 and i not in _textured_meshes(m)]
    assert any(m.mesh_texcoordnum[i] for i in big)
    low = decimated_copy(m, fraction)
    assert sum(int(low.mesh_facenum[i]) for i in big) <= fraction * sum(int(m.mesh_facenum[i]) for i in big)
    assert all(low.mesh_facenum[i] == m.mesh_facenum[i] for i in range(m.nmesh) if i not in big)
    assert int(low.mesh_facetexcoord.max()) < max(1, int(m.mesh_texcoordnum.sum()))


@pytest.mark.integration  # robosuite's own renderer: seconds per camera
def test_bench_baseline_draws_the_same_cameras(lift):
    """robosuite's model cameras, moved to mvbench's view poses, draw what mvbench's full quality draws."""
    import gymnasium as gym

    from mvbench.diagnostics.bench import _same_cameras_check
    from mvbench.envs.robosuite.bench import RobosuiteBaseline

    env = gym.make(LIFT, views=["front", "right"], jitter="small")
    try:
        env.reset(seed=3)
        for a in np.random.default_rng(1).uniform(-1, 1, size=(5, 7)).astype(np.float32):
            env.step(a)
        base = RobosuiteBaseline(env.unwrapped, seed=0)
        try:
            assert _same_cameras_check(env.unwrapped, base) < 0.5  # mean |diff| /255
        finally:
            base.close()
    finally:
        env.close()


def test_the_trajectory_is_robosuites_own(lift):
    """Same seed, same actions: mvbench's env and robosuite's own (same task, robot and controller) stay
    bit-identical, although mvbench brings the kinematics up to date after each step for rendering."""
    import warnings

    from gymnasium.utils.seeding import np_random

    from mvbench.envs.robosuite.env import import_robosuite

    lift.reset(seed=7)
    task_seed = int(np_random(7)[0].integers(0, 2**63 - 1, size=2)[0])  # the contract's layout stream
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        theirs = import_robosuite().make(
            "Lift", robots="Panda", has_renderer=False, has_offscreen_renderer=False, use_camera_obs=False,
            use_object_obs=True, hard_reset=False, ignore_done=True, reward_shaping=True, seed=0,
        )  # fmt: skip
        theirs.rng.bit_generator.state = np.random.default_rng(task_seed).bit_generator.state
        theirs.reset()
        ours = lift.unwrapped
        assert np.array_equal(ours.data.qpos, theirs.sim.data.qpos)
        for a in np.random.default_rng(0).uniform(-1, 1, size=(20, 7)).astype(np.float32):
            _, reward, *_ = lift.step(a)
            _, their_reward, _, _ = theirs.step(a)
            assert np.array_equal(ours.data.qpos, theirs.sim.data.qpos) and reward == their_reward
    theirs.close()
