"""Task admission: the rule, the config's checks, and the visibility test on cameras known to see or not."""

import numpy as np
import pytest
import yaml

from mvbench.diagnostics import admission
from mvbench.diagnostics.visibility import DEPTH_TOLERANCE_M, seen, visibility
from mvbench.errors import MvbenchError
from mvbench.evaluation.closed_loop import eval_seeds


def test_the_rule_names_every_reason():
    assert admission.admit(1.0, 0.8, 0.0, 1.0) == (True, "")
    ok, reason = admission.admit(0.85, 0.5, 0.5, 0.2)
    assert not ok
    for part in ("state 0.85 < 0.9", "pixels 0.50 < 0.7", "blind 0.50 > 0.15", "seen in 20% < 90%"):
        assert part in reason
    assert admission.admit(0.9, 0.7, 0.15, 0.9)[0]  # the thresholds are inclusive


def test_a_point_behind_something_is_not_seen():
    K = np.array([[32.0, 0, 32], [0, 32, 32], [0, 0, 1]])
    E = np.eye(4)  # camera at the origin looking along +z
    depth = np.full((64, 64), 2.0)
    point = np.array([0.0, 0.0, 1.5])
    assert seen(point, {"intrinsics": K, "extrinsics": E}, depth)  # the surface is behind the point
    depth[30:35, 30:35] = 1.5 - 2 * DEPTH_TOLERANCE_M  # something in front of it
    assert not seen(point, {"intrinsics": K, "extrinsics": E}, depth)
    assert not seen(np.array([5.0, 0.0, 1.5]), {"intrinsics": K, "extrinsics": E}, np.full((64, 64), 9.0))  # outside
    assert not seen(np.array([0.0, 0.0, -1.0]), {"intrinsics": K, "extrinsics": E}, np.full((64, 64), 9.0))  # behind


def test_the_button_is_hidden_from_front_and_seen_from_right():
    """ButtonPress's button faces the robot: from `front` its box hides it, from `right` it is in plain view."""
    seeds = eval_seeds(0, 4, "validation")
    assert visibility("MultiView-ButtonPress-v0", "front", seeds) == {"object": 0.0}
    assert visibility("MultiView-ButtonPress-v0", "right", seeds) == {"object": 1.0}
    assert visibility("MultiView-PickPlace-v0", "front", seeds) == {"object": 1.0, "goal": 1.0}


def test_an_arm_in_the_way_at_reset_moves_aside_and_a_wall_does_not():
    """Seen within the expert's first steps (VISIBILITY_VERSION 2): FetchPush's gripper hides the target at the reset
    of validation episode 6 and moves aside; Push-v0's front retaining wall hides its goal throughout episode 14,
    and Push-v1's higher orbit views see over it."""
    fetch = [20_000_006]
    assert visibility("MultiView-FetchPush-v0", "front", fetch, steps=0)["goal"] == 0.0
    assert visibility("MultiView-FetchPush-v0", "front", fetch)["goal"] == 1.0
    assert visibility("MultiView-Push-v0", "front", [20_000_014])["goal"] == 0.0
    assert visibility("MultiView-Push-v1", "front", [20_000_014])["goal"] == 1.0


def write(tmp_path, **changes):
    data = {"out": str(tmp_path / "out"), "tasks": [{"env": "MultiView-Reach-v0", "demos": 3}], **changes}
    path = tmp_path / "tasks.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize("changes, message", [
    ({"split": "val"}, "unknown split 'val'"),
    ({"sedes": [0]}, "unknown key 'sedes' (did you mean 'seeds'?)"),
    ({"tasks": [{"env": "MultiView-Rech-v0"}]}, "tasks[0]: unknown env id 'MultiView-Rech-v0'"),
    ({"tasks": [{"env": "MultiView-Reach-v0", "demo": 3}]}, "tasks[0]: unknown key 'demo'"),
    ({"tasks": [{"env": "MultiView-Reach-v0", "train_views": "lefty"}]}, "unknown train view 'lefty'"),
    ({"tasks": [{"env": "MultiView-Reach-v0"}, {"env": "MultiView-Reach-v0"}]}, "tasks[1] repeats"),
    ({"seeds": [0, 0]}, "seeds repeats seed 0"),
    ({"episodes": 0}, "episodes must be positive"),
])  # fmt: skip
def test_bad_configs_are_one_line_naming_the_key(tmp_path, changes, message):
    path = write(tmp_path, **changes)
    with pytest.raises(MvbenchError) as err:
        admission.load_config(path)
    assert message in str(err.value) and "\n" not in str(err.value)
    assert str(err.value).startswith(f"tasks config {str(path)!r}: ")
    assert not (tmp_path / "out").exists()


def test_the_shipped_config_is_valid_and_plans_validation_cells():
    cfg = admission.load_config("leaderboard/tasks.yaml")
    assert cfg.split == "validation" and len(cfg.seeds) >= 3
    from mvbench.envs.registry import TASKS

    manipulation = {e for e, s in TASKS.items() if s.backend in ("metaworld", "robosuite", "fetch")}
    assert {c.env for c in cfg.tasks} == manipulation  # every manipulation env is a candidate


@pytest.mark.integration  # six BC policies at the default budget: minutes
def test_a_tiny_admission_run_writes_the_table(tmp_path, mvbench_cache):
    path = write(tmp_path, seeds=[0, 1], episodes=2, visibility_episodes=2)
    cfg = admission.load_config(path)
    rows = admission.measure(cfg, workers=1, progress=False)
    assert {e for _, e in rows} == {"state", "pixels", "blind"}
    assert all(r["split"] == "validation" for rs in rows.values() for r in rs)
    records = admission.table(cfg, rows)
    paths = admission.write_table(records, tmp_path / "lb", cfg)
    import pandas as pd

    df = pd.read_csv(paths[0])
    assert list(df.columns) == list(admission.FIELDS) and len(df) == 1
    assert df.loc[0, "visible_points"] == "front: goal 1.00"
    assert "Task admission" in paths[1].read_text()
    again = admission.measure(cfg, workers=1, progress=False)  # resumes: the same cells, nothing recomputed
    assert {k: [r["cell_hash"] for r in v] for k, v in again.items()} == {k: [r["cell_hash"] for r in v]
                                                                          for k, v in rows.items()}  # fmt: skip


def test_a_dead_worker_is_one_line_saying_the_cells_are_kept(tmp_path, monkeypatch):
    from concurrent.futures import Future
    from concurrent.futures.process import BrokenProcessPool

    class DeadPool:  # every job's worker was killed, as the OOM killer does
        def __init__(self, *args, **kwargs):
            pass

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

        def submit(self, *args):
            fut = Future()
            fut.set_exception(BrokenProcessPool("A process in the process pool was terminated abruptly"))
            return fut

    monkeypatch.setattr(admission, "ProcessPoolExecutor", DeadPool)
    cfg = admission.load_config(write(tmp_path))
    with pytest.raises(MvbenchError) as err:
        admission.measure(cfg, workers=2, progress=False)
    assert "a worker died while computing state on MultiView-Reach-v0 from front, 3 demos" in str(err.value)
    assert "run the same command again" in str(err.value) and "\n" not in str(err.value)
