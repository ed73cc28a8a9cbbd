"""Bad input, everywhere a user can give it: one line, a non-zero exit, no traceback, nothing written.

Every subcommand is run in-process with the bad values a user would try (unknown names, zero,
negative and absurd numbers, inverted or absurd jitter ranges, missing, corrupt or foreign files)
from an empty working directory with an empty ``MVBENCH_CACHE``. Each must be refused in
validation, before any work: one ``mvbench: error:`` line naming the bad value, exit status 2, and
no new file or directory anywhere (not even a lock file or an empty ``--out``). Then the Python
API: ``gymnasium.make`` keyword arguments, ``reset(options=...)`` and ``step`` with a bad action.
The whole module runs in seconds: nothing here may start collecting, rendering a rollout or training.
"""

from __future__ import annotations

import json
import pickle
import re
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from mvbench.cli import main
from mvbench.errors import MvbenchError

ENV = "MultiView-Reach-v0"


# ------------------------------------------------------------------------------------ fixtures
def _fake_dataset(root: Path, steps: int = 3) -> Path:
    """A tiny dataset in mvbench's layout, written directly (no env, no rendering)."""
    from mvbench.data import dataset as ds

    config = {"env": ENV, "views": ["front"], "jitter": "none", "mode": "paired", "seed": 0, "width": 64,
              "height": 64, "quality": "fast", "shake": 0.0, "env_kwargs": {}}  # fmt: skip
    root.mkdir(parents=True)
    (root / ds.CONFIG).write_text(json.dumps(config))
    ep = ds.Episode(actions=np.zeros((steps, 4), np.float32), rewards=np.zeros(steps, np.float32),
                    dones=np.zeros(steps, np.uint8), states=np.zeros((steps, 10)),
                    images={"front": np.zeros((steps, 64, 64, 3), np.uint8)}, proprio=np.zeros((steps, 4), np.float32),
                    success=np.zeros(steps, bool), cameras={"front": {"offset": np.zeros((steps, 5))}}, seed=0,
                    instruction="reach", privileged=np.zeros((steps, 39)))  # fmt: skip
    ds.write_episode(ds.episode_path(root, 0), 0, ep)
    ds.write_index(root, {"env_name": ENV, "env_kwargs": {}})
    return root


@pytest.fixture(scope="module")
def fx(tmp_path_factory) -> Path:
    """Inputs the battery points at (read-only: each test checks that nothing under it changed)."""
    from mvbench.data import dataset as ds

    fx = tmp_path_factory.mktemp("fx")
    (fx / "afile").write_text("not a directory")
    (fx / "notadataset").mkdir()
    (fx / "notadataset" / "notes.txt").write_text("hello")
    _fake_dataset(fx / "fake")
    trunc = _fake_dataset(fx / "trunc")
    episode = ds.episode_path(trunc, 0)
    episode.write_bytes(episode.read_bytes()[:2000])  # a copy that stopped half-way
    _fake_dataset(fx / "badcfg")
    (fx / "badcfg" / ds.CONFIG).write_text("{not json")
    (fx / "res" / "cells").mkdir(parents=True)
    (fx / "res" / "cells" / "0123abcd.json").write_text('{"env": "MultiView-Reach-v0", "succ')  # truncated by hand
    # a checkpoint whose weights file is a pickle under the safetensors name
    (fx / "ckpt").mkdir()
    (fx / "ckpt" / "model.safetensors").write_bytes(pickle.dumps({"weights": [1, 2, 3]}))
    (fx / "ckpt" / "config.json").write_text(json.dumps({"id": "mae", "config": {}, "views": None, "image_size": 64,
                                                         "weights_hash": "0" * 64}))  # fmt: skip
    # a checkpoint directory whose config.json is not JSON
    (fx / "badckpt").mkdir()
    (fx / "badckpt" / "model.safetensors").write_bytes(b"")
    (fx / "badckpt" / "config.json").write_text("{oops")
    return fx


def _tree(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


# ------------------------------------------------------------------------------------ the CLI battery
# (argv, words the one error line must contain); FX is the fixture directory, O a fresh path in the cwd.
CASES = [
    # argparse itself: one line too
    (["ls", "foo"], ["'foo'", "envs"]),
    (["nope"], ["'nope'", "evaluate"]),
    (["render", "--width", "abc"], ["--width", "'abc'"]),
    # render
    (["render", "--env", "MultiView-Nope-v0", "--out", "x.png"], ["MultiView-Nope-v0", "MultiView-PickPlace-v0"]),
    (["render", "--views", "front,back", "--out", "x.png"], ["'back'", "wrist"]),
    (["render", "--views", "", "--out", "x.png"], ["at least one view", "front"]),
    (["render", "--views", "front,front", "--out", "x.png"], ["unique", "front"]),
    (["render", "--width", "0", "--out", "x.png"], ["width", "got 0"]),
    (["render", "--height", "-3", "--out", "x.png"], ["height", "got -3"]),
    (["render", "--width", "100000", "--out", "x.png"], ["width", "100000", "2048"]),
    (["render", "--steps", "0", "--out", "x.png"], ["--steps", "got 0"]),
    (["render", "--steps", "-1", "--out", "x.png"], ["--steps", "got -1"]),
    (["render", "--seed", "-1", "--out", "x.png"], ["--seed", "got -1"]),
    (["render", "--quality", "ultra", "--out", "x.png"], ["'ultra'", "fast"]),
    (["render", "--jitter", "huge", "--out", "x.png"], ["'huge'", "small"]),
    (["render", "--jitter", "azimuth=5:-5", "--out", "x.png"], ["azimuth", "min > max"]),
    (["render", "--jitter", "azimuth=-1000:1000", "--out", "x.png"], ["azimuth", "-1000", "360"]),
    (["render", "--jitter", "elevation=-200:200", "--out", "x.png"], ["elevation", "200", "90"]),
    (["render", "--jitter", "distance=20:30", "--out", "x.png"], ["distance", "30", "10"]),
    (["render", "--jitter", "azimuth=abc", "--out", "x.png"], ["'abc'", "not a number"]),
    (["render", "--jitter", "azimuth=nan", "--out", "x.png"], ["azimuth", "nan", "not finite"]),
    (["render", "--jitter", "azimth=1:2", "--out", "x.png"], ["'azimth'", "azimuth"]),
    (["render", "--jitter", "fovy=150", "--out", "x.png"], ["fovy", "(0, 180)"]),
    (["render", "--out", "x.bmp"], ["x.bmp", ".png"]),
    (["render", "--out", "x.png", "--video", "x.avi"], ["x.avi", ".mp4"]),
    (["render", "--out", "FX/afile/x.png"], ["FX/afile", "is a file"]),
    (["render", "--out", "FX/notadataset"], ["FX/notadataset", "is a directory"]),
    # bench
    (["bench", "--steps", "0"], ["--steps", "got 0"]),
    (["bench", "--baseline-steps", "0"], ["--baseline-steps", "got 0"]),
    (["bench", "--rounds", "0"], ["--rounds", "got 0"]),
    (["bench", "--rounds", "-2"], ["--rounds", "got -2"]),
    (["bench", "--seed", "-1"], ["--seed", "got -1"]),
    (["bench", "--threads", "0"], ["render_threads", "got 0"]),
    (["bench", "--views", "nope"], ["'nope'", "front"]),
    (["bench", "--width", "0"], ["width", "got 0"]),
    (["bench", "--json", "FX/notadataset"], ["--json", "FX/notadataset", "directory"]),
    # bench-encoders
    (["bench-encoders", "--encoders", "random-cn"], ["'random-cn'", "random-cnn"]),
    (["bench-encoders", "--batch", "0"], ["--batch", "got 0"]),
    (["bench-encoders", "--batch", "-1"], ["--batch", "got -1"]),
    (["bench-encoders", "--batch", "100000000"], ["--batch", "100000000"]),
    (["bench-encoders", "--repeats", "0"], ["--repeats", "got 0"]),
    (["bench-encoders", "--device", "bogus"], ["'bogus'", "cpu"]),
    (["bench-encoders", "--json", "FX/notadataset"], ["--json", "FX/notadataset"]),
    # collect
    (["collect", "--env", "Nope", "--out", "O"], ["'Nope'", ENV]),
    (["collect", "--episodes", "0", "--out", "O"], ["--episodes", "got 0"]),
    (["collect", "--episodes", "-2", "--out", "O"], ["--episodes", "got -2"]),
    (["collect", "--seed", "-1", "--out", "O"], ["--seed", "got -1"]),
    (["collect", "--mode", "mixed", "--out", "O"], ["'mixed'", "paired"]),
    (["collect", "--shake", "-1", "--out", "O"], ["shake", "-1"]),
    (["collect", "--shake", "nan", "--out", "O"], ["shake", "nan"]),
    (["collect", "--views", "back", "--out", "O"], ["'back'", "wrist"]),
    (["collect", "--width", "0", "--out", "O"], ["width", "got 0"]),
    (["collect", "--quality", "ultra", "--out", "O"], ["'ultra'", "full"]),
    (["collect", "--jitter", "distance=-3:0", "--out", "O"], ["distance", "<= 0"]),
    (["collect", "--jitter", "roll=400", "--out", "O"], ["roll", "400", "360"]),
    (["collect", "--out", "FX/afile"], ["FX/afile", "is a file"]),
    (["collect", "--out", "FX/notadataset"], ["FX/notadataset", "not an mvbench dataset"]),
    # rerender
    (["rerender", "--dataset", "FX/nope", "--out", "O"], ["FX/nope", "not an mvbench dataset"]),
    (["rerender", "--dataset", "FX/notadataset", "--out", "O"], ["FX/notadataset", "not an mvbench dataset"]),
    (["rerender", "--dataset", "FX/trunc", "--out", "O"], ["demo_00000.hdf5", "truncated"]),
    (["rerender", "--dataset", "FX/badcfg", "--out", "O"], ["FX/badcfg/config.json", "not valid JSON"]),
    (["rerender", "--dataset", "FX/ckpt", "--out", "O"], ["FX/ckpt", "'env'", "not written by mvbench collect"]),
    (["rerender", "--dataset", "FX/fake", "--out", "O", "--views", "back"], ["'back'", "wrist"]),
    (["rerender", "--dataset", "FX/fake", "--out", "O", "--jitter", "huge"], ["'huge'", "small"]),
    (["rerender", "--dataset", "FX/fake", "--out", "O", "--seed", "-1"], ["--seed", "got -1"]),
    (["rerender", "--dataset", "FX/fake", "--out", "FX/afile"], ["FX/afile", "is a file"]),
    (["rerender", "--dataset", "FX/fake", "--out", "FX/fake", "--views", "front"], ["FX/fake", "--dataset itself"]),
    # pretrain
    (["pretrain", "--encoder", "mea", "--dataset", "FX/fake", "--out", "O"], ["'mea'", "mae"]),
    (["pretrain", "--encoder", "random-cnn", "--dataset", "FX/fake", "--out", "O"], ["'random-cnn'", "mae"]),
    (["pretrain", "--encoder", "mae", "--dataset", "FX/fake", "--out", "O", "--threads", "0"], ["--threads", "got 0"]),
    (["pretrain", "--encoder", "mae", "--dataset", "FX/nope", "--out", "O"], ["FX/nope", "not an mvbench dataset"]),
    (["pretrain", "--encoder", "mae", "--dataset", "FX/notadataset", "--out", "O"], ["FX/notadataset", "dataset"]),
    (["pretrain", "--encoder", "mae", "--dataset", "FX/trunc", "--out", "O"], ["demo_00000.hdf5", "truncated"]),
    (["pretrain", "--encoder", "mae", "--dataset", "FX/badcfg", "--out", "O"], ["FX/badcfg/config.json", "JSON"]),
    (["pretrain", "--encoder", "mae", "--dataset", "FX/fake", "--out", "O", "--checkpoint-every", "0"],
     ["--checkpoint-every", "got 0"]),
    (["pretrain", "--encoder", "mae", "--dataset", "FX/fake", "--out", "O", "--checkpoint-every", "-5"],
     ["--checkpoint-every", "got -5"]),
    (["pretrain", "--encoder", "mae", "--dataset", "FX/fake", "--out", "O", "--steps", "0"], ["--steps", "got 0"]),
    (["pretrain", "--encoder", "mae", "--dataset", "FX/fake", "--out", "O", "--batch-size", "0"],
     ["--batch-size", "got 0"]),
    (["pretrain", "--encoder", "mae", "--dataset", "FX/fake", "--out", "O", "--lr", "0"], ["--lr", "got 0"]),
    (["pretrain", "--encoder", "mae", "--dataset", "FX/fake", "--out", "O", "--lr", "-1"], ["--lr", "got -1"]),
    (["pretrain", "--encoder", "mae", "--dataset", "FX/fake", "--out", "O", "--lr", "nan"], ["--lr", "nan"]),
    (["pretrain", "--encoder", "mae", "--dataset", "FX/fake", "--out", "O", "--lr", "inf"], ["--lr", "inf"]),
    (["pretrain", "--encoder", "mae", "--dataset", "FX/fake", "--out", "O", "--seed", "-1"], ["--seed", "got -1"]),
    (["pretrain", "--encoder", "mae", "--dataset", "FX/fake", "--out", "O", "--device", "tpu"], ["'tpu'", "cpu"]),
    (["pretrain", "--encoder", "mae", "--dataset", "FX/fake", "--out", "O", "--preset", "huge"], ["'huge'", "gpu"]),
    (["pretrain", "--encoder", "mae", "--dataset", "FX/fake", "--out", "O", "--set", "detph=4"], ["'detph'", "depth"]),
    (["pretrain", "--encoder", "mae", "--dataset", "FX/fake", "--out", "O", "--set", "depth"], ["'depth'", "KEY=VALUE"]),
    (["pretrain", "--encoder", "mae", "--dataset", "FX/fake", "--out", "O", "--set", "heads=3"], ["heads=3", "'mae'"]),
    (["pretrain", "--encoder", "mae", "--dataset", "FX/fake", "--out", "FX/afile"], ["FX/afile", "is a file"]),
    # evaluate: every check in plan(), before a default checkpoint is pretrained or a demo collected
    (["evaluate", "--encoder", "random-cn"], ["'random-cn'", "random-cnn"]),
    (["evaluate", "--encoder", "random-cnn", "--env", "Nope"], ["'Nope'", ENV]),
    (["evaluate", "--encoder", "random-cnn", "--eval-views", "front,back"], ["'back'", "wrist"]),
    (["evaluate", "--encoder", "random-cnn", "--eval-views", "front,front"], ["'front'", "twice"]),
    (["evaluate", "--encoder", "random-cnn", "--eval-views", "front@+10,front@10"], ["'front@+10'", "twice"]),
    (["evaluate", "--encoder", "random-cnn", "--train-views", "front,front"], ["'front'", "twice"]),
    (["evaluate", "--encoder", "random-cnn", "--eval-views", "front@+1000"], ["front@+1000", "360"]),
    (["evaluate", "--encoder", "random-cnn", "--eval-views", "front@+358", "--eval-jitter", "small"], ["363", "360"]),
    (["evaluate", "--encoder", "random-cnn", "--seeds", "0,0"], ["--seeds", "seed 0", "once"]),
    (["evaluate", "--encoder", "random-cnn", "--seeds", "0,1,1"], ["--seeds", "seed 1", "once"]),
    (["evaluate", "--encoder", "random-cnn", "--seeds", "-1"], ["--seeds", "got -1"]),
    (["evaluate", "--encoder", "random-cnn", "--seeds", "a"], ["--seeds", "'a'"]),
    (["evaluate", "--encoder", "random-cnn", "--seeds", ""], ["--seeds", "at least one"]),
    (["evaluate", "--encoder", "random-cnn", "--protocol", "dagger"], ["'dagger'", "bc"]),
    (["evaluate", "--encoder", "random-cnn", "--demos", "0"], ["--demos", "got 0"]),
    (["evaluate", "--encoder", "random-cnn", "--episodes", "-1"], ["--episodes", "got -1"]),
    (["evaluate", "--encoder", "random-cnn", "--threads", "0"], ["--threads", "got 0"]),
    (["evaluate", "--encoder", "random-cnn", "--budget", "0"], ["--budget", "got 0"]),
    (["evaluate", "--encoder", "random-cnn", "--curve", "-1"], ["--curve", "-1"]),
    (["evaluate", "--encoder", "random-cnn", "--width", "0"], ["--width", "got 0"]),
    (["evaluate", "--encoder", "random-cnn", "--width", "48"], ["48px", "64"]),
    (["evaluate", "--encoder", "random-cnn", "--quality", "ultra"], ["'ultra'", "fast"]),
    (["evaluate", "--encoder", "random-cnn", "--train-jitter", "huge"], ["'huge'", "small"]),
    (["evaluate", "--encoder", "random-cnn", "--eval-jitter", "azimuth=5:-5"], ["azimuth", "min > max"]),
    (["evaluate", "--encoder", "random-cnn", "--protocol", "latent-prompt"], ["'random-cnn'", "latent-action"]),
    (["evaluate", "--encoder", "vipila", "--protocol", "latent-prompt", "--prompt-k", "0"], ["prompt-k", "0"]),
    (["evaluate", "--encoder", "random-cnn", "--out", "FX/afile"], ["FX/afile", "is a file"]),
    (["evaluate", "--encoder", "mv-mae", "--eval-views", "left"], ["'mv-mae'", "'left'", "front, wrist"]),
    (["evaluate", "--encoder", "mae", "--width", "96"], ["'mae'", "96px", "64"]),
    (["evaluate", "--encoder", "mae", "--checkpoint", "FX/nope"], ["FX/nope", "not an encoder checkpoint"]),
    (["evaluate", "--encoder", "random-cnn", "--checkpoint", "FX/ckpt"], ["'mae'", "'random-cnn'"]),
    (["evaluate", "--encoder", "mae", "--checkpoint", "FX/ckpt"], ["FX/ckpt/model.safetensors", "safetensors"]),
    (["evaluate", "--encoder", "mae", "--checkpoint", "FX/badckpt"], ["FX/badckpt/config.json", "JSON"]),
    (["evaluate", "--encoder", "random-cnn", "--pretrain-seeds", "0,1"], ["--pretrain-seeds", "'random-cnn'", "nothing"]),
    (["evaluate", "--encoder", "mae", "--pretrain-seeds", "0,0"], ["--pretrain-seeds", "seed 0", "once"]),
    (["evaluate", "--encoder", "mae", "--pretrain-seeds", "-1"], ["--pretrain-seeds", "got -1"]),
    (["evaluate", "--encoder", "mae", "--pretrain-seeds", "x"], ["--pretrain-seeds", "'x'"]),
    (["evaluate", "--encoder", "mae", "--pretrain-seeds", ""], ["--pretrain-seeds", "at least one"]),
    (["evaluate", "--encoder", "mae", "--pretrain-seeds", "1", "--checkpoint", "FX/ckpt"], ["--pretrain-seeds", "not both"]),
    (["evaluate", "--encoder", "mae", "--checkpoint", "FX/ckpt", "FX/ckpt"], ["--checkpoint", "repeats", "FX/ckpt"]),
    (["evaluate", "--encoder", "mae", "--pretrain-seeds", "2", "--width", "96"], ["'mae'", "96px"]),
    # probe: its checks, the encoder's views, the seed and --json before a default checkpoint is pretrained
    (["probe", "--encoder", "random-cn"], ["'random-cn'", "random-cnn"]),
    (["probe", "--encoder", "random-cnn", "--env", "Nope"], ["'Nope'", ENV]),
    (["probe", "--encoder", "random-cnn", "--views", "back"], ["'back'", "wrist"]),
    (["probe", "--encoder", "random-cnn", "--episodes", "0"], ["--episodes", "got 0"]),
    (["probe", "--encoder", "random-cnn", "--frames", "0"], ["--frames", "got 0"]),
    (["probe", "--encoder", "random-cnn", "--seed", "-1"], ["--seed", "got -1"]),
    (["probe", "--encoder", "random-cnn", "--jitter", "huge"], ["'huge'", "small"]),
    (["probe", "--encoder", "random-cnn", "--json", "FX/notadataset"], ["--json", "FX/notadataset"]),
    (["probe", "--encoder", "mv-mae", "--views", "front,left"], ["'mv-mae'", "'left'"]),
    # leaderboard
    (["leaderboard", "FX/nope"], ["FX/nope", "does not exist"]),
    (["leaderboard", "FX/afile"], ["FX/afile", "does not exist"]),
    (["leaderboard", "FX/notadataset"], ["FX/notadataset", "no finished result cells"]),
    (["leaderboard", "FX/res"], ["FX/res/cells/0123abcd.json", "not readable JSON"]),
    (["leaderboard", "FX/res", "--out", "FX/afile"], ["FX/afile", "is a file"]),
    (["leaderboard", "FX/res", "--name", "../x"], ["'../x'", "plain file name"]),
]


def _id(case) -> str:
    return " ".join(a or "''" for a in case[0])[:70]


@pytest.mark.parametrize("argv, words", CASES, ids=[_id(c) for c in CASES])
def test_bad_cli_input_is_one_line_and_leaves_nothing(argv, words, fx, tmp_path, monkeypatch, capsys):
    cwd, cache = tmp_path / "cwd", tmp_path / "cache"
    cwd.mkdir()
    cache.mkdir()
    monkeypatch.chdir(cwd)
    monkeypatch.setenv("MVBENCH_CACHE", str(cache))
    fixtures = _tree(fx)

    def sub(text: str) -> str:
        return str(cwd / "o") if text == "O" else text.replace("FX", str(fx))

    rc = main([sub(a) for a in argv])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2, err
    assert "Traceback" not in err
    assert len(lines) == 1 and lines[0].startswith("mvbench: error: "), err
    for w in words:
        assert sub(w) in lines[0], (w, lines[0])
    assert _tree(cwd) == [] and _tree(cache) == [], "bad input left files behind"
    assert _tree(fx) == fixtures


def test_help_is_not_an_error(capsys):
    assert main(["evaluate", "--help"]) == 0
    assert "--eval-views" in capsys.readouterr().out


# ------------------------------------------------------------------------------------ the Python API
@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"views": ["back"]}, ["'back'", "wrist"]),
        ({"views": []}, ["at least one view"]),
        ({"views": "front,back"}, ["'back'"]),
        ({"views": [7]}, ["7", "name or a dict"]),
        ({"views": [{"azimuth": 10}]}, ["'name'"]),
        ({"views": [{"name": "side", "kind": "fisheye"}]}, ["'fisheye'", "orbit"]),
        ({"views": [{"name": "side", "azimth": 10}]}, ["'azimth'", "azimuth"]),
        ({"views": [{"name": "side", "azimuth": "abc"}]}, ["azimuth", "'abc'"]),
        ({"views": [{"name": "side", "distance": float("nan")}]}, ["distance", "nan"]),
        ({"views": [{"name": "side", "lookat": [0, 1]}]}, ["lookat", "[0, 1]"]),
        ({"views": [{"name": "side", "fovy": 190}]}, ["fovy", "190"]),
        ({"width": 0}, ["width", "got 0"]),
        ({"height": -4}, ["height", "got -4"]),
        ({"width": 64.5}, ["width", "64.5"]),
        ({"width": "64"}, ["width", "'64'"]),
        ({"width": 100000}, ["width", "100000", "2048"]),
        ({"quality": "ultra"}, ["'ultra'", "fast"]),
        ({"jitter": "huge"}, ["'huge'", "small"]),
        ({"jitter": "azimuth=10:-10"}, ["azimuth", "min > max"]),
        ({"jitter": {"azimuth": [10, -10]}}, ["azimuth", "min > max"]),
        ({"jitter": {"azimuth": "abc"}}, ["'azimuth'", "'abc'"]),
        ({"jitter": {"azimuth": [1, 2, 3]}}, ["'azimuth'", "[1, 2, 3]"]),
        ({"jitter": {"azimth": [1, 2]}}, ["'azimth'", "azimuth"]),
        ({"jitter": {"azimuth": [-720, 720]}}, ["azimuth", "720", "360"]),
        ({"jitter": {"front": "huge"}}, ["'huge'"]),
        ({"jitter": 3}, ["jitter", "3"]),
        ({"jitter": "fovy=-60:0"}, ["fovy", "(0, 180)"]),
        ({"shake": -1}, ["shake", "-1"]),
        ({"shake": "a"}, ["shake", "'a'"]),
        ({"render_threads": 0}, ["render_threads", "0"]),
        ({"render_mode": "video"}, ["'video'", "rgb_array"]),
    ],
    ids=lambda v: str(v)[:40] if isinstance(v, dict) else None,
)
def test_bad_make_kwargs_are_one_clear_error(kwargs, words):
    kwargs = {"views": ["front"], **kwargs}
    with pytest.raises(MvbenchError) as err:
        gym.make(ENV, **kwargs)
    msg = str(err.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg, (w, msg)


def test_zero_horizon_is_refused_not_replaced_by_the_default():
    from mvbench.envs.metaworld.env import MultiViewMetaWorldEnv

    with pytest.raises(MvbenchError, match="max_episode_steps must be a positive integer or None, got 0"):
        MultiViewMetaWorldEnv("reach-v3", views=["front"], max_episode_steps=0)


@pytest.fixture(scope="module")
def env():
    e = gym.make(ENV, views=["front"])
    # gymnasium's passive env checker records the first reset's result; if that reset raises, the next
    # step fails inside the checker (TypeError). Start past it, as a user's first good reset does.
    e.reset(seed=0)
    yield e
    e.close()


@pytest.mark.parametrize(
    "options, words",
    [
        ({"offest": {}}, ["'offest'", "offsets"]),
        ("front", ["'front'", "dict"]),
        ({"offsets": ["front"]}, ["['front']", "dict"]),
        ({"offsets": {"back": {}}}, ["'back'", "front"]),
        ({"offsets": {"front": 30}}, ["'front'", "30"]),
        ({"offsets": {"front": {"azimth": 30}}}, ["'azimth'", "azimuth"]),
        ({"offsets": {"front": {"azimuth": "abc"}}}, ["azimuth", "'abc'"]),
        ({"offsets": {"front": {"azimuth": float("nan")}}}, ["azimuth", "nan"]),
        ({"offsets": {"front": {"azimuth": float("inf")}}}, ["azimuth", "inf"]),
        ({"offsets": {"front": {"distance": -5}}}, ["distance", "-5", "<= 0"]),
        ({"offsets": {"front": {"fovy": 150}}}, ["fovy", "(0, 180)"]),
    ],
    ids=lambda v: str(v)[:40] if not isinstance(v, list) else None,
)
def test_bad_reset_options_are_refused_before_the_episode_starts(env, options, words):
    with pytest.raises(MvbenchError) as err:
        env.reset(seed=1, options=options)
    for w in words:
        assert w in str(err.value), (w, str(err.value))
    obs, _ = env.reset(seed=0, options={"offsets": {"front": {"azimuth": 5}}})  # still usable
    assert obs["pixels"]["front"].shape == (64, 64, 3)


@pytest.mark.parametrize(
    "action, words",
    [
        (np.full(4, np.nan, np.float32), ["finite", "nan"]),
        (np.array([np.inf, 0, 0, 0]), ["finite", "inf"]),
        ([0.0, 0.0, 0.0], ["(4,)", "(3,)"]),
        (np.zeros((1, 4)), ["(4,)", "(1, 4)"]),
        ("left", ["4 numbers", "'left'"]),
        (None, ["(4,)", "()"]),
    ],
    ids=["nan", "inf", "short", "batched", "string", "none"],
)
def test_bad_actions_are_refused_with_a_message(env, action, words):
    env.reset(seed=0)
    with pytest.raises(MvbenchError) as err:
        env.step(action)
    for w in words:
        assert w in str(err.value), (w, str(err.value))
    obs, *_ = env.step(np.zeros(4, np.float32))  # the episode goes on
    assert np.isfinite(obs["state"]).all()


def test_out_of_range_actions_are_clipped_not_refused(env):
    env.reset(seed=0)
    obs, reward, *_ = env.step(np.full(4, 5.0, np.float32))
    assert np.isfinite(obs["state"]).all() and np.isfinite(reward)


# ------------------------------------------------------------------------------------ library configs
def test_pretrain_config_is_checked_before_the_dataset_is_read(fx, tmp_path):
    from mvbench.train.pretrain import PretrainConfig, pretrain

    for change, message in [({"checkpoint_every": 0}, "--checkpoint-every"), ({"steps": 2.5}, "--steps"),
                            ({"batch_size": True}, "--batch-size"), ({"lr": float("inf")}, "--lr")]:  # fmt: skip
        cfg = PretrainConfig(encoder="mae", dataset=str(fx / "trunc"), out=str(tmp_path / "o"), **change)
        with pytest.raises(MvbenchError, match=re.escape(message)):
            pretrain(cfg, progress=False)
    assert not (tmp_path / "o").exists()


def test_default_checkpoint_views_are_what_the_plan_checks():
    """plan() checks MV-MAE's views against its constructor's default; the default checkpoint is
    pretrained on PRETRAIN_VIEWS, so the two must stay the same set."""
    from mvbench.encoders.registry import encoder_class
    from mvbench.evaluation.frozen import declared_input
    from mvbench.train.quick import PRETRAIN_VIEWS

    views, size = declared_input(encoder_class("mv-mae"))
    assert set(views) == set(PRETRAIN_VIEWS) and size is None  # its own from_demos: size known after pretraining
    assert declared_input(encoder_class("mae")) == (None, 64)
    assert declared_input(encoder_class("random-cnn")) == (None, 64)


def test_bench_config_is_checked_before_an_env_is_made():
    from mvbench.diagnostics.bench import BenchConfig, run_bench

    for change in ({"steps": 0}, {"rounds": 0}, {"baseline_steps": -1}, {"seed": -3}):
        with pytest.raises(MvbenchError, match="must be"):
            run_bench(BenchConfig(**change), log=lambda *_: None)
