"""``mvbench sweep``: the config is refused before any work, local and Ray write the same cells, resume.

Tiny settings (1 demo, 1 episode per cell, 50 gradient steps): the numbers mean nothing, the files do.
"""

import argparse
import contextlib
import io
import json
import multiprocessing
import os
import re
import shutil
import signal
import time
from pathlib import Path

import pytest
import yaml

from mvbench.errors import MvbenchError
from mvbench.evaluation.sweep import cmd_sweep, run_sweep, run_unit
from mvbench.evaluation.sweep_config import load_sweep

ENV = "MultiView-Reach-v0"
NAN_ENCODER = f"{Path(__file__).parent / 'fakes' / 'nan_encoder.py'}:NaNEncoder"
KILLER = f"{Path(__file__).parent / 'fakes' / 'kill_after_first_cell.py'}:KillAfterFirstCell"
VOLATILE = ("date", "wall_s", "git_sha")
TINY = {"encoders": ["state", "random-cnn"], "envs": [ENV], "seeds": [0],
        "evaluations": [{"train_views": "front", "eval_views": "front"}], "demos": 1, "episodes": 1, "budget": 50}  # fmt: skip


def write_config(path: Path, **changes) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump({"out": str(path.parent / "out"), **TINY, **changes}, sort_keys=False))
    return path


def sweep_args(config, **kw) -> argparse.Namespace:
    return argparse.Namespace(**{"config": str(config), "backend": "local", "address": None, "workers": None,
                                 "dry_run": False, "cost": False, "encoders": None, **kw})  # fmt: skip


def cells(out: Path) -> dict[str, dict]:
    """cell file name -> its row without the fields that differ between two runs of the same cell."""
    return {p.name: {k: v for k, v in json.loads(p.read_text()).items() if k not in VOLATILE}
            for p in sorted((out / "cells").glob("*.json"))}  # fmt: skip


def mtimes(out: Path) -> dict[str, int]:
    return {p.name: p.stat().st_mtime_ns for p in (out / "cells").glob("*.json")}


# ------------------------------------------------------------------------------------ validation
BAD = {  # name: (config text or changes to TINY, what the one line must name)
    "unknown key": ({"seed": [0]}, "unknown key 'seed' (did you mean 'seeds'?)"),
    "unknown evaluation key": ({"evaluations": [{"eval_view": "front"}]}, "evaluations[0]: unknown key 'eval_view'"),
    "unknown encoder": ({"encoders": ["state", "stat"]}, "encoders: unknown encoder 'stat' (did you mean 'state'?)"),
    "unknown env": ({"envs": ["MultiView-Rech-v0"]}, "envs: unknown env id 'MultiView-Rech-v0'"),
    "unknown protocol": ({"protocols": ["bcc"]}, "protocols: unknown protocol 'bcc'"),
    "unknown view": ({"evaluations": [{"eval_views": "front,lefty"}]}, "unknown eval view 'lefty'"),
    "negative seed": ({"seeds": [0, -1]}, "seeds must be a list of integers >= 0, e.g. [0, 1, 2]; got -1"),
    "bool seed": ({"pretrain_seeds": [True]}, "pretrain_seeds must be a list of integers >= 0, e.g. [0, 1, 2]; got True"),
    "repeated seed": ({"seeds": [1, 1]}, "seeds repeats 1"),
    "seeds not a list": ({"seeds": "0,1"}, "seeds must be a non-empty list, e.g. [0, 1, 2]; got '0,1'"),
    "wrong type": ({"demos": "3"}, "demos must be positive (an integer >= 1), got '3'"),
    "zero episodes": ({"episodes": 0}, "episodes must be positive (an integer >= 1), got 0"),
    "unknown quality": ({"quality": "ultra"}, "unknown render quality 'ultra'"),
    "missing key": ({"envs": None}, "the key 'envs' is required"),
    "cell given twice": ({"evaluations": [{"eval_views": "front,left"}, {"eval_views": "left"}]},
                         "evaluations[0] and evaluations[1] both evaluate view set 'left'"),
    "encoder cannot do protocol": ({"protocols": ["latent-prompt"]}, "'state' is not one"),
    "default checkpoint lacks a view": ({"encoders": ["mv-mae"], "evaluations": [{"eval_views": "left"}]},
                                        "covers views front, wrist only, not 'left'"),
    "not a mapping": ("- state\n- random-cnn\n", "must be a mapping of keys"),
    "key twice": ("out: a\nencoders: [state]\nenvs: [MultiView-Reach-v0]\nseeds: [0]\nseeds: [1]\n",
                  "key 'seeds' is given twice (line 5)"),
    "bad yaml": ("out: a\nencoders: [state\n", "is not valid YAML at line"),
    "missing file": (None, "does not exist"),
    "budget not a mapping": ({"pretrain_steps": 600}, "pretrain_steps must be a mapping of encoder id to steps"),
    "budget of an unknown encoder": ({"encoders": ["state", "mae"], "pretrain_steps": {"mea": 600}},
                                     "pretrain_steps: unknown encoder 'mea' (did you mean 'mae'?)"),
    "budget of an encoder not swept": ({"encoders": ["mae"], "pretrain_steps": {"tcn": 600}},
                                       "pretrain_steps: unknown encoder 'tcn'; valid choices: mae"),
    "budget of nothing to pretrain": ({"encoders": ["state", "mae"], "pretrain_steps": {"state": 600}},
                                      "pretrain_steps: encoder 'state' has nothing to pretrain"),
    "zero budget": ({"encoders": ["mae"], "pretrain_steps": {"mae": 0}},
                    "pretrain_steps.mae must be an integer >= 1 or a list of them, e.g. 600 or [300, 600]; got 0"),
    "float budget": ({"encoders": ["mae"], "pretrain_steps": {"mae": [300, 2.5]}}, "pretrain_steps.mae must be an "
                     "integer >= 1 or a list of them, e.g. 600 or [300, 600]; got 2.5"),
    "repeated budget": ({"encoders": ["mae"], "pretrain_steps": {"mae": [300, 300]}}, "pretrain_steps.mae repeats 300"),
    "evaluation of an encoder not swept": ({"evaluations": [{"encoders": ["state", "tcn"]}]},
                                           "evaluations[0].encoders: unknown encoder 'tcn'"),
    "evaluation encoders not a list": ({"evaluations": [{"encoders": "state"}]},
                                       "evaluations[0].encoders must be a non-empty list, e.g. [state]; got 'state'"),
    "encoder in no evaluation": ({"evaluations": [{"encoders": ["state"]}]},
                                 "encoder 'random-cnn' is in no entry of evaluations"),
    "pair_seeds not a bool": ({"pair_seeds": "yes"}, "pair_seeds must be true or false; got 'yes'"),
    "pair_seeds of unequal lists": ({"pair_seeds": True, "pretrain_seeds": [0, 1], "seeds": [0]},
                                    "give as many of each; got 2 pretrain_seeds and 1 seeds"),
    "unknown split": ({"split": "val"}, "unknown split 'val'; valid choices: test, validation"),
    "evaluation of an env not swept": ({"evaluations": [{"envs": ["MultiView-Push-v0"]}]},
                                       "evaluations[0].envs: unknown env id 'MultiView-Push-v0'"),
    "env in no evaluation": ({"envs": [ENV, "MultiView-Push-v0"], "evaluations": [{"envs": [ENV]}]},
                             "env 'MultiView-Push-v0' is in no entry of evaluations"),
    "unknown condition": ({"evaluations": [{"condition": "rays"}]}, "unknown --condition 'rays'"),
    "unknown scene": ({"evaluations": [{"eval_scene": "random"}]}, "unknown --eval-scene 'random'"),
}  # fmt: skip


@pytest.mark.parametrize("case", list(BAD))
def test_bad_configs_are_refused_with_one_line_before_any_work(case, tmp_path, monkeypatch):
    monkeypatch.setenv("MVBENCH_CACHE", str(tmp_path / "cache"))
    content, expected = BAD[case]
    config = tmp_path / "sweep.yaml"
    if isinstance(content, dict):
        data = {"out": str(tmp_path / "out"), **TINY, **content}
        config.write_text(yaml.safe_dump({k: v for k, v in data.items() if v is not None}))
    elif isinstance(content, str):
        config.write_text(content.replace("out: a", f"out: {tmp_path / 'out'}"))
    with pytest.raises(MvbenchError) as err:
        cmd_sweep(sweep_args(config))
    message = str(err.value)
    assert expected in message and "\n" not in message
    assert message.startswith(f"sweep config {str(config)!r}: ")
    assert not (tmp_path / "out").exists() and not (tmp_path / "cache").exists()  # nothing written


@pytest.mark.parametrize("change, expected", [
    ({"workers": 0}, "--workers must be positive (an integer >= 1), got 0"),
    ({"address": "10.0.0.1:6379"}, "--address 10.0.0.1:6379 needs --backend ray"),
])  # fmt: skip
def test_bad_backend_options_are_refused_before_any_work(change, expected, tmp_path):
    with pytest.raises(MvbenchError, match=re.escape(expected)):
        cmd_sweep(sweep_args(write_config(tmp_path / "sweep.yaml"), **change))
    assert not (tmp_path / "out").exists()


def test_units_are_encoder_pretrain_seed_env_and_the_dry_run_writes_nothing(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("MVBENCH_CACHE", str(tmp_path / "cache"))
    config = write_config(tmp_path / "sweep.yaml", encoders=["state", "tcn"], envs=[ENV, "MultiView-ButtonPress-v0"],
                          pretrain_seeds=[0, 2], seeds=[0, 1], protocols=["bc", "diffusion"],
                          evaluations=[{"eval_views": "front,front@+30"}, {"train_views": ["front", "left"],
                                                                           "eval_views": ["right"]}])  # fmt: skip
    sweep = load_sweep(config)
    names = [u.name for u in sweep.units]
    assert names == [f"state on {ENV}", "state on MultiView-ButtonPress-v0",  # nothing to pretrain: one unit
                     f"tcn (pretrain seed 0) on {ENV}", "tcn (pretrain seed 0) on MultiView-ButtonPress-v0",
                     f"tcn (pretrain seed 2) on {ENV}", "tcn (pretrain seed 2) on MultiView-ButtonPress-v0"]  # fmt: skip
    for u in sweep.units:
        assert len(u.configs) == 4 and u.cells == (2 + 1) * 2 * 2  # (views) x policy seeds x protocols
        assert all(c.checkpoint is None and c.threads == 1 and c.out == str(tmp_path / "out") for c in u.configs)
    assert sweep.units[1].configs[3].train_views == "front,left" and sweep.units[1].configs[3].protocol == "diffusion"
    assert sweep.cells == 6 * 12
    assert cmd_sweep(sweep_args(config, dry_run=True)) == 0
    printed = capsys.readouterr().out
    assert "6 units, 72 cells" in printed and f"tcn (pretrain seed 2) on {ENV}: 12 cells" in printed
    assert not (tmp_path / "out").exists() and not (tmp_path / "cache").exists()
    # --encoders: part of the config, the same units and cells
    assert cmd_sweep(sweep_args(config, dry_run=True, encoders="tcn")) == 0
    printed = capsys.readouterr().out
    assert "4 units, 48 cells" in printed and "state on" not in printed
    with pytest.raises(MvbenchError, match=r"unknown encoder of .*'tnc' \(did you mean 'tcn'\?\); valid choices: state, tcn"):
        cmd_sweep(sweep_args(config, dry_run=True, encoders="tnc"))


def test_paired_seeds_give_run_i_pretraining_seed_i_and_policy_seed_i(tmp_path, monkeypatch):
    """pair_seeds: run i varies the pretraining seed and the policy seed together; random-cnn's initialisation
    is its pretraining seed, state (nothing random in it) varies the policy seed alone."""
    monkeypatch.setenv("MVBENCH_CACHE", str(tmp_path / "cache"))
    config = write_config(tmp_path / "sweep.yaml", encoders=["state", "random-cnn", "tcn"], pretrain_seeds=[0, 1, 2],
                          seeds=[10, 11, 12], pair_seeds=True, split="validation")  # fmt: skip
    sweep = load_sweep(config)
    got = [(u.encoder, u.pretrain_seed, u.init_seed, [c.seeds for c in u.configs]) for u in sweep.units]
    assert got == [("state", None, None, [[10, 11, 12]]),
                   ("random-cnn", None, 0, [[10]]), ("random-cnn", None, 1, [[11]]), ("random-cnn", None, 2, [[12]]),
                   ("tcn", 0, None, [[10]]), ("tcn", 1, None, [[11]]), ("tcn", 2, None, [[12]])]  # fmt: skip
    assert {c.split for u in sweep.units for c in u.configs} == {"validation"}
    assert [c.init_seed for u in sweep.units for c in u.configs if u.encoder == "random-cnn"] == [0, 1, 2]
    assert sweep.units[1].name == f"random-cnn (init seed 0) on {ENV}, policy seed 10"
    assert sweep.cells == 3 + 3 + 3
    crossed = load_sweep(write_config(tmp_path / "crossed.yaml", encoders=["state", "random-cnn", "tcn"],
                                      pretrain_seeds=[0, 1, 2], seeds=[10, 11, 12]))  # fmt: skip
    assert crossed.cells == 3 + 3 + 9  # the default crosses them; random-cnn keeps its default init


def test_an_entry_limited_to_some_envs_and_conditions_and_scenes_are_cells_of_their_own(tmp_path, monkeypatch):
    monkeypatch.setenv("MVBENCH_CACHE", str(tmp_path / "cache"))
    other = "MultiView-ButtonPress-v0"
    config = write_config(tmp_path / "sweep.yaml", encoders=["state"], envs=[ENV, other], evaluations=[
        {"envs": [ENV], "eval_views": "front"},
        {"envs": [ENV], "eval_views": "front", "condition": "extrinsics"},
        {"envs": [ENV], "eval_views": "front", "train_scene": "randomised", "eval_scene": "randomised-heldout"},
        {"envs": [other], "train_views": "right", "eval_views": "right,right@+30"}])  # fmt: skip
    sweep = load_sweep(config)
    by_env = {u.env: [(c.train_views, c.condition, c.train_scene, c.eval_scene) for c in u.configs] for u in sweep.units}
    assert by_env == {ENV: [(None, "none", "fixed", "fixed"), (None, "extrinsics", "fixed", "fixed"),
                            (None, "none", "randomised", "randomised-heldout")],  # None: the task's own
                      other: [("right", "none", "fixed", "fixed")]}  # fmt: skip
    assert sweep.cells == 3 + 2


def test_each_pretraining_budget_is_a_unit(tmp_path, monkeypatch):
    monkeypatch.setenv("MVBENCH_CACHE", str(tmp_path / "cache"))
    config = write_config(tmp_path / "sweep.yaml", encoders=["state", "tcn", "mae"], pretrain_seeds=[0, 1],
                          pretrain_steps={"tcn": [300, 600], "mae": 50})  # fmt: skip
    units = load_sweep(config).units
    assert [(u.encoder, u.pretrain_seed, u.pretrain_steps) for u in units] == [  # seed-major: see the next test
        ("state", None, None), ("tcn", 0, 300), ("tcn", 0, 600), ("mae", 0, 50), ("tcn", 1, 300), ("tcn", 1, 600),
        ("mae", 1, 50)]  # fmt: skip
    assert units[2].name == f"tcn (pretrain seed 0, 600 steps) on {ENV}"
    assert len({u.name for u in units}) == len(units)  # names are failure-log file names: one each
    assert not (tmp_path / "out").exists() and not (tmp_path / "cache").exists()


def test_units_run_pretraining_seed_by_seed(tmp_path, monkeypatch):
    """A sweep stopped part-way (it runs over days) has every encoder at the same number of pretraining seeds:
    the encoders with nothing to pretrain come first, then every pretrained encoder's units of seed 0, then of
    seed 1, in the config's order of encoders and envs."""
    monkeypatch.setenv("MVBENCH_CACHE", str(tmp_path / "cache"))
    envs = [ENV, "MultiView-ButtonPress-v0"]
    config = write_config(tmp_path / "sweep.yaml", encoders=["tcn", "state", "mae"], envs=envs, pretrain_seeds=[3, 1])
    units = load_sweep(config).units
    assert [(u.encoder, u.pretrain_seed, u.env) for u in units] == [
        ("state", None, envs[0]), ("state", None, envs[1]), ("tcn", 3, envs[0]), ("tcn", 3, envs[1]),
        ("mae", 3, envs[0]), ("mae", 3, envs[1]), ("tcn", 1, envs[0]), ("tcn", 1, envs[1]), ("mae", 1, envs[0]),
        ("mae", 1, envs[1])]  # fmt: skip


def test_the_documented_example_and_the_smoke_config_are_valid(tmp_path, monkeypatch):
    monkeypatch.setenv("MVBENCH_CACHE", str(tmp_path / "cache"))
    root = Path(__file__).resolve().parents[1]
    example = re.search(r"```yaml\n(.*?)```", (root / "docs" / "sweeps.md").read_text(), re.S).group(1)
    config = tmp_path / "example.yaml"
    config.write_text(example.replace("out: runs/my-sweep", f"out: {tmp_path / 'out'}"))
    sweep = load_sweep(config)
    assert (len(sweep.units), sweep.cells) == (14, 124)  # what docs/sweeps.md says it is
    assert {u.pretrain_steps for u in sweep.units if u.encoder == "vipila"} == {300, 600}
    smoke = load_sweep(root / "leaderboard" / "sweeps" / "smoke.yaml")
    assert [u.name for u in smoke.units] == [f"state on {ENV}", f"random-cnn on {ENV}"] and smoke.cells == 8
    assert not (tmp_path / "out").exists() and not (tmp_path / "cache").exists()


def test_an_evaluation_limited_to_some_encoders_gives_only_their_units_its_cells(tmp_path, monkeypatch):
    """The published config: mv-mae, which encodes only the views it was pretrained on, has an entry of its
    own without `left`; its cells are planned as a config of its own would plan them."""
    monkeypatch.setenv("MVBENCH_CACHE", str(tmp_path / "cache"))
    root = Path(__file__).resolve().parents[1]
    sweep = load_sweep(root / "leaderboard" / "sweeps" / "published.yaml")
    assert (len(sweep.units), sweep.cells) == (4 * 3 + 5 * 5 * 3, (4 * 3 + 4 * 5 * 3) * 6 + 5 * 3 * 5)  # mv-mae: 5 each
    for u in sweep.units:
        views = [(c.eval_views, c.eval_jitter) for c in u.configs]
        if u.encoder == "mv-mae":
            assert views == [("front,front@+10,front@+20,front@+30", "none"), ("front", "small-heldout")]
        else:
            assert views == [("front,front@+10,front@+20,front@+30,left", "none"), ("front", "small-heldout")]
    assert not (tmp_path / "out").exists() and not (tmp_path / "cache").exists()


# ------------------------------------------------------------------------------------ runs
@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory, module_cache):
    """The tiny sweep plus a unit that fails (NaN features), run with ``--backend local`` by cmd_sweep."""
    root = tmp_path_factory.mktemp("local")
    config = write_config(root / "sweep.yaml", encoders=[*TINY["encoders"], NAN_ENCODER])
    out = io.StringIO()
    with pytest.MonkeyPatch.context() as mp, contextlib.redirect_stdout(out):
        mp.setenv("MVBENCH_CACHE", str(module_cache))
        t0 = time.perf_counter()
        code = cmd_sweep(sweep_args(config, workers=2))
    print(f"local sweep: {time.perf_counter() - t0:.0f} s")
    return code, out.getvalue(), root / "out"


def test_a_failed_unit_is_reported_and_the_others_finish(local_sweep):
    code, printed, out = local_sweep
    assert code == 1  # one unit failed
    assert f"failed: {NAN_ENCODER} on {ENV}: encoder 'nan-encoder' produced non-finite (NaN or infinite)" in printed
    assert "2 of 3 units done, 1 failed; 2 of 3 cells" in printed
    assert len(cells(out)) == 2
    (log,) = (out / "failures").glob("*.txt")
    assert "Traceback" in log.read_text() and "NaN" in log.read_text()


def test_the_sweep_records_where_its_time_went(local_sweep):
    import json

    _, printed, out = local_sweep
    (line,) = (out / "sweep-cost.jsonl").read_text().splitlines()
    cost = json.loads(line)
    assert cost["units"] == 3 and cost["failed"] == 1 and cost["wall_s"] > 0 and cost["backend"] == "local"
    for stage in ("demos", "encoding", "policy training", "episodes", "episodes/render", "episodes/physics",
                  "episodes/encode", "episodes/act"):  # fmt: skip
        assert cost["stages"][stage]["calls"] > 0, stage  # summed from the worker processes
    assert "where the time went" in printed and "episodes" in printed
    # each ended unit's own stages and encoder, which sum to the line's stages
    assert len(cost["per_unit"]) == 3 and all(u["encoder"] and u["seconds"] > 0 for u in cost["per_unit"])
    assert sorted(u["cells_run"] for u in cost["per_unit"]) == [0, 1, 1]  # the failed unit wrote none
    assert sum(u["stages"]["episodes"]["s"] for u in cost["per_unit"] if "episodes" in u["stages"]) == pytest.approx(
        cost["stages"]["episodes"]["s"])


@pytest.mark.integration  # a local Ray: seconds to start
def test_ray_writes_the_cells_that_local_writes(local_sweep, tmp_path, mvbench_cache):
    import ray

    _, _, local_out = local_sweep
    config = write_config(tmp_path / "sweep.yaml", encoders=[*TINY["encoders"], NAN_ENCODER])
    t0 = time.perf_counter()
    results = run_sweep(load_sweep(config), backend="ray", workers=2, progress=False)  # a local Ray of 2 CPUs
    print(f"ray sweep: {time.perf_counter() - t0:.0f} s")
    assert not ray.is_initialized()  # the Ray it started is shut down
    assert [r.ok for r in results] == [True, True, False] and "NaN or infinite" in results[2].error
    ray_cells = cells(tmp_path / "out")
    assert len(ray_cells) == 2 and ray_cells == cells(local_out)  # same file names (cell hashes), same rows
    assert all(len(row["outcomes"]) == 1 for row in ray_cells.values())


@pytest.mark.integration  # a whole evaluate or pretraining run (6-20 s): out of the 5-minute default lane
def test_a_resumed_sweep_redoes_only_the_missing_cell(local_sweep, tmp_path, mvbench_cache):
    _, _, local_out = local_sweep
    out = tmp_path / "out"
    shutil.copytree(local_out, out)  # copy2: the cells keep their mtimes
    config = write_config(tmp_path / "sweep.yaml")  # the same units, less the failing one
    sweep = load_sweep(config)
    before = cells(out)
    lost = next(name for name, row in before.items() if row["encoder"] == "state")
    (out / "cells" / lost).unlink()  # as if the sweep had been killed before this cell was written
    kept = mtimes(out)
    results = run_sweep(sweep, workers=1, progress=False)
    assert all(r.ok for r in results) and [r.cells for r in results] == [1, 1]
    assert [r.cells_run for r in results] == [1, 0]  # what each unit computed: state's lost cell, nothing else
    assert cells(out) == before  # recomputed identically, nothing missing, nothing extra
    now = mtimes(out)
    assert {k: v for k, v in now.items() if k != lost} == kept  # the finished cell was not recomputed
    assert sorted(now) == sorted(before) and len(now) == sweep.cells


@pytest.mark.integration
def test_an_interrupted_local_sweep_ends_its_workers():
    """Ctrl-C or SIGTERM ends the units in progress at once instead of waiting (up to an hour) for them to end;
    the next run redoes them (the test above). The unit would sleep 600 s, so a close() that waited for it
    could not see its worker dead within the 300 s this allows: no timing margin to lose on a busy machine."""
    from mvbench.evaluation.sweep import _LocalBackend

    backend = _LocalBackend(1)
    running = backend.pool.submit(time.sleep, 600)
    deadline = time.monotonic() + 300
    while not running.running() and time.monotonic() < deadline:
        time.sleep(0.1)
    (worker,) = multiprocessing.active_children()
    backend.close(interrupted=True)
    # Not worker.join(): the pool's own thread reaps a dead worker too, and the loser of that race sees
    # waitpid fail and reports the worker alive until the winner has stored its exit code (CI saw this).
    while worker.is_alive() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not worker.is_alive()
    assert running.cancelled() or not running.done() or running.exception() is not None  # it never finished


@pytest.mark.integration
def test_an_interrupted_ray_sweep_cancels_its_tasks():
    """On a cluster that outlives the driver, the tasks of an interrupted sweep would run on: they are cancelled.
    The task would sleep 600 s; a cancelled one raises TaskCancelledError, an uncancelled one GetTimeoutError."""
    import ray

    from mvbench.evaluation.sweep import _RayBackend

    backend = _RayBackend(1, None)
    try:
        backend.task = ray.remote(num_cpus=1)(lambda seconds, cache: time.sleep(seconds))
        backend.submit(600, "")
        backend.started = False  # keep this Ray up after close(), to ask it about the task
        backend.close(interrupted=True)
        with pytest.raises(ray.exceptions.TaskCancelledError):
            ray.get(backend.refs[0], timeout=300)
    finally:
        ray.shutdown()


@pytest.mark.integration
def test_a_killed_worker_has_its_unit_redone_without_recomputing_its_finished_cells(tmp_path, mvbench_cache,
                                                                                   monkeypatch):  # fmt: skip
    """The worker SIGKILLs itself right after the unit's first cell is written (tests/fakes/kill_after_first_cell.py):
    a kill mid-unit, every time, whatever the machine's speed."""
    out = tmp_path / "out"
    config = write_config(tmp_path / "sweep.yaml", encoders=[KILLER], seeds=[0, 1, 2])
    sweep = load_sweep(config)
    monkeypatch.setenv("MVBENCH_TEST_KILL_AFTER_FIRST_CELL", str(out))
    (result,) = run_sweep(sweep, workers=1, progress=False)
    assert result.ok and result.cells == 3, result.error
    killed = json.loads((out / "killed.json").read_text())  # the cells there when the worker died
    assert len(killed) == 1  # killed mid-unit
    now = mtimes(out)
    assert len(now) == sweep.cells == 3
    assert all(now[k] == v for k, v in killed.items())  # finished before the kill: not recomputed
    assert all(v > max(killed.values()) for k, v in now.items() if k not in killed)  # the rest: by the redo


@pytest.mark.slow
def test_a_pretrainable_unit_evaluates_the_default_checkpoint_of_its_seed(tmp_path, mvbench_cache, tiny_demos,
                                                                         monkeypatch):  # fmt: skip
    from mvbench.train.pretrain import PretrainConfig, pretrain

    asked = []

    def fake_default_checkpoint(encoder, env, width, quality, progress, seed, steps):  # tiny, not the CPU defaults
        asked.append((encoder, env, seed, steps))
        return pretrain(PretrainConfig("mae", str(tiny_demos), str(tmp_path / f"mae-s{seed}"), steps=steps,
                                       batch_size=4, seed=seed, threads=1), progress=False)  # fmt: skip

    monkeypatch.setattr("mvbench.train.quick.default_checkpoint", fake_default_checkpoint)
    config = write_config(tmp_path / "sweep.yaml", encoders=["mae"], pretrain_seeds=[3], pretrain_steps={"mae": 2})
    (unit,) = load_sweep(config).units
    result = run_unit(unit, str(mvbench_cache))  # in this process, so that the fake is the one called
    assert result.ok and result.cells == 1, result.error
    assert asked == [("mae", ENV, 3, 2)]
    (row,) = cells(tmp_path / "out").values()
    assert row["encoder"] == "mae" and row["pretrain_seed"] == 3 and row["checkpoint"] == str(tmp_path / "mae-s3")
    assert row["pretrain_steps"] == 2  # the budget the unit asked for, as the checkpoint records it


@pytest.mark.integration  # a whole evaluate or pretraining run (6-20 s): out of the 5-minute default lane
def test_a_new_machine_given_the_kept_cells_does_not_pretrain_again(tmp_path, mvbench_cache, tiny_demos,
                                                                   monkeypatch):  # fmt: skip
    """The published sweep runs over sessions on machines that keep only the repository: its cells, not its
    checkpoints. A unit whose cells are all kept is done without pretraining; one with a cell missing pretrains
    (the same weights: the same cell hashes) and computes only that cell."""
    from mvbench.train.pretrain import PretrainConfig, pretrain
    from mvbench.train.quick import checkpoint_path

    asked = []

    def fake_default_checkpoint(encoder, env, width, quality, progress, seed, steps):  # tiny, at the cache's path
        asked.append(seed)
        out = checkpoint_path(encoder, env, width, quality, seed, steps)
        return pretrain(PretrainConfig("mae", str(tiny_demos), str(out), steps=steps, batch_size=4, seed=seed,
                                       threads=1), progress=False)  # fmt: skip

    monkeypatch.setattr("mvbench.train.quick.default_checkpoint", fake_default_checkpoint)
    config = write_config(tmp_path / "sweep.yaml", encoders=["mae"], pretrain_seeds=[3], pretrain_steps={"mae": 2},
                          evaluations=[{"train_views": "front", "eval_views": ["front", "wrist"]}])  # fmt: skip
    (unit,) = load_sweep(config).units
    assert run_unit(unit, str(mvbench_cache)).ok and asked == [3]
    before, out = cells(tmp_path / "out"), tmp_path / "out"
    assert len(before) == 2
    c = unit.configs[0]
    shutil.rmtree(checkpoint_path("mae", ENV, c.width, c.quality, 3, 2))  # the new machine: no checkpoint

    result = run_unit(unit, str(mvbench_cache))
    assert result.ok and result.cells == 2 and asked == [3]  # every cell kept: not pretrained again
    assert cells(out) == before

    gone = sorted((out / "cells").glob("*.json"))[0]
    gone.unlink()
    result = run_unit(unit, str(mvbench_cache))
    assert result.ok and result.cells == 2 and asked == [3, 3]  # a cell missing: pretrained again
    assert cells(out) == before  # same weights, so the same cell hashes; the missing cell is back


def test_an_interrupted_sweep_records_its_cost_so_far(tmp_path, monkeypatch):
    """A sweep stopped by SIGTERM (a session or a scheduler ending it) or Ctrl-C appends its wall time and the
    units that ended in it to sweep-cost.jsonl before it stops, so a sweep resumed over days keeps its cost."""
    from mvbench.evaluation import sweep as sweep_module

    config = write_config(tmp_path / "sweep.yaml")

    def stopped_after_one_unit(sweep, backend, workers, address, on_result=None):
        on_result(sweep_module.UnitResult("state on it", True, cells=1, seconds=1.0,
                                          timing={"episodes": {"s": 2.0, "calls": 1}}))  # fmt: skip
        os.kill(os.getpid(), signal.SIGTERM)  # becomes a KeyboardInterrupt in cmd_sweep
        time.sleep(5)
        raise AssertionError("SIGTERM did not interrupt the sweep")

    real_record = sweep_module.record_cost

    def record_while_signalled_again(*args, **kwargs):
        os.kill(os.getpid(), signal.SIGTERM)  # timeout(1) signals the command, then its process group: twice
        time.sleep(0.5)  # the second signal's handler runs here, before the line is written
        return real_record(*args, **kwargs)

    monkeypatch.setattr(sweep_module, "run_sweep", stopped_after_one_unit)
    monkeypatch.setattr(sweep_module, "record_cost", record_while_signalled_again)
    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(KeyboardInterrupt), contextlib.redirect_stdout(io.StringIO()):
        cmd_sweep(sweep_args(config))
    assert signal.getsignal(signal.SIGTERM) is before  # the handler is only the sweep's
    (line,) = (tmp_path / "out" / "sweep-cost.jsonl").read_text().splitlines()
    cost = json.loads(line)
    assert cost["interrupted"] is True and cost["units"] == 1 and cost["stages"]["episodes"]["s"] == 2.0
    assert cost["wall_s"] > 0


def test_sweep_cost_sums_the_runs_of_a_resumed_sweep(tmp_path, capsys):
    """`mvbench sweep CONFIG --cost` adds up the runs a sweep took (one line each in sweep-cost.jsonl), runs
    nothing, and says so when nothing is logged."""
    from mvbench.evaluation.sweep import COST_LOG

    config = write_config(tmp_path / "sweep.yaml")
    assert cmd_sweep(sweep_args(config, cost=True)) == 0
    assert capsys.readouterr().out.strip() == "no runs logged"
    runs = [{"date": "2026-12-17T07:45:00+00:00", "git_sha": "56cbd96aaaa", "config": "sweep.yaml", "workers": 2,
             "wall_s": 3600.0, "units": 3, "interrupted": True,
             "stages": {"episodes": {"s": 5000.0, "calls": 3}, "episodes/render": {"s": 3000.0, "calls": 90}}},
            {"date": "2026-12-18T07:45:00+00:00", "git_sha": "77aa00bbbbb", "config": "sweep.yaml", "workers": 2,
             "wall_s": 1800.0, "units": 2, "interrupted": False,
             "stages": {"episodes": {"s": 2000.0, "calls": 2}, "pretraining": {"s": 1000.0, "calls": 1}}}]  # fmt: skip
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / COST_LOG).write_text("".join(json.dumps(r) + "\n" for r in runs))
    assert cmd_sweep(sweep_args(config, cost=True)) == 0
    out = capsys.readouterr().out
    assert "56cbd96a" in out and "(interrupted)" in out and "77aa00bb" in out
    assert "2 runs, 5400 s (1.50 h) of wall time in all" in out
    assert re.search(r"^episodes\s+7000\.0\s+88%\s+5$", out, re.M)  # 7000 of 8000 timed seconds
    assert re.search(r"^  render\s+3000\.0", out, re.M) and re.search(r"^pretraining\s+1000\.0", out, re.M)
    assert "per encoder" not in out  # lines written before per_unit existed: no per-encoder table
    assert not (tmp_path / "out" / "cells").exists()  # nothing ran
    units = [{"unit": "tcn (pretrain seed 0) on a", "encoder": "tcn", "ok": True, "seconds": 900.0,
              "stages": {"pretraining": {"s": 600.0, "calls": 1}, "episodes": {"s": 250.0, "calls": 2},
                         "episodes/render": {"s": 100.0, "calls": 50}}},
             {"unit": "tcn (pretrain seed 1) on a", "encoder": "tcn", "ok": True, "seconds": 800.0,
              "stages": {"pretraining": {"s": 500.0, "calls": 1}}},
             {"unit": "state on a", "encoder": "state", "ok": True, "seconds": 60.0,
              "stages": {"episodes": {"s": 50.0, "calls": 1}}}]  # fmt: skip
    with open(tmp_path / "out" / COST_LOG, "a") as f:
        f.write(json.dumps({**runs[1], "units": 3, "per_unit": units}) + "\n")
    assert cmd_sweep(sweep_args(config, cost=True)) == 0
    out = capsys.readouterr().out
    assert re.search(r"^tcn\s+2\s+1700\s+1100\s+250$", out, re.M)  # pretraining first: the larger column
    assert re.search(r"^state\s+1\s+60\s+0\s+50$", out, re.M)


def test_sweep_cost_projects_the_rest_at_the_cost_per_cell_measured(tmp_path):
    """The projection prices each encoder's cells left at the worker-seconds per cell its ended units took,
    leaves out the units that computed nothing (all kept), and names the encoders it cannot price yet."""
    from mvbench.evaluation.sweep import cost_projection, format_projection

    config = write_config(tmp_path / "sweep.yaml", encoders=["state", "random-cnn", "pixels"], seeds=[0, 1, 2, 3])
    sweep = load_sweep(config)
    assert [u.cells for u in sweep.units] == [4, 4, 4]
    units = [{"encoder": "state", "seconds": 300.0, "cells": 4, "cells_run": 3},
             {"encoder": "random-cnn", "seconds": 100.0, "cells": 1, "cells_run": 1},
             {"encoder": "random-cnn", "seconds": 5.0, "cells": 1, "cells_run": 0}]  # fmt: skip
    costs = [{"wall_s": 1800.0, "per_unit": units}, {"wall_s": 3600.0}]  # an older line without per_unit
    proj = cost_projection(sweep, costs, {"state": 4, "random-cnn": 2}, workers=2)
    by = {r["encoder"]: r for r in proj["rows"]}
    assert by["state"]["left"] == 0 and by["state"]["s_per_cell"] == 100.0
    assert by["random-cnn"]["left"] == 2 and by["random-cnn"]["s_per_cell"] == 100.0
    assert by["pixels"]["s_per_cell"] is None and proj["unpriced"] == ["pixels"]
    assert proj["left_wall_s"] == 100.0 and proj["wall_so_far_s"] == 5400.0  # 2 cells x 100 s over 2 workers
    text = format_projection(proj)
    assert "1.50 h logged; the priced rest about 0.03 h more, 1.53 h in all; not yet priced: pixels (4 cells left)" in text
