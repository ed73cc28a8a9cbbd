"""The pretraining seed as the unit of replication: cells record it (and the pretraining budget), several
checkpoints or default seeds are evaluated in one command, a budget is a default checkpoint of its own, and
cells say whether their viewpoints were in the training range."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import mvbench.data.demo_sets
import mvbench.train.pretrain
import mvbench.train.quick
from mvbench.cli import main
from mvbench.errors import MvbenchError
from mvbench.evaluation.evaluate import EvalConfig, in_distribution, plan
from mvbench.evaluation.results import CELLS, read_row, read_rows
from mvbench.sim.jitter import parse_jitter
from mvbench.storage import stable_hash
from mvbench.train.pretrain import PretrainConfig, pretrain

ENV = "MultiView-Reach-v0"
TINY = ["--env", ENV, "--train-views", "front", "--eval-views", "front,front@+30", "--demos", "3", "--episodes", "1",
        "--budget", "50"]  # fmt: skip

pytestmark = pytest.mark.usefixtures("mvbench_cache")


@pytest.fixture(scope="module")
def two_seeds(tiny_demos, tmp_path_factory):
    """Two tiny MAE checkpoints of pretraining seeds 0 and 1 (3 steps each)."""
    root = tmp_path_factory.mktemp("mae")
    return [pretrain(PretrainConfig("mae", str(tiny_demos), str(root / f"s{s}"), steps=3, batch_size=4, seed=s,
                                    threads=1), progress=False) for s in (0, 1)]  # fmt: skip


@pytest.mark.integration  # a whole evaluate or pretraining run (6-20 s): out of the 5-minute default lane
def test_each_given_checkpoint_is_evaluated_and_its_cells_carry_its_seed(two_seeds, tmp_path, capsys):
    out = tmp_path / "runs"
    assert main(["evaluate", "--encoder", "mae", "--checkpoint", *map(str, two_seeds), *TINY, "--out", str(out)]) == 0
    rows = read_rows([out])
    assert sorted((r["pretrain_seed"], r["eval_view"]) for r in rows) == [
        (0, "front"), (0, "front@+30"), (1, "front"), (1, "front@+30")]  # fmt: skip
    assert len({r["weights_hash"] for r in rows}) == 2  # two pretraining seeds: two encoders' weights
    assert {r["checkpoint"] for r in rows} == {str(p) for p in two_seeds}
    assert {r["pretrain_steps"] for r in rows} == {3}  # the budget each checkpoint's config.json records
    assert "one draw" not in capsys.readouterr().out  # two pretraining seeds


@pytest.mark.integration  # a whole evaluate or pretraining run (6-20 s): out of the 5-minute default lane
def test_pretrain_seeds_pretrain_one_default_checkpoint_each(two_seeds, tmp_path, monkeypatch):
    asked = []

    def fake_default(encoder, env, width=64, quality="fast", progress=True, seed=0):
        asked.append((encoder, env, seed))
        return two_seeds[seed]

    monkeypatch.setattr(mvbench.train.quick, "default_checkpoint", fake_default)
    out = tmp_path / "runs"
    assert main(["evaluate", "--encoder", "mae", "--pretrain-seeds", "1,0", *TINY, "--out", str(out)]) == 0
    assert asked == [("mae", ENV, 1), ("mae", ENV, 0)]
    assert sorted({r["pretrain_seed"] for r in read_rows([out])}) == [0, 1]


def test_a_bad_second_checkpoint_is_refused_before_the_first_is_evaluated(two_seeds, tmp_path, capsys):
    out = tmp_path / "runs"
    rc = main(["evaluate", "--encoder", "mae", "--checkpoint", str(two_seeds[0]), str(tmp_path / "nope"), *TINY,
               "--out", str(out)])  # fmt: skip
    assert rc == 2 and "not an encoder checkpoint" in capsys.readouterr().err
    assert not (out / CELLS).exists()


@pytest.mark.integration  # a whole run (7-13 s): out of the 5-minute default lane
def test_an_encoder_without_pretraining_has_no_pretrain_seed(tmp_path, capsys):
    out = tmp_path / "runs"
    assert main(["evaluate", "--encoder", "state", *TINY, "--eval-views", "front", "--out", str(out)]) == 0
    (row,) = read_rows([out])
    assert row["pretrain_seed"] is None and row["pretrain_steps"] is None and row["in_distribution"] is True
    assert "one draw (one policy seed)" in capsys.readouterr().out  # said wherever a single draw is shown


@pytest.mark.parametrize(
    "eval_views, eval_jitter, expected",
    [
        ("front", "none", True),  # the nominal view lies inside small's +-5 deg
        ("front@+3", "none", True),  # still inside it
        ("front@+10", "none", False),
        ("front", "small-heldout", False),  # disjoint from small in every parameter
        ("front", "medium", True),  # overlaps small
        ("front@+30", "medium", False),  # azimuth +15..+45 misses small's -5..+5
        ("wrist", "none", False),  # a view the policy was not trained on
    ],
)
def test_in_distribution(eval_views, eval_jitter, expected, tmp_path):
    p = plan(EvalConfig(encoder="state", env=ENV, train_views="front", eval_views=eval_views, eval_jitter=eval_jitter,
                        out=str(tmp_path)))  # fmt: skip
    assert in_distribution(p, p.eval_sets[0]) is expected


def test_jitter_overlap():
    small, held = parse_jitter("small"), parse_jitter("small-heldout")
    assert small.overlaps(small) and not small.overlaps(held) and not held.overlaps(small)
    assert parse_jitter("none").overlaps(small) and not parse_jitter("none").shifted(10).overlaps(small)
    assert parse_jitter("azimuth=-10:-7.5|7.5:10").overlaps(parse_jitter("azimuth=9:20"))
    assert not parse_jitter("azimuth=-10:-7.5|7.5:10").overlaps(parse_jitter("azimuth=-7:7"))


def test_older_rows_are_read_with_the_new_columns_unrecorded(tmp_path):
    assert main(["evaluate", "--encoder", "state", *TINY, "--eval-views", "front", "--out", str(tmp_path)]) == 0
    (path,) = (tmp_path / CELLS).glob("*.json")
    row = json.loads(path.read_text())
    assert row["schema"] == 7 and row["cpu_model"] and row["cpu_capability"] and row["host"]["cpu_model"]
    assert (row["split"], row["conditioning"], row["train_scene"], row["eval_scene"], row["shift_range"]) == (
        "test", "none", "fixed", "fixed", "in view")  # fmt: skip
    assert row["pretrain_envs"] is None  # state has no checkpoint
    del row["pretrain_envs"]
    path.write_text(json.dumps({**row, "schema": 6}))  # as the cells written before multi-task pretraining
    assert read_row(path)["pretrain_envs"] is None
    path.write_text(json.dumps({**row, "schema": 7}))  # a current row without it is incomplete
    assert read_row(path) is None
    six = ("split", "conditioning", "train_scene", "eval_scene", "shift_range")
    for k in six:
        del row[k]
    path.write_text(json.dumps({**row, "schema": 5}))  # as the cells written before splits, conditions, scenes
    old = read_row(path)
    assert old is not None and all(old[k] is None for k in six)
    path.write_text(json.dumps({**row, "schema": 6}))  # a current row without them is incomplete
    assert read_row(path) is None
    for k in ("cpu_model", "cpu_capability"):
        del row[k]
    path.write_text(json.dumps({**row, "schema": 4}))  # as the cells written before the host was recorded
    old = read_row(path)
    assert old is not None and old["cpu_model"] is None and old["cpu_capability"] is None
    path.write_text(json.dumps({**row, "schema": 5}))  # a current row without them is incomplete
    assert read_row(path) is None
    del row["pretrain_steps"]
    path.write_text(json.dumps({**row, "schema": 3}))  # as the cells written before budgets were a column
    old = read_row(path)
    assert old is not None and old["pretrain_steps"] is None and old["in_distribution"] is True
    path.write_text(json.dumps({**row, "schema": 4}))  # a current row without it is incomplete
    assert read_row(path) is None
    for k in ("pretrain_seed", "in_distribution"):
        del row[k]
    path.write_text(json.dumps({**row, "schema": 2}))
    old = read_row(path)
    assert old is not None and old["pretrain_seed"] is None and old["in_distribution"] is None
    assert old["pretrain_steps"] is None
    path.write_text(json.dumps({**row, "schema": 3}))  # a schema-3 row without them is incomplete
    assert read_row(path) is None


@pytest.fixture
def fake_pretraining(tmp_path, monkeypatch):
    """default_checkpoint with demos and pretraining faked: the steps each pretraining was asked for, and
    the cache key of each call."""
    asked = {"steps": [], "keys": [], "demos": 0}

    def demo_set(*a, **k):
        asked["demos"] += 1
        return tmp_path / "data"

    def spy(obj, length=16):
        asked["keys"].append(obj)
        return stable_hash(obj, length)

    monkeypatch.setattr(mvbench.data.demo_sets, "demo_set", demo_set)
    monkeypatch.setattr(mvbench.train.pretrain, "pretrain", lambda cfg, progress=True: asked["steps"].append(cfg.steps)
                        or Path(cfg.out))  # fmt: skip
    monkeypatch.setattr(mvbench.train.quick, "stable_hash", spy)
    return asked


def test_a_pretraining_budget_is_a_default_checkpoint_of_its_own(fake_pretraining):
    default = mvbench.train.quick.default_checkpoint("mae", ENV, progress=False)
    budget = mvbench.train.quick.default_checkpoint("mae", ENV, progress=False, steps=600)
    seeded = mvbench.train.quick.default_checkpoint("mae", ENV, progress=False, seed=2, steps=600)
    plain, with_steps, _ = fake_pretraining["keys"]
    # without a budget: no "steps" in the key (the name of the checkpoints cached before budgets were a choice)
    assert sorted(plain) == ["data", "defaults", "dispatch", "encoder", "encoder_version", "harness_version", "init",
                             "seed", "threads"]  # fmt: skip
    assert "/" not in plain["data"] and plain["dispatch"].startswith(plain["dispatch"].split("|")[0])  # no path
    assert default.name == f"mae-{ENV}-{stable_hash(plain, 10)}"
    assert with_steps == {**plain, "steps": 600} and budget.name == f"mae-{ENV}-{stable_hash(with_steps, 10)}-n600"
    assert seeded.name.endswith("-s2-n600") and len({default, budget, seeded}) == 3
    assert fake_pretraining["steps"] == [None, 600, 600]  # None: the encoder's CPU default


@pytest.mark.parametrize("steps", [0, -5, True, 2.5, "600"])
def test_a_bad_pretraining_budget_is_refused_before_any_work(steps, fake_pretraining):
    with pytest.raises(MvbenchError, match=f"pretrain steps must be positive.*got {steps!r}"):
        mvbench.train.quick.default_checkpoint("mae", ENV, progress=False, steps=steps)
    assert fake_pretraining == {"steps": [], "keys": [], "demos": 0}


def test_a_default_checkpoints_key_holds_no_path(tmp_path, monkeypatch):
    """Moving $MVBENCH_CACHE keeps every default checkpoint's name: its key holds the demo set's config hash
    (the set's directory name), not where the set lies."""
    names = []
    for where in ("a", "b/deeper"):
        monkeypatch.setenv("MVBENCH_CACHE", str(tmp_path / where))
        path = mvbench.train.quick.checkpoint_path("mae", ENV, seed=1)
        assert path.is_relative_to(tmp_path / where)
        names.append(path.name)
    assert names[0] == names[1]
