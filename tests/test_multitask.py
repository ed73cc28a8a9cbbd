"""Multi-task pretraining: one checkpoint pretrained on several tasks' demos (``--dataset A,B``, ``--pretrain-envs``,
a sweep's ``pretrain_on: all``), keyed by every dataset, recorded in its rows, and refused where it cannot be."""

import json

import numpy as np
import pytest
import yaml

from mvbench.data.collect import CollectConfig, collect
from mvbench.data.demos import DemoData
from mvbench.errors import MvbenchError
from mvbench.evaluation.evaluate import pretrain_envs
from mvbench.evaluation.sweep_config import load_sweep
from mvbench.train.pretrain import PretrainConfig, dataset_key, pretrain
from mvbench.train.quick import checkpoint_path

REACH, PICK = "MultiView-Reach-v0", "MultiView-PickPlace-v0"


@pytest.fixture(scope="module")
def pick_demos(tmp_path_factory):
    """Two paired PickPlace episodes (front + wrist): a second task with Reach's image size and action space."""
    root = tmp_path_factory.mktemp("demos") / "pick"
    collect(CollectConfig(env=PICK, episodes=2, out=str(root), views=["front", "wrist"], jitter="small"),
            progress=False)  # fmt: skip
    return root


def test_several_datasets_load_as_one_in_order(tiny_demos, pick_demos):
    one, two = DemoData.load(tiny_demos), DemoData.load(pick_demos)
    both = DemoData.load([tiny_demos, pick_demos])
    assert len(both.episodes) == len(one.episodes) + len(two.episodes) == 6
    np.testing.assert_array_equal(both.episodes[4].actions, two.episodes[0].actions)
    assert both.config["env"] is None and both.config["envs"] == [REACH, PICK]
    assert DemoData.load([tiny_demos]).config["env"] == REACH  # one in a list is that one


def test_actions_of_fewer_dimensions_are_padded_with_zeros(tiny_demos):
    """robosuite's arm takes 7-d actions, Meta-World's and Fetch's 4-d: one multi-task set pads to the widest."""
    import dataclasses

    reach = DemoData.load(tiny_demos)
    arm = DemoData(reach.root, [dataclasses.replace(ep, actions=np.ones((len(ep), 7), np.float32))
                                for ep in reach.episodes], {**reach.config, "env": "MultiView-Lift-v0"})  # fmt: skip
    both = DemoData._merge([reach, arm])
    assert both.action_dim == 7 and both.config["action_dims"] == [4, 7]
    np.testing.assert_array_equal(both.episodes[0].actions[:, :4], reach.episodes[0].actions)
    assert not both.episodes[0].actions[:, 4:].any() and both.episodes[4].actions.all()


def test_datasets_of_another_image_size_are_refused(tiny_demos, tmp_path):
    small = collect(CollectConfig(env=REACH, episodes=1, out=str(tmp_path / "s"), views=["front", "wrist"], width=32,
                                  height=32), progress=False)  # fmt: skip
    with pytest.raises(MvbenchError, match="image size"):
        DemoData.load([tiny_demos, small])


def test_a_multi_task_run_is_keyed_by_every_dataset_and_records_its_envs(tiny_demos, pick_demos, tmp_path):
    data = f"{tiny_demos},{pick_demos}"
    assert dataset_key(data) == f"{dataset_key(str(tiny_demos))}+{dataset_key(str(pick_demos))}"
    assert dataset_key(f"{pick_demos},{tiny_demos}") != dataset_key(data)  # the order is the episodes' order
    out = pretrain(PretrainConfig("mae", data, str(tmp_path / "mae"), steps=3, batch_size=4), progress=False)
    training = json.loads((out / "config.json").read_text())["training"]
    assert training["envs"] == [REACH, PICK] and training["episodes"] == 6 and training["env"] is None
    assert pretrain_envs(str(out)) == f"{REACH}+{PICK}"  # the rows' pretrain_envs column
    single = pretrain(PretrainConfig("mae", str(tiny_demos), str(tmp_path / "one"), steps=3, batch_size=4),
                      progress=False)  # fmt: skip
    assert pretrain_envs(str(single)) == REACH and pretrain_envs(None) is None


@pytest.mark.parametrize("dataset, match", [(",", "empty entry"), ("{a},{a}", "repeats")])
def test_bad_dataset_lists_are_one_line(tiny_demos, tmp_path, dataset, match):
    with pytest.raises(MvbenchError, match=match):
        pretrain(PretrainConfig("mae", dataset.format(a=tiny_demos), str(tmp_path / "x"), steps=1), progress=False)
    assert not (tmp_path / "x").exists()


def test_an_encoder_that_cannot_pretrain_on_several_tasks_says_why(tiny_demos, pick_demos, tmp_path, monkeypatch):
    from mvbench.encoders.mae import MAEEncoder

    monkeypatch.setattr(MAEEncoder, "multi_task", False)  # a method whose target is one task's
    monkeypatch.setattr(MAEEncoder, "multi_task_note", "target is one task's thing")
    with pytest.raises(MvbenchError, match="one task's demos.*one task's thing"):
        pretrain(PretrainConfig("mae", f"{tiny_demos},{pick_demos}", str(tmp_path / "x"), steps=1), progress=False)
    with pytest.raises(MvbenchError, match="one task's demos"):
        checkpoint_path("mae", [REACH, PICK])
    assert not (tmp_path / "x").exists()


def test_supervised_state_pretrains_on_several_tasks_with_a_head_slot_each(tiny_demos, pick_demos, tmp_path):
    from mvbench.encoders.weights import load_encoder, read_config

    out = pretrain(PretrainConfig("supervised-state", f"{tiny_demos},{pick_demos}", str(tmp_path / "sup"), steps=2,
                                  batch_size=4), progress=False)  # fmt: skip
    assert read_config(out)["config"]["task_dims"] == [39, 39] and read_config(out)["config"]["state_dim"] == 78
    enc = load_encoder(out).freeze()
    assert enc.task_dims == (39, 39) and checkpoint_path("supervised-state", [REACH, PICK]).name.startswith(
        "supervised-state-multitask2-")


def test_default_checkpoint_names(tmp_path, monkeypatch):
    """One env keeps the name it always had; several name one multi-task checkpoint, their order part of it."""
    monkeypatch.setenv("MVBENCH_CACHE", str(tmp_path))
    assert checkpoint_path("tcn", REACH) == checkpoint_path("tcn", [REACH])
    multi = checkpoint_path("tcn", [REACH, PICK], seed=2)
    assert multi.name.startswith("tcn-multitask2-") and multi.name.endswith("-s2")
    assert multi != checkpoint_path("tcn", [PICK, REACH], seed=2)
    with pytest.raises(MvbenchError, match="repeat"):
        checkpoint_path("tcn", [REACH, REACH])
    with pytest.raises(MvbenchError, match="env id 'Nope'"):
        checkpoint_path("tcn", [REACH, "Nope"])


def _sweep(tmp_path, **changes):
    config = {"out": str(tmp_path / "out"), "encoders": ["state", "tcn", "supervised-state"], "envs": [REACH, PICK],
              "pretrain_seeds": [0, 1], "seeds": [0, 1], "pair_seeds": True, "demos": 2, "episodes": 2,
              "budget": 5, "evaluations": [{"eval_views": "front"}], **changes}  # fmt: skip
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump(config, sort_keys=False))
    return load_sweep(path)


def test_a_sweep_pretrained_on_all_tasks_has_one_unit_per_checkpoint(tmp_path, monkeypatch):
    monkeypatch.setenv("MVBENCH_CACHE", str(tmp_path / "cache"))
    per_task, multi = _sweep(tmp_path), _sweep(tmp_path, pretrain_on="all")
    assert per_task.cells == multi.cells
    tcn = [u for u in multi.units if u.encoder == "tcn"]
    assert [(u.pretrain_seed, u.env, u.pretrain_envs) for u in tcn] == [(0, "all", (REACH, PICK)),
                                                                         (1, "all", (REACH, PICK))]
    assert [c.env for c in tcn[0].configs] == [REACH, PICK] and tcn[0].configs[0].seeds == [0]
    assert tcn[1].name == "tcn (pretrain seed 1) on 2 tasks (pretrained on all), policy seed 1"
    sup = [u for u in multi.units if u.encoder == "supervised-state"]  # a head slot per task: one unit per seed
    assert [(u.env, u.pretrain_envs) for u in sup] == [("all", (REACH, PICK)), ("all", (REACH, PICK))]
    kept = _sweep(tmp_path, pretrain_on="all", pretrain_per_task=["supervised-state"])  # the per-task positive control
    assert kept.cells == multi.cells and [u.pretrain_envs for u in kept.units if u.encoder == "tcn"] == [(REACH, PICK)] * 2
    assert [(u.env, u.pretrain_envs) for u in kept.units if u.encoder == "supervised-state"] == [
        (REACH, None), (PICK, None), (REACH, None), (PICK, None)]
    for bad, match in ((["state"], "pretrain_per_task.*'state'; valid choices: supervised-state, tcn"), ("tcn", "must be a list")):
        with pytest.raises(MvbenchError, match=match):
            _sweep(tmp_path, pretrain_on="all", pretrain_per_task=bad)
    assert [u.pretrain_on for u in per_task.units if u.encoder == "tcn"] == [REACH, PICK, REACH, PICK]
    with pytest.raises(MvbenchError, match="pretrain_on 'both'.*all, per-task"):
        _sweep(tmp_path, pretrain_on="both")
    assert not (tmp_path / "out").exists()


def test_units_submitted_together_start_on_different_tasks(tmp_path, monkeypatch):
    from mvbench.evaluation.sweep import staggered

    monkeypatch.setenv("MVBENCH_CACHE", str(tmp_path / "cache"))
    tcn = [u for u in _sweep(tmp_path, pretrain_on="all").units if u.encoder == "tcn"][0]
    assert [c.env for c in staggered(tcn, 0).configs] == [REACH, PICK]
    assert [c.env for c in staggered(tcn, 1).configs] == [PICK, REACH]
    assert sorted(map(repr, staggered(tcn, 3).configs)) == sorted(map(repr, tcn.configs))  # the same work
    one_env = [u for u in _sweep(tmp_path).units if u.encoder == "tcn"][0]
    assert staggered(one_env, 1) is one_env


def test_a_unit_does_its_other_envs_first_while_another_worker_makes_a_demo_set(tmp_path, monkeypatch):
    from mvbench.data.demo_sets import demo_set_busy, demo_set_paths
    from mvbench.evaluation import evaluate as evaluate_mod
    from mvbench.evaluation import sweep
    from mvbench.storage import file_lock
    from mvbench.train import quick

    monkeypatch.setenv("MVBENCH_CACHE", str(tmp_path / "cache"))
    base, _ = demo_set_paths(REACH, 2, ["front"], "small")
    assert not demo_set_busy(REACH, 2, ["front"], "small")
    with file_lock(base.with_suffix(".lock")):  # as another process collecting Reach's demos would
        assert demo_set_busy(REACH, 2, ["front"], "small") and not demo_set_busy(PICK, 2, ["front"], "small")
        tcn = [u for u in _sweep(tmp_path, pretrain_on="all").units if u.encoder == "tcn"][0]
        done = []
        monkeypatch.setattr(quick, "default_checkpoint", lambda *a, **k: tmp_path / "ckpt")
        monkeypatch.setattr(evaluate_mod, "evaluate", lambda cfg, progress: done.append(cfg.env) or [{}])
        result = sweep.run_unit(tcn, str(tmp_path / "cache"))
    assert result.ok and result.cells == 2 and done == [PICK, REACH]  # Reach's, busy, after Pick's


def test_each_env_may_have_its_own_demo_count(tmp_path, monkeypatch):
    """The admitted tasks need their own demo counts (leaderboard/tasks.md): ``demos`` may map env to count."""
    monkeypatch.setenv("MVBENCH_CACHE", str(tmp_path / "cache"))
    sweep = _sweep(tmp_path, demos={PICK: 7, "default": 3}, pretrain_on="all")
    demos = {(c.encoder, c.env): c.demos for u in sweep.units for c in u.configs}
    assert demos == {(e, env): 7 if env == PICK else 3 for e in ("state", "tcn", "supervised-state") for env in (REACH, PICK)}
    with pytest.raises(MvbenchError, match="demos gives no count for 'MultiView-PickPlace-v0'"):
        _sweep(tmp_path, demos={REACH: 3})
    with pytest.raises(MvbenchError, match="demos: unknown env id 'Nope'"):
        _sweep(tmp_path, demos={"Nope": 3, "default": 2})
    with pytest.raises(MvbenchError, match="demos.default"):
        _sweep(tmp_path, demos={"default": 0})
