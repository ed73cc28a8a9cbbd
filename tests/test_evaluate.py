"""The evaluation harness on tiny budgets: cells, result files, resume, concurrency, bad input."""

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from mvbench.errors import MvbenchError
from mvbench.evaluation.evaluate import EvalConfig, evaluate, plan
from mvbench.evaluation.results import CELLS, ROW_FIELDS, read_rows
from mvbench.versions import HARNESS_VERSION

ENV = "MultiView-Reach-v0"
FAKES = Path(__file__).parent / "fakes"
VOLATILE = ("date", "wall_s", "git_sha")


pytestmark = pytest.mark.usefixtures("mvbench_cache")


@pytest.fixture
def cache(module_cache):
    return module_cache


def tiny(out, **kw) -> EvalConfig:
    base = dict(encoder="state", env=ENV, train_views="front", eval_views="front,front@+30", demos=3, episodes=2,
                budget=200, out=str(out))  # fmt: skip
    return EvalConfig(**{**base, **kw})


def stable(row):
    return {k: v for k, v in row.items() if k not in VOLATILE}


def test_rows_have_every_field_and_an_honest_interval(tmp_path):
    from mvbench.encoders.baselines import StateEncoder
    from mvbench.evaluation.policies.bc import BCPolicy
    from mvbench.versions import code_version

    rows = evaluate(tiny(tmp_path), progress=False)
    assert [r["eval_view"] for r in rows] == ["front", "front@+30"]
    for r in rows:
        assert all(k in r for k in ROW_FIELDS)
        assert r["n"] == 2 and 0 <= r["successes"] <= 2 and r["success"] == r["successes"] / 2
        assert 0 <= r["ci_low"] <= r["success"] <= r["ci_high"] <= 1 and r["ci_high"] - r["ci_low"] > 0.3
        assert r["env_version"] == "v0" and len(r["weights_hash"]) == 64 and r["protocol"] == "bc"
        assert (r["width"], r["quality"], r["harness_version"]) == (64, "fast", HARNESS_VERSION)
        assert r["encoder_version"] == code_version(StateEncoder) and r["policy_version"] == code_version(BCPolicy)
        assert r["encoder_version"].startswith("StateEncoder=") and ",FrozenEncoder=" in r["encoder_version"]
    assert rows[0]["shift_deg"] == pytest.approx(0, abs=1e-6)
    assert rows[1]["shift_deg"] == pytest.approx(30, abs=0.01) and rows[1]["azimuth_offset"] == 30
    assert len(list((tmp_path / CELLS).glob("*.json"))) == 2


def test_same_seed_same_rows_and_rerun_skips_finished_cells(tmp_path, monkeypatch):
    a = evaluate(tiny(tmp_path / "a", encoder="pixels"), progress=False)
    b = evaluate(tiny(tmp_path / "b", encoder="pixels"), progress=False)
    assert [stable(r) for r in a] == [stable(r) for r in b]
    files = sorted((tmp_path / "a" / CELLS).glob("*.json"))
    before = {f: f.stat().st_mtime_ns for f in files}

    def recomputed(*args, **kwargs):
        raise AssertionError("a finished cell was recomputed")

    for name in ("demo_set", "run_episodes", "trained_policy"):  # nothing recomputed: no demos, training, rollouts
        monkeypatch.setattr(f"mvbench.evaluation.evaluate.{name}", recomputed)
    again = evaluate(tiny(tmp_path / "a", encoder="pixels"), progress=False)
    assert {f: f.stat().st_mtime_ns for f in files} == before and again == a


@pytest.mark.integration  # a whole evaluate or pretraining run (6-20 s): out of the 5-minute default lane
def test_seeds_are_separate_cells_with_separate_policies(tmp_path):
    rows = evaluate(tiny(tmp_path, seeds=[0, 1], eval_views="front"), progress=False)
    assert [r["seed"] for r in rows] == [0, 1]
    assert len({r["cell_hash"] for r in rows}) == 2
    assert len(list((tmp_path / "policies").glob("*.safetensors"))) == 2
    assert rows[0]["outcomes"][0]["seed"] != rows[1]["outcomes"][0]["seed"]  # different eval episodes


@pytest.mark.integration  # a whole evaluate or pretraining run (6-20 s): out of the 5-minute default lane
def test_the_validation_split_is_other_episodes_and_another_cell(tmp_path):
    """A validation cell runs on episodes no test cell has and has a hash of its own; the test split's hash is
    what it was before splits existed (the identity has no ``split`` key)."""
    test = evaluate(tiny(tmp_path, eval_views="front"), progress=False)[0]
    val = evaluate(tiny(tmp_path, eval_views="front", split="validation"), progress=False)[0]
    assert (test["split"], val["split"]) == ("test", "validation")
    assert "split" not in test["config"] and val["config"]["split"] == "validation"
    assert test["cell_hash"] != val["cell_hash"]
    assert not {o["seed"] for o in test["outcomes"]} & {o["seed"] for o in val["outcomes"]}
    assert len(list((tmp_path / "policies").glob("*.safetensors"))) == 1  # one policy, evaluated twice


@pytest.mark.integration  # a whole evaluate or pretraining run (6-20 s): out of the 5-minute default lane
def test_init_seed_seeds_random_cnn_and_is_its_pretraining_seed(tmp_path):
    rows = {s: evaluate(tiny(tmp_path, encoder="random-cnn", eval_views="front", init_seed=s), progress=False)[0]
            for s in (None, 0, 3)}  # fmt: skip
    assert rows[None]["cell_hash"] == rows[0]["cell_hash"]  # 0 is the class's default: the same weights
    assert rows[3]["weights_hash"] != rows[0]["weights_hash"] and rows[3]["pretrain_seed"] == 3
    assert rows[None]["pretrain_seed"] is None


@pytest.mark.parametrize("train_jitter, eval_view, eval_jitter, expected", [
    ("small", "front", "none", "in view"),
    ("small", "front@+10", "none", "extrapolation"),
    ("small", "front", "small-heldout", "extrapolation"),
    ("large", "front@+30", "none", "interpolation"),
    ("large", "front", "small-heldout", "interpolation"),
    ("large", "left", "none", "extrapolation"),   # 60 degrees away; large covers +-45
    ("medium", "front@+10", "none", "interpolation"),
    ("medium", "front@+30", "none", "extrapolation"),
])  # fmt: skip
def test_shift_range_says_interpolation_inside_the_training_range(tmp_path, train_jitter, eval_view, eval_jitter,
                                                                   expected):  # fmt: skip
    from mvbench.evaluation.closed_loop import parse_view_set, view_shift
    from mvbench.evaluation.evaluate import shift_range

    p = plan(tiny(tmp_path, train_jitter=train_jitter, eval_views=eval_view, eval_jitter=eval_jitter))
    vs = parse_view_set(eval_view)
    assert shift_range(p, vs, view_shift(ENV, p.train_sets, vs)) == expected


@pytest.mark.integration  # a whole evaluate or pretraining run (6-20 s): out of the 5-minute default lane
def test_curve_reports_auc_max_last4(tmp_path):
    (row,) = evaluate(tiny(tmp_path, eval_views="front", curve=4, episodes=1), progress=False)
    assert [c["step"] for c in row["curve"]] == [50, 100, 150, 200]
    rates = [c["success"] for c in row["curve"]]
    assert row["auc"] == pytest.approx(sum(rates) / 4) and row["max"] == max(rates)
    assert row["curve"][-1]["success"] == row["success"]  # the headline is the final checkpoint


KILLER = f"{Path(__file__).parent / 'fakes' / 'kill_after_first_cell.py'}:KillAfterFirstCell"


def _cli(out, *extra, cache, encoder="state", kill=False):
    """``mvbench evaluate`` in a process of its own; ``kill``: it SIGKILLs itself right after its first cell."""
    env = {k: v for k, v in os.environ.items() if k != "MVBENCH_TEST_KILL_AFTER_FIRST_CELL"}
    env["MVBENCH_CACHE"] = str(cache)
    if kill:
        env["MVBENCH_TEST_KILL_AFTER_FIRST_CELL"] = str(out)
    cmd = [sys.executable, "-m", "mvbench.cli", "evaluate", "--encoder", encoder, "--env", ENV, "--demos", "3",
           "--episodes", "2", "--budget", "200", "--eval-views", "front,front@+15,front@+30", "--out", str(out), *extra]  # fmt: skip
    return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.mark.integration
@pytest.mark.timeout(600)
def test_kill_9_then_rerun_loses_and_duplicates_nothing(tmp_path, cache):
    """A real SIGKILL at a known point (tests/fakes/kill_after_first_cell.py: right after the first of three
    cells is written, during the second's episodes), not a race with a watcher."""
    out = tmp_path / "run"
    proc = _cli(out, cache=cache, encoder=KILLER, kill=True)
    _, stderr = proc.communicate(timeout=300)
    assert proc.returncode == -signal.SIGKILL, stderr
    first = {p.name: p.read_text() for p in (out / CELLS).glob("*.json")}
    assert len(first) == 1
    proc = _cli(out, cache=cache, encoder=KILLER)
    _, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 0, stderr
    files = list((out / CELLS).glob("*.json"))
    assert len(files) == 3 and not list((out / CELLS).glob("*.tmp"))
    assert all((out / CELLS / name).read_text() == text for name, text in first.items())  # finished cells kept
    assert len(list((out / "policies").glob("*.safetensors"))) == 1


@pytest.mark.integration
@pytest.mark.timeout(600)
def test_two_processes_share_one_results_dir(tmp_path, cache):
    evaluate(tiny(tmp_path / "warm", eval_views="front"), progress=False)
    out = tmp_path / "shared"
    procs = [_cli(out, cache=cache) for _ in range(2)]
    for p in procs:
        _, stderr = p.communicate(timeout=280)
        assert p.returncode == 0, stderr
    rows = read_rows([out])
    assert sorted(r["eval_view"] for r in rows) == ["front", "front@+15", "front@+30"]
    assert len(list((out / CELLS).glob("*.json"))) == 3


# ------------------------------------------------------------------------------------ bad input
@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"env": "MultiView-Nope-v0"}, "unknown env id"),
        ({"protocol": "dagger"}, "unknown protocol"),
        ({"eval_views": "front,lefty"}, "did you mean 'left'"),
        ({"train_views": "front+wrist"}, "same number of views"),
        ({"eval_views": "front@x"}, "bad view set"),
        ({"train_jitter": "huge"}, "unknown jitter preset"),
        ({"demos": 0}, "--demos must be positive"),
        ({"curve": 500}, "--curve"),
        ({"split": "val"}, "unknown --split 'val'"),
        ({"init_seed": 1}, "encoder 'state' takes no seed"),
        ({"encoder": "tcn", "init_seed": 1}, "vary its pretraining seed instead"),
        ({"encoder": "random-cnn", "init_seed": -1}, "--init-seed must be"),
        ({"device": "tpu"}, "unknown device 'tpu'; valid choices: auto, cpu, cuda"),
    ],
)
def test_bad_config_is_one_clear_error_before_any_work(tmp_path, change, message):
    with pytest.raises(MvbenchError, match=message):
        plan(tiny(tmp_path, **change))
    assert not (tmp_path / CELLS).exists()


def test_encoder_errors_write_nothing(tmp_path, cache):
    with pytest.raises(MvbenchError, match="did you mean"):
        evaluate(tiny(tmp_path, encoder="random-cn"), progress=False)
    with pytest.raises(MvbenchError, match="must be pretrained"):
        evaluate(tiny(tmp_path, encoder="mae"), progress=False)
    with pytest.raises(MvbenchError, match="NaN or infinite"):
        evaluate(tiny(tmp_path, encoder=f"{FAKES / 'nan_encoder.py'}:NaNEncoder"), progress=False)
    assert not list((tmp_path / CELLS).glob("*.json")) if (tmp_path / CELLS).exists() else True


def test_encoder_without_the_views_and_a_checkpoint_of_another_encoder(tmp_path):
    from mvbench.encoders.registry import build_encoder
    from mvbench.encoders.weights import save_encoder

    ckpt = save_encoder(build_encoder("mv-mae"), tmp_path / "mvmae")
    with pytest.raises(MvbenchError, match="cannot encode 'left'|covers views"):
        evaluate(tiny(tmp_path, encoder="mv-mae", checkpoint=str(ckpt), eval_views="left"), progress=False)
    with pytest.raises(MvbenchError, match="holds encoder 'mv-mae', not 'vipila'"):
        evaluate(tiny(tmp_path, encoder="vipila", checkpoint=str(ckpt)), progress=False)
    with pytest.raises(MvbenchError, match="needs a latent-action encoder"):
        evaluate(tiny(tmp_path, protocol="latent-prompt"), progress=False)


def test_cli_bad_input_exit_code_and_one_line(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "mvbench.cli", "evaluate", "--encoder", "state", "--protocol",
                           "bcc", "--out", str(tmp_path / "o")], capture_output=True, text=True)  # fmt: skip
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "unknown protocol 'bcc'" in proc.stderr
    assert not (tmp_path / "o").exists()


def test_result_files_are_plain_json_with_provenance(tmp_path):
    evaluate(tiny(tmp_path, eval_views="front"), progress=False)
    (path,) = (tmp_path / CELLS).glob("*.json")
    row = json.loads(path.read_text())
    assert path.stem == row["cell_hash"]
    for key in ("mvbench_version", "git_sha", "config_hash", "date", "weights_hash", "config"):
        assert row[key]


@pytest.fixture(scope="module")
def tiny_vipila(tiny_demos, tmp_path_factory):
    from mvbench.train.pretrain import PretrainConfig, pretrain

    out = tmp_path_factory.mktemp("vipila") / "ckpt"
    return pretrain(PretrainConfig(encoder="vipila", dataset=str(tiny_demos), out=str(out), steps=2, device="cpu"),
                    progress=False)  # fmt: skip


@pytest.mark.integration  # a whole evaluate or pretraining run (6-20 s): out of the 5-minute default lane
def test_latent_prompt_cells_per_prompt_view(tmp_path, tiny_vipila):
    rows = evaluate(tiny(tmp_path, encoder="vipila", checkpoint=str(tiny_vipila), protocol="latent-prompt",
                         eval_views="front", prompt_views="front,wrist", episodes=1, budget=50), progress=False)  # fmt: skip
    assert [r["eval_view"] for r in rows] == ["front[prompt:front]", "front[prompt:wrist]"]
    assert [r["prompt_view"] for r in rows] == ["front", "wrist"]
    assert all(r["protocol"] == "latent-prompt" and r["n"] == 1 for r in rows)


def test_diffusion_protocol_runs_a_cell(tmp_path):
    (row,) = evaluate(tiny(tmp_path, protocol="diffusion", eval_views="front", episodes=1, budget=20), progress=False)
    assert row["protocol"] == "diffusion" and row["n"] == 1 and row["budget"] == 20


def test_features_are_cached_per_encoder_dataset_and_views(tmp_path, monkeypatch):
    import mvbench.evaluation.features as features
    from mvbench.data.demo_sets import demo_set
    from mvbench.evaluation.frozen import load_frozen

    root = demo_set(ENV, 3, ["front"], "none", progress=False)
    enc = load_frozen("random-cnn")
    first = features.episode_features(enc, root, ("front",), progress=False)

    def fail(*a, **k):
        raise AssertionError("features recomputed")

    monkeypatch.setattr(features, "encode_frames", fail)
    again = features.episode_features(enc, root, ("front",), progress=False)
    assert all((a == b).all() for a, b in zip(first, again, strict=True))
    other = load_frozen("pixels")  # another weights hash: another cache entry, so it must compute
    with pytest.raises(AssertionError, match="recomputed"):
        features.episode_features(other, root, ("front",), progress=False)


def test_an_interrupted_encoding_resumes_from_the_episodes_it_kept(tmp_path, monkeypatch, mvbench_cache):
    """A session that ends part-way through an encoding keeps what it has (PATH.partial); the next run encodes
    only the rest and the features equal an uninterrupted run's."""
    from mvbench.data.demo_sets import demo_set
    from mvbench.evaluation import features
    from mvbench.evaluation.frozen import load_frozen

    root = demo_set(ENV, 3, ["front"], "none", progress=False)
    enc = load_frozen("random-cnn")
    whole = features.episode_features(enc, root, ("front",), progress=False)
    path = features._feature_path(enc, root, "front")
    path.unlink()
    monkeypatch.setattr(features, "PARTIAL_S", -1.0)  # keep after every episode
    real, calls = features.encode_frames, []

    def interrupted(*a, **k):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt  # the session ends during the third episode
        return real(*a, **k)

    monkeypatch.setattr(features, "encode_frames", interrupted)
    with pytest.raises(KeyboardInterrupt):
        features.episode_features(enc, root, ("front",), progress=False)
    assert not path.exists() and len(features._load(path.with_name(path.name + ".partial"))) == 2
    calls.clear()
    monkeypatch.setattr(features, "encode_frames", lambda *a, **k: (calls.append(1), real(*a, **k))[1])
    resumed = features.episode_features(enc, root, ("front",), progress=False)
    assert len(calls) == 1  # only the third episode
    assert all((a == b).all() for a, b in zip(whole, resumed, strict=True))
    assert not path.with_name(path.name + ".partial").exists()


def test_a_gpu_is_refused_where_there_is_none_or_the_protocol_cannot_use_it(tmp_path, monkeypatch):
    import torch

    import mvbench.train.pretrain as pretrain

    if not torch.cuda.is_available():
        with pytest.raises(MvbenchError, match="--device cuda but no CUDA GPU is available"):
            plan(tiny(tmp_path, device="cuda"))
    monkeypatch.setattr(pretrain, "resolve_device", lambda device: torch.device("cuda"))  # as on a GPU machine
    with pytest.raises(MvbenchError, match="protocol 'ppo' runs the frozen encoder inside its training envs"):
        plan(tiny(tmp_path, protocol="ppo", device="auto"))
    assert plan(tiny(tmp_path, device="auto")).device == "cuda"


def test_a_device_other_than_the_cpu_is_part_of_the_identity_and_the_feature_cache(tmp_path):
    """GPU features differ from the CPU's in the last bits: a non-CPU device is another cell, another policy and
    another feature file, while cpu (and auto without a GPU) keep the identities every cell had before."""
    import dataclasses

    import torch

    from mvbench.encoders.registry import build_encoder
    from mvbench.evaluation.evaluate import _train_identity, cells
    from mvbench.evaluation.features import _feature_path

    p = plan(tiny(tmp_path, encoder="random-cnn"))
    cls = type(build_encoder("random-cnn"))
    cpu = [c.hash for c in cells(p, cls, "w")]
    if not torch.cuda.is_available():
        assert [c.hash for c in cells(plan(tiny(tmp_path, encoder="random-cnn", device="auto")), cls, "w")] == cpu
    gpu = dataclasses.replace(p, device="cuda")
    assert _train_identity(gpu, cls, "w", 0)["device"] == "cuda" and "device" not in _train_identity(p, cls, "w", 0)
    assert not set(cpu) & {c.hash for c in cells(gpu, cls, "w")}
    enc = build_encoder("random-cnn")
    enc.weights_hash = "0" * 64
    root = tmp_path / "data"
    root.mkdir()
    (root / "config.json").write_text("{}")
    on_cpu = _feature_path(enc, root, "front")
    assert _feature_path(enc.to("meta"), root, "front") != on_cpu  # any device but the CPU keys its own file
