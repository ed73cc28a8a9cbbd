"""MultiView-SocialNav-v0 beyond the contract tests every id gets: kinematics, the state, collisions, the
camera rig, the embodiment jitter, bad input, VANP's future positions and the social metrics in result rows."""

import json
import math

import numpy as np
import pytest

from mvbench.envs.navigation.env import DT, MultiViewSocialNavEnv
from mvbench.envs.navigation.layouts import LAYOUTS
from mvbench.envs.navigation.metrics import disc_box_distance
from mvbench.envs.navigation.planner import free_point, line_of_sight, shortest_path
from mvbench.envs.navigation.scene import GOAL_HEIGHT
from mvbench.errors import MvbenchError
from mvbench.sim.cameras import project

ENV = "MultiView-SocialNav-v0"


def _drive(env, action, steps):
    out = None
    for _ in range(steps):
        out = env.step(np.asarray(action, dtype=np.float32))
    return out


def test_the_robot_is_a_unicycle(make_env):
    env = make_env(ENV, views=["top"], people=0)
    env.reset(seed=0)
    base = env.unwrapped
    x, y, heading = base.robot
    # straight ahead at full speed for 4 steps (0.5 s): 0.5 m along the heading
    obs, *_ = _drive(env, (1.0, 0.0), 4)
    np.testing.assert_allclose(base.robot[:2], [x + 0.5 * math.cos(heading), y + 0.5 * math.sin(heading)], atol=1e-9)
    assert obs["state"][2] == pytest.approx(1.0) and obs["state"][3] == pytest.approx(0.0)
    # turning on the spot at half the top rate: 1 rad/s for 8 steps (1 s) is 1 rad, the position stays
    before = base.robot.copy()
    obs, *_ = _drive(env, (0.0, 0.5), 8)
    np.testing.assert_allclose(base.robot[:2], before[:2], atol=1e-12)
    assert math.remainder(base.robot[2] - before[2] - 8 * DT * 1.0, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)


def test_the_state_is_the_goal_in_polar_coordinates_and_the_velocity(make_env):
    env = make_env(ENV, views=["top"])
    for seed in range(3):
        obs, info = env.reset(seed=seed)
        base = env.unwrapped
        dist, bearing, v, w = obs["state"]
        dx, dy = base.goal - base.robot[:2]
        assert dist == pytest.approx(math.hypot(dx, dy), rel=1e-6) and (v, w) == (0.0, 0.0)
        # the goal lies at the bearing: rotate the robot's heading by it and it points at the goal
        heading = base.robot[2] + bearing
        np.testing.assert_allclose([math.cos(heading), math.sin(heading)], np.array([dx, dy]) / dist, atol=1e-5)
        assert -math.pi < bearing <= math.pi
        assert info["privileged_state"][5:7].tolist() == base.goal.tolist()


def test_a_collision_ends_the_episode_without_success(make_env):
    env = make_env(ENV, views=["top"], people=0)
    env.reset(seed=1)
    base = env.unwrapped
    wall = base.boxes[0]  # the +y wall
    base.robot[2] = math.atan2(wall[1] - base.robot[1], 0.0)  # face it
    for _ in range(200):
        _, reward, term, trunc, info = env.step(np.array([1.0, 0.0], dtype=np.float32))
        if term:
            break
    assert term and not trunc and not info["success"]
    nav = info["navigation"]
    assert nav["collision"] == 1.0 and nav["success"] == 0.0 and nav["spl"] == 0.0 and nav["time_to_goal"] is None
    assert reward < -5
    assert disc_box_distance(base.robot[:2], base.robot_radius, base.boxes).min() <= 0


def test_reaching_the_goal_succeeds_with_the_metrics(make_env):
    from mvbench.envs.spec import expert_for

    env = make_env(ENV, views=["top"])
    obs, info = env.reset(seed=2)
    expert, done = expert_for(env), False
    while not done:
        obs, _, term, trunc, info = env.step(expert(obs, info))
        done = term or trunc
    nav = info["navigation"]
    assert info["success"] and nav["success"] == 1.0 and nav["collision"] == 0.0
    assert 0.5 < nav["spl"] <= 1.0 and nav["path_length"] > 4.0
    assert nav["time_to_goal"] == pytest.approx(nav["steps"] * DT)
    assert 0.0 <= nav["personal_space"] <= 1.0 and nav["min_person_distance"] > 0.0


@pytest.mark.parametrize("layout", sorted(LAYOUTS))
def test_every_layout_places_start_goal_and_people_apart_and_joined(layout, make_env):
    env = make_env(ENV, views=["top"], layout=layout)
    for seed in range(3):
        env.reset(seed=seed)
        base = env.unwrapped
        assert base.boxes.shape == (LAYOUTS[layout].n_boxes, 4)
        assert free_point(base.grid, base.robot[:2]) and free_point(base.grid, base.goal)
        _, length = shortest_path(base.grid, base.robot[:2], base.goal)
        assert length >= np.linalg.norm(base.goal - base.robot[:2]) - 1e-9
        people = base.crowd.positions
        gaps = np.linalg.norm(people[:, None] - people[None], axis=-1) + np.eye(len(people)) * 9
        assert gaps.min() > 2 * base.person_radius
        assert (disc_box_distance(people, base.person_radius, base.boxes) > 0).all()


def test_people_and_goal_are_drawn_where_the_top_camera_says(make_env):
    env = make_env(ENV, views=["top"], width=128, height=128)
    obs, info = env.reset(seed=0)
    base, cam = env.unwrapped, info["cameras"]["top"]
    img = obs["pixels"]["top"].astype(int)
    # the goal beacon's top: green
    u, v = project(np.array([*base.goal, GOAL_HEIGHT]), cam["intrinsics"], cam["extrinsics"])[0]
    r, g, b = img[int(v), int(u)]
    assert g > 120 and g > r + 40 and g > b + 40, (u, v, img[int(v), int(u)])
    # every person's head (skin) or shirt is at their projected centre, not the grey floor
    for p in base.crowd.positions:
        u, v = project(np.array([*p, 1.6]), cam["intrinsics"], cam["extrinsics"])[0]
        patch = img[int(v) - 1 : int(v) + 2, int(u) - 1 : int(u) + 2].reshape(-1, 3)
        assert (patch.max(axis=1) - patch.min(axis=1)).max() > 40, (p, patch)  # coloured, not grey


def test_the_ego_camera_rides_on_the_robot_and_the_embodiment_jitter_moves_it(make_env):
    env = make_env(ENV, views=["ego"])
    _, info = env.reset(seed=0, options={"offsets": {"ego": {"height": 0.3, "fovy": 10}}})
    base, cam = env.unwrapped, info["cameras"]["ego"]
    R, t = cam["extrinsics"][:3, :3], cam["extrinsics"][:3, 3]
    centre = -R.T @ t
    assert centre[2] == pytest.approx(0.45 + 0.3, abs=1e-9)  # mount height + the offset
    heading = base.robot[2]
    ahead = np.array([math.cos(heading), math.sin(heading)])
    np.testing.assert_allclose(centre[:2], base.robot[:2] + 0.2 * ahead, atol=1e-9)
    assert cam["params"]["fovy"] == pytest.approx(85.0)
    assert cam["angular_distance"] == pytest.approx(0.0, abs=1e-6)  # height and lens do not turn the camera
    env2 = make_env(ENV, views=["ego"], jitter="embodiment-heldout")
    heights = {round(env2.reset(seed=s)[1]["cameras"]["ego"]["offset"]["height"], 3) for s in range(8)}
    assert all(0.15 <= abs(h) <= 0.3 for h in heights) and len(heights) == 8


@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"people": -1}, ["people", "-1", "[0, 40]"]),
        ({"people": 41}, ["people", "41"]),
        ({"people": 2.5}, ["people", "2.5"]),
        ({"speed": (-1.0, 1.0)}, ["walking speed min", "-1"]),
        ({"speed": (0.5, 9.0)}, ["walking speed max", "9"]),
        ({"speed": (1.0, 0.5)}, ["min <= max"]),
        ({"speed": "fast"}, ["speed", "fast"]),
        ({"groups": 1.5}, ["groups", "1.5"]),
        ({"person_radius": 0.0}, ["person_radius", "0"]),
        ({"robot_radius": 3.0}, ["robot_radius", "3"]),
        ({"max_speed": float("nan")}, ["max_speed", "nan"]),
        ({"max_turn": 100}, ["max_turn", "100"]),
        ({"layout": "maze"}, ["layout", "maze", "corridor, open, rooms"]),
        ({"react_to_robot": "yes"}, ["react_to_robot", "yes"]),
    ],
)
def test_bad_arguments_are_one_clear_line(kwargs, words):
    with pytest.raises(MvbenchError) as exc:
        MultiViewSocialNavEnv(**kwargs)
    msg = str(exc.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg, msg


def test_a_goal_option_inside_an_obstacle_or_off_the_floor_is_refused_and_a_free_one_is_used(make_env):
    env = make_env(ENV, views=["top"])
    env.reset(seed=3)
    base = env.unwrapped
    robot, goal = base.robot.copy(), base.goal.copy()
    inside = base.boxes[4, :2]  # the centre of the first obstacle
    with pytest.raises(MvbenchError, match=r"inside or within .* of an obstacle"):
        env.reset(seed=3, options={"goal": inside.tolist()})
    with pytest.raises(MvbenchError, match="outside the 'open' layout's floor"):
        env.reset(seed=3, options={"goal": [9.0, 0.0]})
    with pytest.raises(MvbenchError, match="two finite numbers"):
        env.reset(seed=3, options={"goal": "here"})
    np.testing.assert_array_equal(base.robot, robot)  # a refused option leaves the episode as it was
    np.testing.assert_array_equal(base.goal, goal)
    free = np.array([-3.0, -3.0])
    while not free_point(base.grid, free):
        free += 0.1
    obs, info = env.reset(seed=3, options={"goal": free.tolist()})
    np.testing.assert_allclose(info["privileged_state"][5:7], free)


def test_people_who_ignore_the_robot_walk_through_where_it_stands(make_env):
    """The robot stands 1.5 m ahead on a person's way: with react_to_robot the person keeps off it, without
    it the person walks into it (the robot's disc overlaps theirs)."""
    closest = {}
    for react in (True, False):
        env = make_env(ENV, views=["top"], people=1, react_to_robot=react)
        base = env.unwrapped
        for seed in range(50):  # an episode where the person can walk 4 m straight towards the middle
            env.reset(seed=seed)
            p = base.crowd.positions[0].copy()
            ahead = -p / np.linalg.norm(p)
            if line_of_sight(base._person_grid, p, p + 4 * ahead):
                break
        base._routes[0] = (p + 4 * ahead)[None]
        base.crowd.goals[0] = p + 4 * ahead
        base.robot[:2] = p + 1.5 * ahead
        gaps = []
        for _ in range(40):
            _drive(env, (0.0, 0.0), 1)
            gaps.append(np.linalg.norm(base.crowd.positions[0] - base.robot[:2]) - base.person_radius - base.robot_radius)
        closest[react] = min(gaps)
    assert closest[True] > 0.0 > closest[False], closest


def test_vanp_targets_are_future_positions_in_the_robot_frame():
    from mvbench.encoders.vanp import future_positions

    # a robot heading +y (90 degrees) driving 0.1 m per step along +y: ahead of it is its own +x
    t = np.arange(50)
    priv = np.stack([np.full(50, 2.0), 1.0 + 0.1 * t, np.full(50, math.pi / 2)], axis=1)
    fut = future_positions(priv, 5, count=20, stride=2)
    assert fut.shape == (20, 2)
    np.testing.assert_allclose(fut[:, 0], 0.2 * np.arange(1, 21), atol=1e-6)
    np.testing.assert_allclose(fut[:, 1], 0.0, atol=1e-6)


def test_vanp_pretrains_on_navigation_demos_with_its_own_setting(tmp_path):
    import torch

    from mvbench.data.collect import CollectConfig, collect
    from mvbench.data.demos import DemoData
    from mvbench.encoders.registry import build_encoder

    root = collect(CollectConfig(env=ENV, episodes=2, out=str(tmp_path / "nav"), views=["ego"], seed=0),
                   progress=False)  # fmt: skip
    demos = DemoData.load(root)
    enc = type(build_encoder("vanp")).from_demos(demos, width=8, proj_dim=64, action_width=32, action_depth=1)
    assert (enc.targets, enc.action_dim, enc.tau, enc.stride, enc.goal_gap, enc.loss) == ("positions", 2, 20, 2, 24, "vicreg")
    batch = enc.sample_batch(demos, np.random.default_rng(0), 6)
    assert batch["actions"].shape == (6, 20, 2) and batch["goal"].shape == (6, 64, 64, 3)
    assert float(batch["actions"][:, -1].norm(dim=-1).max()) > 1.0  # 5 s ahead the expert has moved
    loss, metrics = enc.training_loss(batch)
    assert torch.isfinite(loss) and "loss_goal" in metrics
    with pytest.raises(MvbenchError, match="mobile robot"):
        type(enc).from_demos(DemoData.load(_manipulation_demos(tmp_path)), targets="positions")
    # every default checkpoint pretrains on a re-rendered demo set, whose config names the env only in its
    # source's: until VANP code version 3 those got the manipulation setting (action targets) on SocialNav
    from mvbench.data.collect import rerender

    again = DemoData.load(rerender(root, tmp_path / "nav-small", jitter="small", progress=False))
    assert again.config.get("env") is None and again.env == ENV
    assert type(enc).from_demos(again, width=8, proj_dim=64, action_width=32, action_depth=1).targets == "positions"


def _manipulation_demos(tmp_path):
    from mvbench.data.collect import CollectConfig, collect

    return collect(CollectConfig(env="MultiView-Reach-v0", episodes=1, out=str(tmp_path / "reach"), views=["front"]),
                   progress=False)  # fmt: skip


def test_evaluate_writes_the_social_metrics_in_every_row(tmp_path, monkeypatch):
    from mvbench.evaluation.evaluate import EvalConfig, evaluate

    monkeypatch.setenv("MVBENCH_CACHE", str(tmp_path / "cache"))
    cfg = EvalConfig(env=ENV, encoder="state", protocol="bc", train_views="ego", eval_views="ego", demos=2,
                     episodes=2, budget=20, out=str(tmp_path / "out"))  # fmt: skip
    evaluate(cfg, progress=False)
    (row,) = [json.loads(p.read_text()) for p in (tmp_path / "out" / "cells").glob("*.json")]
    for key in ("collision", "timeout", "spl", "path_length", "min_person_distance", "personal_space", "time_to_goal"):
        assert key in row
    assert all(set(o) >= {"seed", "success", "length", "spl", "collision"} for o in row["outcomes"])
    assert row["collision"] == pytest.approx(np.mean([o["collision"] for o in row["outcomes"]]))
    # the leaderboard keeps them: a column each in the cell and summary CSVs, a table beside the success table
    import pandas as pd

    from mvbench.reports.leaderboard import write_leaderboard

    write_leaderboard(tmp_path / "out", tmp_path / "lb", name="nav", plots=False)
    for csv_name in ("nav.csv", "nav-summary.csv"):
        frame = pd.read_csv(tmp_path / "lb" / csv_name)
        assert {"collision", "spl", "personal_space", "time_to_goal"} <= set(frame.columns)
    summary = pd.read_csv(tmp_path / "lb" / "nav-summary.csv")
    assert summary["spl"][0] == pytest.approx(np.mean([o["spl"] for o in row["outcomes"]]))
    assert "Task metrics" in (tmp_path / "lb" / "nav.md").read_text()


def test_task_metrics_pool_the_episodes_that_define_them():
    from mvbench.reports.task_metrics import pooled

    cells = [{"outcomes": [{"spl": 0.5, "time_to_goal": 10.0}, {"spl": 0.0, "time_to_goal": None}]},
             {"outcomes": [{"spl": 1.0, "time_to_goal": 14.0}]}, {"n": 2, "spl": 0.25}]  # fmt: skip
    assert pooled(cells, "spl") == pytest.approx((0.5 + 0.0 + 1.0 + 2 * 0.25) / 5)
    assert pooled(cells, "time_to_goal") == pytest.approx(12.0)
    assert pooled([{"outcomes": [{"time_to_goal": None}]}], "time_to_goal") is None


def test_vanps_offline_metric_is_in_the_probe(tmp_path, monkeypatch):
    from mvbench.diagnostics.future_positions import in_robot_frame, targets
    from mvbench.diagnostics.probe import ProbeConfig, run_probe

    # by hand: heading +x then turned to +y; 8 steps later the robot is 1 m further along +y: 1 m ahead of it
    priv = np.zeros((20, 3))
    priv[:, 2] = math.pi / 2
    priv[:, 1] = np.arange(20) / 8
    np.testing.assert_allclose(in_robot_frame(priv, 2, 8), [1.0, 0.0], atol=1e-12)

    class Ep:  # an episode with 3 s + 1 step of future after frame 0 only (at 8 Hz, 5 s is 40 steps)
        privileged = np.zeros((41, 3))

    y, valid = targets([Ep()], np.array([[0, 0], [0, 1]]), 8.0)
    assert valid.tolist() == [True, False] and y.shape == (2, 4)

    monkeypatch.setenv("MVBENCH_CACHE", str(tmp_path / "cache"))
    result = run_probe(ProbeConfig(encoder="random-cnn", env=ENV, views=["ego", "top"], episodes=3, frames=120),
                       progress=False)  # fmt: skip
    fp = result["future_positions"]
    assert set(fp["mse"]) == {"3s", "5s"} and set(fp["mse"]["3s"]) == {"ego", "top"}
    assert all(v >= 0 for m in fp["mse"].values() for row in m.values() for v in row.values())
    assert fp["goal_only"]["5s"] > 0 and "future_mse_5s" in result["summary"]


def test_the_range_scan_sees_the_walls_and_boxes():
    from mvbench.envs.navigation.layouts import _perimeter
    from mvbench.envs.navigation.metrics import range_scan

    walls = np.array(_perimeter(5.0, 5.0))  # free area [-5, 5]^2
    # 1 m from the +x wall, facing it: ahead 1 - 0.25, left and right 5 - 0.25, behind 9 - 0.25
    np.testing.assert_allclose(range_scan([4.0, 0.0], 0.0, 0.25, walls, rays=4, max_range=10), [0.75, 4.75, 8.75, 4.75])
    box = np.array([[0.0, 2.0, 0.5, 0.5]])  # its near face at y = 1.5
    np.testing.assert_allclose(range_scan([0.0, 0.0], math.pi / 2, 0.25, box, rays=4, max_range=4), [1.25, 4, 4, 4])
    assert range_scan([0.0, 1.6], 0.0, 0.25, box, rays=4).tolist() == [0.0] * 4  # inside the box: touching everywhere


def test_the_privileged_state_holds_people_in_the_robot_frame_and_the_scan(make_env):
    from mvbench.envs.navigation.metrics import range_scan

    env = make_env(ENV, views=["top"])
    _, info = env.reset(seed=5)
    base, s = env.unwrapped, info["privileged_state"]
    world = s[7:47].reshape(8, 5)
    mine = s[47:79].reshape(8, 4)
    x, y, heading = s[:3]
    dx, dy = world[0, :2] - (x, y)
    np.testing.assert_allclose(mine[0, :2], [math.cos(heading) * dx + math.sin(heading) * dy,
                                             -math.sin(heading) * dx + math.cos(heading) * dy], atol=1e-9)  # fmt: skip
    np.testing.assert_allclose(s[79:], range_scan(s[:2], heading, base.robot_radius, base.boxes))
