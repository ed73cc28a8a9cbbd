"""robomimic 0.3.0 reads ``mvbench collect``'s datasets as they are: obs, actions and ``next_obs``.

robomimic is not an mvbench dependency (its own dependencies pull torchvision and egl_probe), so CI
installs it by hand; without it these tests fail (never skip) and say how to install it.
"""

import shutil

import h5py
import numpy as np
import pytest

from mvbench.data import dataset as ds
from mvbench.data.collect import CollectConfig, collect

INSTALL = "pip install --no-deps robomimic==0.3.0 termcolor"
VIEWS = ["front", "wrist"]
IMAGE_KEYS = [f"{v}_image" for v in VIEWS]
OBS_KEYS = [*IMAGE_KEYS, "proprio"]


@pytest.fixture(scope="module")
def robomimic_dataset():
    """robomimic's SequenceDataset class, told which of mvbench's obs keys are images and which low-dim."""
    try:
        import robomimic.utils.dataset as rm_dataset
        import robomimic.utils.obs_utils as obs_utils
    except ImportError as e:
        pytest.fail(f"robomimic is needed for this test ({e}); install it with: {INSTALL}", pytrace=False)
    obs_utils.initialize_obs_utils_with_obs_specs({"obs": {"rgb": IMAGE_KEYS, "low_dim": ["proprio"]}})
    return rm_dataset.SequenceDataset


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    """Two short paired episodes of Reach at 32x32."""
    root = tmp_path_factory.mktemp("robomimic") / "reach"
    collect(CollectConfig(env="MultiView-Reach-v0", episodes=2, out=str(root), views=VIEWS, width=32, height=32,
                          env_kwargs={"max_episode_steps": 30}), progress=False)  # fmt: skip
    return root


def _load(SequenceDataset, root, load_next_obs, cache_mode="low_dim"):
    return SequenceDataset(hdf5_path=str(root / ds.INDEX), obs_keys=OBS_KEYS, dataset_keys=["actions", "rewards", "dones"],
                           load_next_obs=load_next_obs, hdf5_cache_mode=cache_mode)  # fmt: skip


def _check(data, root, load_next_obs):
    """Every sample of ``data`` is the stored row, and its next_obs the following row (the last repeats)."""
    episodes = dict(ds.iter_episodes(root))
    assert len(data) == sum(len(ep) for ep in episodes.values())
    k = 0
    for i, ep in episodes.items():
        n = len(ep)
        for t in range(n):
            s = data[k]
            k += 1
            assert s["actions"].shape == (1, 4) and np.array_equal(s["actions"][0], ep.actions[t])
            for key in IMAGE_KEYS:
                assert s["obs"][key].shape == (1, 32, 32, 3) and s["obs"][key].dtype == np.uint8
            assert np.array_equal(s["obs"]["front_image"][0], ep.images["front"][t])
            assert np.array_equal(s["obs"]["proprio"][0], ep.proprio[t])
            if not load_next_obs:
                assert "next_obs" not in s
                continue
            nxt = min(t + 1, n - 1)
            for v in VIEWS:
                assert np.array_equal(s["next_obs"][f"{v}_image"][0], ep.images[v][nxt]), (i, t, v)
            assert np.array_equal(s["next_obs"]["proprio"][0], ep.proprio[nxt]), (i, t)


@pytest.mark.parametrize("load_next_obs", [False, True])
def test_sequence_dataset_reads_collected_demos(robomimic_dataset, demos, load_next_obs):
    _check(_load(robomimic_dataset, demos, load_next_obs), demos, load_next_obs)


def test_next_obs_is_obs_shifted_by_one_without_copies(demos):
    """next_obs is virtual (rows of obs/, in the same file: '.'), so frames are not stored twice."""
    with h5py.File(demos / ds.INDEX, "r") as f:
        for name in f["data"]:
            g = f["data"][name]
            n = int(g.attrs["num_samples"])
            assert sorted(g["next_obs"]) == sorted(g["obs"])
            for key in g["obs"]:
                nxt = g["next_obs"][key]
                assert nxt.is_virtual and {s.file_name for s in nxt.virtual_sources()} == {"."}
                assert nxt.shape == g["obs"][key].shape and nxt.dtype == g["obs"][key].dtype
                obs = g["obs"][key][()]
                assert np.array_equal(nxt[()], np.concatenate([obs[1:], obs[n - 1 :]])), (name, key)


def test_moved_and_copied_dataset_still_reads(robomimic_dataset, demos, tmp_path, monkeypatch):
    """The links are relative ('.' for next_obs, relative paths for the episode files): a moved or copied
    directory reads the same, from any working directory."""
    copy = tmp_path / "copy"
    shutil.copytree(demos, copy)
    moved = tmp_path / "elsewhere" / "moved"
    moved.parent.mkdir()
    shutil.move(str(copy), str(moved))
    monkeypatch.chdir(tmp_path / "elsewhere")
    away = demos.with_name("away")
    demos.rename(away)  # so that nothing can still be read through a path to the original
    try:
        _check(_load(robomimic_dataset, moved, True, cache_mode=None), moved, True)
    finally:
        away.rename(demos)
