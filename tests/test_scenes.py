"""Scene variants (``scene="fixed" | "randomised" | "randomised-heldout"``): the argument, what changes (pixels)
and what must not (the simulation, the privileged state, the expert), reproducibility per seed, held-out
ranges disjoint from training, and datasets that record and re-render their scenes."""

from __future__ import annotations

import colorsys
import json

import gymnasium as gym
import h5py
import numpy as np
import pytest
import toy_backend  # noqa: F401 - registers Toy-Reach-v0 (tests/ is on sys.path)

from mvbench.data import dataset as ds
from mvbench.data.collect import CollectConfig, collect, rerender
from mvbench.data.demo_sets import demo_set_paths
from mvbench.envs.spec import expert_for
from mvbench.errors import MvbenchError
from mvbench.sim import scenes
from mvbench.sim.scenes import RANGES, SCENES, Scene, Scenery
from mvbench.storage import stable_hash

TOY = "Toy-Reach-v0"
#: one Meta-World and one robosuite id: the two backends scenes were asked for first
BACKENDS = ["MultiView-PickPlace-v0", "MultiView-Lift-v0"]


def _episode(env, seed, steps=None):
    """Frames, privileged states, simulator states and expert actions of one expert episode."""
    obs, info = env.reset(seed=seed)
    expert, out, done, t = expert_for(env), {"pixels": [], "priv": [], "sim": [], "actions": []}, False, 0
    while not done and (steps is None or t < steps):
        action = expert(obs, info)
        for key, value in (("pixels", obs["pixels"]), ("priv", info["privileged_state"]), ("sim", info["sim_state"]),
                           ("actions", action)):  # fmt: skip
            out[key].append(value)
        obs, _, term, trunc, info = env.step(action)
        done, t = term or trunc, t + 1
    return out


# ---------------------------------------------------------------------------- the argument
@pytest.mark.parametrize("bad", ["random", "Fixed", None, 3])
def test_a_bad_scene_is_one_line_naming_the_choices(make_env, bad):
    with pytest.raises(MvbenchError, match=r"unknown scene .*; valid choices: fixed, randomised, randomised-heldout$"):
        make_env(TOY, scene=bad)


def test_a_backend_without_the_hook_has_only_the_fixed_scene(make_env, monkeypatch):
    monkeypatch.setattr(toy_backend.ToyReachEnv, "_scene_parts", lambda self: None)
    make_env(TOY, scene="fixed").reset(seed=0)
    with pytest.raises(MvbenchError, match="has only the fixed scene .*valid choices: fixed$"):
        make_env(TOY, scene="randomised")


def test_bad_scenes_are_refused_by_collect_rerender_and_demo_sets(tmp_path):
    with pytest.raises(MvbenchError, match="unknown scene 'sunny'"):
        collect(CollectConfig(env=TOY, episodes=1, out=str(tmp_path / "d"), scene="sunny"), progress=False)
    with pytest.raises(MvbenchError, match="--scene"):
        collect(CollectConfig(env=TOY, episodes=1, out=str(tmp_path / "d"), env_kwargs={"scene": "randomised"}),
                progress=False)  # fmt: skip
    assert not (tmp_path / "d").exists()
    with pytest.raises(MvbenchError, match="unknown scene 'sunny'"):
        demo_set_paths(TOY, 3, ["cam"], scene="sunny")
    src = collect(CollectConfig(env=TOY, episodes=1, out=str(tmp_path / "src"), env_kwargs={"max_episode_steps": 3}),
                  progress=False)  # fmt: skip
    with pytest.raises(MvbenchError, match="unknown scene 'sunny'"):
        rerender(src, tmp_path / "out", scene="sunny", progress=False)


# ---------------------------------------------------------------------------- fixed: nothing changes
def test_fixed_writes_nothing_into_the_model(make_env, monkeypatch):
    """``fixed`` (the default) never touches a model array, so every render is what it was before scenes."""

    def refuse(*args, **kwargs):
        raise AssertionError("a fixed scene wrote into the model")

    monkeypatch.setattr(Scenery, "apply", refuse)
    monkeypatch.setattr(Scenery, "__init__", refuse)
    env = make_env(TOY, scene="fixed")
    obs, info = env.reset(seed=1)
    obs, *_ = env.step(np.zeros(2, np.float32))
    assert info["scene"] == {"name": "fixed", "id": Scene().id, "params": {}}
    default = make_env(TOY)
    default.reset(seed=1)
    again, *_ = default.step(np.zeros(2, np.float32))
    assert np.array_equal(obs["pixels"]["cam"], again["pixels"]["cam"])


# ---------------------------------------------------------------------------- what changes, what does not
# robosuite's first env of a process costs 10-15 s (its import and numba's compilation): the integration lane
@pytest.mark.parametrize("env_id", [TOY, BACKENDS[0], pytest.param(BACKENDS[1], marks=pytest.mark.integration)])
def test_the_scene_changes_pixels_but_not_the_simulation_or_the_expert(make_env, env_id):
    # the real backends: a few expert steps, and the held-out scene on the toy only (an env build costs seconds)
    steps, views, drawn = (None, ["cam"], SCENES[1:]) if env_id == TOY else (12, ["front"], ["randomised"])
    runs = {s: _episode(make_env(env_id, views=views, scene=s), seed=4, steps=steps) for s in ["fixed", *drawn]}
    fixed = runs["fixed"]
    for s in drawn:
        for key in ("priv", "sim", "actions"):
            np.testing.assert_array_equal(np.stack(runs[s][key]), np.stack(fixed[key]), err_msg=f"{s} {key}")
        v = views[0]
        assert not np.array_equal(runs[s]["pixels"][0][v], fixed["pixels"][0][v]), s


def test_scenes_differ_across_seeds_and_repeat_for_a_seed(make_env):
    a, b = make_env(TOY, scene="randomised"), make_env(TOY, scene="randomised")
    seen = {}
    for seed in range(4):
        obs, info = a.reset(seed=seed)
        seen[info["scene"]["id"]] = obs["pixels"]["cam"]
        again, twin = b.reset(seed=seed)
        assert twin["scene"] == info["scene"] and np.array_equal(again["pixels"]["cam"], obs["pixels"]["cam"])
        assert a.unwrapped.scene_for_seed(seed) == a.unwrapped.current_scene()
        assert json.loads(json.dumps(info["scene"])) == info["scene"]  # plain JSON: a dataset stores it as it is
    assert len(seen) == 4
    # episodes after the first follow from the seed too, and the task layout is the fixed scene's
    _, first = a.reset(seed=7)
    _, second = a.reset()
    fixed_env = make_env(TOY)
    _, fixed = fixed_env.reset(seed=7)
    _, fixed2 = fixed_env.reset()
    assert second["scene"]["id"] != first["scene"]["id"]
    np.testing.assert_array_equal(second["privileged_state"], fixed2["privileged_state"])
    np.testing.assert_array_equal(first["privileged_state"], fixed["privileged_state"])


def test_info_scene_holds_what_was_drawn(make_env):
    _, info = make_env(TOY, scene="randomised").reset(seed=2)
    p = info["scene"]["params"]
    assert info["scene"]["name"] == "randomised" and set(p) >= {"table", "lights", "distractors"}
    assert "floor" not in p  # the toy names no floor: nothing is drawn for it
    assert np.allclose(colorsys.hsv_to_rgb(p["table"]["hue"], p["table"]["saturation"], p["table"]["value"]),
                       p["table"]["rgb"])  # fmt: skip
    assert info["scene"]["id"] == Scene("randomised", p).id


def test_distractors_are_drawn_but_are_not_in_the_simulation(make_env):
    env = make_env(TOY, scene="randomised")
    base = env.unwrapped
    seed = next(s for s in range(50) if base.scene_for_seed(s).params["distractors"])
    obs, info = env.reset(seed=seed)
    ngeom, nq = base.model.ngeom, base.model.nq
    bare = Scene("randomised", {**info["scene"]["params"], "distractors": []})
    base.set_scene(bare)
    without = base.render_views(base.camera_poses())["cam"]
    assert not np.array_equal(without, obs["pixels"]["cam"])
    assert (base.model.ngeom, base.model.nq) == (ngeom, nq)


def test_a_pickled_env_keeps_its_scene(make_env):
    import pickle

    env = make_env(TOY, scene="randomised").unwrapped
    env.reset(seed=3)
    env.step(np.array([0.3, -0.2], np.float32))
    twin = pickle.loads(pickle.dumps(env))
    a, b = env.step(np.array([0.1, 0.1], np.float32)), twin.step(np.array([0.1, 0.1], np.float32))
    assert a[4]["scene"] == b[4]["scene"] and np.array_equal(a[0]["pixels"]["cam"], b[0]["pixels"]["cam"])
    twin.close()


# ---------------------------------------------------------------------------- held out
def _draws(name, n=300):
    """Scenes of every backend-like part set (surfaces, three lights, distractor areas) drawn from ``name``."""
    import mujoco

    xml = """<mujoco><worldbody><light dir="0 0 -1"/><light dir="1 1 -1"/><light dir="-1 0 -0.5"/>
             <geom name="t" type="box" size="1 1 .1"/><geom name="f" type="plane" size="3 3 .1"/>
             <geom name="w" type="box" size=".1 1 1" pos="2 0 1"/></worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    sc = Scenery(model, scenes.SceneParts(table=(0,), floor=(1,), walls=(2,), free_areas=((0, 1, 0, 1, 0.1),)))
    return [sc.sample(name, np.random.default_rng(i)) for i in range(n)]


def _in(x, intervals):
    return any(lo <= x <= hi for lo, hi in intervals)


def test_heldout_scenes_are_disjoint_from_training_scenes():
    train, held = RANGES["randomised"], RANGES["randomised-heldout"]
    # the ranges themselves: no value of a drawn parameter is in both
    for field in ("hue", "light_tilt", "light_scale", "light_warmth"):
        a, b = getattr(train, field), getattr(held, field)
        assert not any(lo <= y and x <= hi for lo, hi in a for x, y in b), field
    assert not set(train.distractor_shapes) & set(held.distractor_shapes)
    # and what is drawn lies in its own ranges
    for name, r in (("randomised", train), ("randomised-heldout", held)):
        shapes = set()
        for s in _draws(name):
            p = s.params
            assert all(_in(p[k]["hue"], r.hue) for k in ("table", "floor", "walls"))
            assert all(_in(x["tilt"], r.light_tilt) and _in(x["scale"], r.light_scale)
                       and _in(x["warmth"], r.light_warmth) for x in p["lights"])  # fmt: skip
            for light in p["lights"]:  # the angle between the backend's direction and the drawn one is the tilt
                d0 = np.array([[0, 0, -1], [1, 1, -1], [-1, 0, -0.5]][light["light"]], float)
                cos = np.dot(d0 / np.linalg.norm(d0), light["dir"]) / np.linalg.norm(light["dir"])
                assert np.degrees(np.arccos(np.clip(cos, -1, 1))) == pytest.approx(light["tilt"], abs=1e-6)
                assert light["dir"][2] < 0  # still shining down
            assert all(_in(d["hue"], r.hue) for d in p["distractors"])
            shapes |= {d["shape"] for d in p["distractors"]}
        assert shapes == set(r.distractor_shapes)


def test_a_seed_draws_different_scenes_under_the_two_names(make_env):
    a = make_env(TOY, scene="randomised").unwrapped.scene_for_seed(0)
    b = make_env(TOY, scene="randomised-heldout").unwrapped.scene_for_seed(0)
    assert a.id != b.id and a.params["table"]["hue"] != b.params["table"]["hue"]


# ---------------------------------------------------------------------------- datasets
def _toy_cfg(tmp_path, name, **kw):
    return CollectConfig(env=TOY, episodes=2, out=str(tmp_path / name), env_kwargs={"max_episode_steps": 6}, **kw)


def test_a_dataset_records_its_scenes_and_rerendering_reproduces_them(tmp_path):
    src = collect(_toy_cfg(tmp_path, "src", scene="randomised"), progress=False)
    env = gym.make(TOY, scene="randomised")
    for i in (0, 1):
        ep = ds.read_episode(ds.episode_path(src, i))
        assert ep.scene == env.unwrapped.scene_for_seed(i).to_dict()
        with h5py.File(ds.episode_path(src, i), "r") as f:
            assert f[f"data/demo_{i}"].attrs["scene"] == "randomised"
    env.close()
    assert ds.read_env_args(src)["env_kwargs"]["scene"] == "randomised"
    out = rerender(src, tmp_path / "again", progress=False)
    for i in (0, 1):
        a, b = ds.read_episode(ds.episode_path(src, i)), ds.read_episode(ds.episode_path(out, i))
        assert a.scene == b.scene and np.array_equal(a.images["cam"], b.images["cam"])


def test_a_fixed_dataset_is_what_it_was_before_scenes(tmp_path):
    root = collect(_toy_cfg(tmp_path, "fixed"), progress=False)
    cfg = ds.load_config(root)
    assert "scene" not in cfg and "scene" not in ds.read_env_args(root)["env_kwargs"]
    with h5py.File(ds.episode_path(root, 0), "r") as f:
        assert not [k for k in f["data/demo_0"].attrs if k.startswith("scene")]
    assert ds.read_episode(ds.episode_path(root, 0)).scene is None


def test_rerendering_in_a_scene_is_collecting_in_it(tmp_path):
    """demo_set's path: the fixed states re-rendered in scene S are the episodes an env with scene=S records."""
    fixed = collect(_toy_cfg(tmp_path, "fixed"), progress=False)
    direct = collect(_toy_cfg(tmp_path, "direct", scene="randomised-heldout"), progress=False)
    again = rerender(fixed, tmp_path / "again", scene="randomised-heldout", progress=False)
    assert ds.load_config(again)["scene"] == "randomised-heldout"
    for i in (0, 1):
        a, b = ds.read_episode(ds.episode_path(direct, i)), ds.read_episode(ds.episode_path(again, i))
        assert a.scene == b.scene and np.array_equal(a.images["cam"], b.images["cam"])
        np.testing.assert_array_equal(a.states, b.states)
    back = rerender(direct, tmp_path / "back", scene="fixed", progress=False)  # and back to the backend's own
    f, b = ds.read_episode(ds.episode_path(fixed, 0)), ds.read_episode(ds.episode_path(back, 0))
    assert b.scene is None and np.array_equal(f.images["cam"], b.images["cam"])


def test_demo_set_keys_keep_fixed_as_it_was_and_key_other_scenes(mvbench_cache):
    from mvbench import versions

    base, root = demo_set_paths(TOY, 5, ["cam"], "small")
    # the key as it was before scenes existed, written out
    key = {"env": TOY, "episodes": 5, "seed": 0, "width": 64, "quality": "fast",
           "harness_version": versions.HARNESS_VERSION, "views": ["cam"], "jitter": "small"}  # fmt: skip
    assert root.name == f"{TOY}-5-cam-small-{stable_hash(key, 10)}"
    assert demo_set_paths(TOY, 5, ["cam"], "small", scene="fixed") == (base, root)
    r_base, r_root = demo_set_paths(TOY, 5, ["cam"], "small", scene="randomised")
    h_base, h_root = demo_set_paths(TOY, 5, ["cam"], "small", scene="randomised-heldout")
    assert r_base == h_base == base  # one set of states for every scene
    assert len({root, r_root, h_root}) == 3 and "randomised" in r_root.name
