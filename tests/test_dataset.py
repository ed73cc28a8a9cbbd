"""Collection (paired/unpaired, resume), the robomimic layout, and exact re-rendering."""

import json
import shutil
import types

import h5py
import numpy as np
import pytest

from mvbench.data import dataset as ds
from mvbench.data.collect import CollectConfig, collect, rerender
from mvbench.errors import MvbenchError


def _cfg(tmp_path, **kw):
    base = dict(env="MultiView-Reach-v0", episodes=2, out=str(tmp_path / "demos"), views=["front", "wrist"],
                jitter="small", env_kwargs={"max_episode_steps": 80})
    base.update(kw)
    return CollectConfig(**base)


def test_paired_layout(tmp_path):
    root = collect(_cfg(tmp_path), progress=False)
    with h5py.File(root / "demos.hdf5", "r") as f:
        assert sorted(f["data"]) == ["demo_0", "demo_1"]
        g = f["data/demo_0"]
        n = g.attrs["num_samples"]
        assert g["actions"].shape == (n, 4) and g["states"].shape[0] == n
        assert g["obs/front_image"].shape == (n, 64, 64, 3) and g["obs/wrist_image"].shape == (n, 64, 64, 3)
        assert g["cameras/front/extrinsics"].shape == (n, 4, 4)
        assert f["data"].attrs["total"] == sum(f[f"data/{k}"].attrs["num_samples"] for k in f["data"])
        assert "move the gripper" in g.attrs["instruction"]
    ep = ds.read_episode(ds.episode_path(root, 1))
    assert ep.seed == 1 and ep.success[-1]
    assert ep.view_specs["front"]["azimuth"] == -90.0 and ep.view_specs["wrist"]["body"] == "hand"
    light = ds.read_episode(ds.episode_path(root, 1), images=False)  # what policy training keeps in memory
    assert light.images == {} and len(light) == len(ep)
    np.testing.assert_array_equal(light.actions, ep.actions)
    np.testing.assert_array_equal(light.cameras["front"]["extrinsics"], ep.cameras["front"]["extrinsics"])


def test_unpaired_one_view_per_episode(tmp_path):
    root = collect(_cfg(tmp_path, mode="unpaired", episodes=4), progress=False)
    views = [ds.read_episode(ds.episode_path(root, i)).views for i in range(4)]
    assert views == [["front"], ["wrist"], ["front"], ["wrist"]]


def test_resume_loses_and_duplicates_nothing(tmp_path):
    cfg = _cfg(tmp_path, episodes=2)
    collect(cfg, progress=False)
    first = ds.read_episode(ds.episode_path(cfg.out, 1))
    mtime = ds.episode_path(cfg.out, 0).stat().st_mtime_ns
    # an interrupted write leaves only a temp file; resuming removes it and redoes that episode
    (ds.episode_path(cfg.out, 2).with_suffix(".hdf5.tmp")).write_bytes(b"partial")
    cfg.episodes = 3
    collect(cfg, progress=False)
    assert ds.finished_episodes(cfg.out) == [0, 1, 2]
    assert ds.episode_path(cfg.out, 0).stat().st_mtime_ns == mtime  # not rewritten
    assert not list((ds.Path(cfg.out) / "episodes").glob("*.tmp"))
    again = ds.read_episode(ds.episode_path(cfg.out, 1))
    assert np.array_equal(first.images["front"], again.images["front"])


def test_other_config_in_existing_dir_is_refused(tmp_path):
    collect(_cfg(tmp_path, episodes=1), progress=False)
    before = sorted(p.name for p in (tmp_path / "demos" / "episodes").iterdir())
    with pytest.raises(MvbenchError, match="different config.*jitter"):
        collect(_cfg(tmp_path, episodes=2, jitter="medium"), progress=False)
    assert sorted(p.name for p in (tmp_path / "demos" / "episodes").iterdir()) == before


@pytest.mark.parametrize("bad", [dict(env="MultiView-Nope-v0"), dict(views=["front", "back"]), dict(jitter="tiny"),
                                 dict(mode="mixed"), dict(episodes=0)])
def test_bad_input_writes_nothing(tmp_path, bad):
    with pytest.raises(MvbenchError):
        collect(_cfg(tmp_path, **bad), progress=False)
    assert not (tmp_path / "demos").exists()


def test_rerender_reproduces_original_frames_exactly(tmp_path):
    src = collect(_cfg(tmp_path, episodes=2, shake=0.5), progress=False)
    out = rerender(src, tmp_path / "again", progress=False)
    for i in (0, 1):
        a, b = ds.read_episode(ds.episode_path(src, i)), ds.read_episode(ds.episode_path(out, i))
        for v in a.views:
            assert np.array_equal(a.images[v], b.images[v]), v
            np.testing.assert_array_equal(a.cameras[v]["extrinsics"], b.cameras[v]["extrinsics"])
        np.testing.assert_array_equal(a.actions, b.actions)
    # what the re-rendering holds is keyed by content, never by where the source lies (a moved cache keeps keys)
    assert str(tmp_path) not in json.dumps(ds.load_config(out))
    moved = shutil.copytree(src, tmp_path / "moved" / "src")
    assert ds.content_key(moved) == ds.content_key(src)
    assert rerender(moved, out, progress=False) == out  # resumes into the same directory: nothing left to do


def test_rerender_from_new_viewpoints(tmp_path):
    src = collect(_cfg(tmp_path, episodes=1), progress=False)
    out = rerender(src, tmp_path / "left", views=["left", "top"], jitter="azimuth=30", progress=False)
    ep = ds.read_episode(ds.episode_path(out, 0))
    orig = ds.read_episode(ds.episode_path(src, 0))
    assert ep.views == ["left", "top"] and len(ep) == len(orig)
    np.testing.assert_allclose(ep.cameras["left"]["offset"][:, 0], 30.0)
    np.testing.assert_allclose(ep.cameras["left"]["angular_distance"], 30.0, atol=1e-6)
    assert not np.array_equal(ep.images["left"][0], ep.images["top"][0])


def test_require_disjoint_refuses_shared_env_seeds(tmp_path):
    """A held-out set whose env seeds a training set also has is refused (the ViPILA evidence leaked this way)."""
    from mvbench.data.demos import DemoData, require_disjoint
    from mvbench.errors import MvbenchError

    def data(seeds):
        return DemoData(tmp_path / f"d{seeds[0]}", [types.SimpleNamespace(seed=s) for s in seeds], {})

    require_disjoint([data([0, 1, 2]), data([3, 4])], data([1000, 1001]))
    with pytest.raises(MvbenchError, match=r"shares env seeds \[2\]"):
        require_disjoint([data([0, 1]), data([2, 3])], data([2, 1000]))


# ---------------------------------------------------------------------------- next_obs, concurrent writers
def _synthetic_episode(n=5, seed=0):
    """An episode of random arrays (no simulator): enough for the file format."""
    rng = np.random.default_rng(seed)
    cams = {"intrinsics": np.zeros((n, 3, 3)), "extrinsics": np.zeros((n, 4, 4)), "offset": np.zeros((n, 5)),
            "angular_distance": np.zeros(n)}  # fmt: skip
    return ds.Episode(
        actions=rng.normal(size=(n, 4)).astype(np.float32), rewards=np.zeros(n, np.float32),
        dones=np.eye(n, dtype=np.uint8)[-1], states=rng.normal(size=(n, 7)),
        images={"front": rng.integers(0, 255, (n, 8, 8, 3), dtype=np.uint8)},
        proprio=rng.normal(size=(n, 4)).astype(np.float32), privileged=rng.normal(size=(n, 39)),
        success=np.zeros(n, bool), cameras={"front": cams}, seed=seed, instruction="reach",
    )  # fmt: skip


@pytest.mark.parametrize("n", [1, 5])
def test_write_episode_adds_next_obs(tmp_path, n):
    """Any writer of episodes (collect, rerender, scripts) gets robomimic's next_obs: obs shifted by one, the
    last row repeated, as virtual datasets; read_episode reads the episode back unchanged."""
    ep = _synthetic_episode(n)
    ds.write_episode(ds.episode_path(tmp_path, 0), 0, ep)
    ds.write_index(tmp_path, {"env_name": "x"})
    with h5py.File(tmp_path / ds.INDEX, "r") as f:
        g = f["data/demo_0"]
        assert sorted(g["next_obs"]) == ["front_image", "privileged_state", "proprio"]
        shifted = np.concatenate([ep.images["front"][1:], ep.images["front"][-1:]])
        assert g["next_obs/front_image"].is_virtual and np.array_equal(g["next_obs/front_image"][()], shifted)
        assert np.array_equal(g["next_obs/proprio"][()], np.concatenate([ep.proprio[1:], ep.proprio[-1:]]))
    back = ds.read_episode(ds.episode_path(tmp_path, 0))
    assert np.array_equal(back.images["front"], ep.images["front"]) and np.array_equal(back.proprio, ep.proprio)


def test_prepare_dir_keeps_a_concurrent_writers_temp_file(tmp_path, monkeypatch):
    """A second process preparing the same directory (two probes sharing a cache) must not delete the temp file
    another writer is about to rename; before, prepare_dir removed every *.tmp and that writer failed."""
    import threading

    root = tmp_path / "d"
    ds.prepare_dir(root, {"a": 1})
    ready, go = threading.Event(), threading.Event()
    real_replace = ds.os.replace

    def paused_replace(src, dst):  # the writer has finished its temp file and is about to rename it
        ready.set()
        go.wait(10)
        real_replace(src, dst)

    monkeypatch.setattr(ds.os, "replace", paused_replace)
    errors = []

    def writer():
        try:
            ds.write_episode(ds.episode_path(root, 0), 0, _synthetic_episode())
        except Exception as e:  # noqa: BLE001 - reported by the assertion below
            errors.append(e)

    t = threading.Thread(target=writer)
    t.start()
    assert ready.wait(10)
    ds.prepare_dir(root, {"a": 1})  # the other process resuming into the same directory
    go.set()
    t.join(10)
    assert not errors and ds.finished_episodes(root) == [0]


def test_prepare_dir_removes_only_temp_files_of_dead_writers(tmp_path):
    import subprocess
    import sys

    root = tmp_path / "d"
    ds.prepare_dir(root, {"a": 1})
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        target = ds.episode_path(root, 3)
        target.parent.mkdir(parents=True)
        files = {name: ds.temp_path(target, pid=p.pid) for name, p in (("dead", dead), ("live", live))}
        files["index of dead"] = ds.temp_path(root / ds.INDEX, pid=dead.pid)
        files["old fixed name"] = target.with_suffix(".hdf5.tmp")  # what earlier versions wrote
        for p in files.values():
            p.write_bytes(b"partial")
        ds.prepare_dir(root, {"a": 1})
        assert {k for k, p in files.items() if p.exists()} == {"live"}
        assert ds.finished_episodes(root) == []
    finally:
        live.kill()
        live.wait()


def test_concurrent_creation_of_one_dataset_dir(tmp_path):
    """Two processes creating the same new directory: the second sees the first's config temp file, not a
    foreign directory; a different config is still refused."""
    root = tmp_path / "d"
    root.mkdir()
    ds.temp_path(root / ds.CONFIG).write_text("{}")  # the first process, between writing and renaming its config
    ds.prepare_dir(root, {"a": 1})
    assert ds.load_config(root) == {"a": 1}
    with pytest.raises(MvbenchError, match="different config"):
        ds.prepare_dir(root, {"a": 2})
