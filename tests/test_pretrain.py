"""mvbench pretrain: the loss goes down, the same seed gives the same weights, interruption resumes exactly."""

import csv
import json
import os
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file

from mvbench.errors import MvbenchError
from mvbench.train.pretrain import PretrainConfig, pretrain


def _weights(path):
    return load_file(str(path / "model.safetensors"))


def test_mae_loss_goes_down_and_outputs_are_written(tiny_demos, tmp_path):
    out = pretrain(PretrainConfig("mae", str(tiny_demos), str(tmp_path / "mae"), steps=60, batch_size=16),
                   progress=False)  # fmt: skip
    rows = list(csv.DictReader(open(out / "loss.csv")))
    assert len(rows) == 60
    first = sum(float(r["loss"]) for r in rows[:10]) / 10
    last = sum(float(r["loss"]) for r in rows[-10:]) / 10
    assert last < 0.7 * first, (first, last)
    assert (out / "loss.png").stat().st_size > 1000 and (out / "config.json").exists()
    assert not (out / "train_state").exists()


def test_same_seed_same_weights(tiny_demos, tmp_path):
    a = pretrain(PretrainConfig("mae", str(tiny_demos), str(tmp_path / "a"), steps=8, batch_size=8), progress=False)
    b = pretrain(PretrainConfig("mae", str(tiny_demos), str(tmp_path / "b"), steps=8, batch_size=8), progress=False)
    c = pretrain(PretrainConfig("mae", str(tiny_demos), str(tmp_path / "c"), steps=8, batch_size=8, seed=1),
                 progress=False)  # fmt: skip
    wa, wb, wc = _weights(a), _weights(b), _weights(c)
    assert all(torch.equal(wa[k], wb[k]) for k in wa)
    assert not all(torch.equal(wa[k], wc[k]) for k in wa)


def test_pinned_threads_train_on_that_many_whatever_the_caller_has(tiny_demos, tmp_path, monkeypatch):
    from mvbench.encoders.mae import MAEEncoder

    seen = []
    real = MAEEncoder.training_loss
    monkeypatch.setattr(MAEEncoder, "training_loss", lambda self, b: (seen.append(torch.get_num_threads()), real(self, b))[1])
    before = torch.get_num_threads()
    try:
        outs = []
        for caller in (1, 2):
            torch.set_num_threads(caller)
            cfg = PretrainConfig("mae", str(tiny_demos), str(tmp_path / f"t{caller}"), steps=3, batch_size=4, threads=1)
            outs.append(pretrain(cfg, progress=False))
            assert torch.get_num_threads() == caller  # restored
    finally:
        torch.set_num_threads(before)
    assert seen == [1] * 6
    wa, wb = _weights(outs[0]), _weights(outs[1])
    assert all(torch.equal(wa[k], wb[k]) for k in wa)
    training = json.loads((outs[0] / "config.json").read_text())["training"]
    assert training["torch_threads"] == 1 and training["identity"]["threads"] == 1
    unpinned = PretrainConfig("mae", str(tiny_demos), str(tmp_path / "u"))
    assert "threads" not in unpinned.identity()  # an unpinned run may resume on a machine with other cores


@pytest.mark.integration  # a whole evaluate or pretraining run (6-20 s): out of the 5-minute default lane
def test_a_snapshot_is_the_checkpoint_a_shorter_run_ends_with(tiny_demos, tmp_path):
    """ViPILA: an EMA and a finish_training that draws batches, the two places a snapshot could leak into."""
    kw = dict(batch_size=4, threads=1, checkpoint_every=3)
    long = pretrain(PretrainConfig("vipila", str(tiny_demos), str(tmp_path / "long"), steps=5, snapshots=(2, 4), **kw),
                    progress=False)  # fmt: skip
    plain = pretrain(PretrainConfig("vipila", str(tiny_demos), str(tmp_path / "plain"), steps=5, **kw), progress=False)
    short = pretrain(PretrainConfig("vipila", str(tiny_demos), str(tmp_path / "short"), steps=2, **kw), progress=False)
    wl, wp = _weights(long), _weights(plain)
    assert all(torch.equal(wl[k], wp[k]) for k in wl)  # taking snapshots changed nothing in the run
    snap, ws = _weights(long / "step-2"), _weights(short)
    assert all(torch.equal(snap[k], ws[k]) for k in ws)
    assert not all(torch.equal(snap[k], wl[k]) for k in wl)
    cfg = json.loads((long / "step-4" / "config.json").read_text())["training"]
    assert cfg["steps"] == 4 and cfg["identity"]["steps"] == 4 and "snapshots" not in cfg["identity"]
    assert len(list(csv.DictReader(open(long / "step-4" / "loss.csv")))) == 4
    # a 2-step run pointed at the snapshot finds it finished: the same identity
    assert pretrain(PretrainConfig("vipila", str(tiny_demos), str(long / "step-2"), steps=2, **kw), progress=False)


@pytest.mark.parametrize("snapshots", [(0,), (5,), (7,), (2, 2)])
def test_bad_snapshots_are_refused_before_work(tiny_demos, tmp_path, snapshots):
    with pytest.raises(MvbenchError, match="--snapshots"):
        pretrain(PretrainConfig("mae", str(tiny_demos), str(tmp_path / "x"), steps=5, snapshots=snapshots),
                 progress=False)  # fmt: skip
    assert not (tmp_path / "x").exists()


def test_bad_thread_count_is_refused_before_work(tiny_demos, tmp_path):
    with pytest.raises(MvbenchError, match="--threads"):
        pretrain(PretrainConfig("mae", str(tiny_demos), str(tmp_path / "x"), steps=3, threads=0), progress=False)
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("ema", [None, 0.9999])
def test_interrupted_run_resumes_to_the_same_weights(tiny_demos, tmp_path, monkeypatch, ema):
    from mvbench.encoders.mae import MAEEncoder

    monkeypatch.setattr(MAEEncoder, "defaults", {**MAEEncoder.defaults, "ema_decay": ema})
    full = pretrain(PretrainConfig("mae", str(tiny_demos), str(tmp_path / "full"), steps=12, batch_size=8,
                                   checkpoint_every=5), progress=False)  # fmt: skip
    real = MAEEncoder.training_loss
    calls = {"n": 0}

    def dying(self, batch):
        calls["n"] += 1
        if calls["n"] == 8:  # after the checkpoint at step 5
            raise KeyboardInterrupt
        return real(self, batch)

    cfg = PretrainConfig("mae", str(tiny_demos), str(tmp_path / "cut"), steps=12, batch_size=8, checkpoint_every=5)
    monkeypatch.setattr(MAEEncoder, "training_loss", dying)
    with pytest.raises(KeyboardInterrupt):
        pretrain(cfg, progress=False)
    assert (tmp_path / "cut" / "train_state" / "state.safetensors").exists()
    monkeypatch.setattr(MAEEncoder, "training_loss", real)
    resumed = pretrain(cfg, progress=False)
    wf, wr = _weights(full), _weights(resumed)
    assert all(torch.equal(wf[k], wr[k]) for k in wf)
    rows = list(csv.DictReader(open(resumed / "loss.csv")))
    assert [int(r["step"]) for r in rows] == list(range(1, 13))  # nothing lost, nothing twice


def _killed_while_saving(monkeypatch, tiny_demos, out, at_step, after_rename):
    """Run 12 steps with a checkpoint every 4, "killed" (KeyboardInterrupt) at the first file rename of
    the checkpoint after ``at_step`` steps, just before or just after the rename; the config to resume with."""
    from mvbench.encoders.mae import MAEEncoder

    real_loss, real_replace = MAEEncoder.training_loss, os.replace
    state = {"steps": 0, "killed": False}

    def counting(self, batch):
        state["steps"] += 1
        return real_loss(self, batch)

    def replace(src, dst):
        due = Path(dst).parent.name == "train_state" and state["steps"] == at_step and not state["killed"]
        if due and not after_rename:
            state["killed"] = True
            raise KeyboardInterrupt
        real_replace(src, dst)
        if due:
            state["killed"] = True
            raise KeyboardInterrupt

    cfg = PretrainConfig("mae", str(tiny_demos), str(out), steps=12, batch_size=8, checkpoint_every=4)
    with monkeypatch.context() as m:
        m.setattr(MAEEncoder, "training_loss", counting)
        m.setattr(os, "replace", replace)
        with pytest.raises(KeyboardInterrupt):
            pretrain(cfg, progress=False)
    assert state["killed"]
    return cfg


@pytest.fixture(scope="module")
def uninterrupted(tiny_demos, tmp_path_factory):
    """The weights of the 12-step run that the interrupted ones must end with."""
    out = pretrain(PretrainConfig("mae", str(tiny_demos), str(tmp_path_factory.mktemp("full") / "run"), steps=12,
                                  batch_size=8, checkpoint_every=4), progress=False)  # fmt: skip
    return _weights(out)


@pytest.mark.parametrize("after_rename", [False, True], ids=["before", "after"])
def test_a_kill_while_saving_a_checkpoint_resumes_exactly(tiny_demos, tmp_path, monkeypatch, uninterrupted,
                                                          after_rename):  # fmt: skip
    """Killed at the first rename of the step-8 checkpoint. Versions that renamed the weights and then
    state.json paired step-8 weights with step 4's state.json there, and resumed training from the wrong step."""
    cfg = _killed_while_saving(monkeypatch, tiny_demos, tmp_path / "cut", 8, after_rename)
    resumed = pretrain(cfg, progress=False)
    wr = _weights(resumed)
    assert all(torch.equal(uninterrupted[k], wr[k]) for k in uninterrupted)
    rows = list(csv.DictReader(open(resumed / "loss.csv")))
    assert [int(r["step"]) for r in rows] == list(range(1, 13))  # nothing lost, nothing twice


def _as_legacy(state_dir, step=None):
    """Rewrite a checkpoint the way versions before the one-file format kept it: tensors, plus state.json
    (with another ``step``: the pair such a version left when killed between its two renames)."""
    from safetensors import safe_open
    from safetensors.torch import save_file

    with safe_open(str(state_dir / "state.safetensors"), "pt") as f:
        meta = json.loads(f.metadata()["mvbench.train_state"])
    save_file(load_file(str(state_dir / "state.safetensors")), str(state_dir / "state.safetensors"))
    (state_dir / "state.json").write_text(json.dumps({**meta, "step": meta["step"] if step is None else step}))


def test_an_older_versions_checkpoint_resumes_or_is_refused_clearly(tiny_demos, tmp_path, monkeypatch,
                                                                     uninterrupted):  # fmt: skip
    # killed before the step-8 checkpoint's rename: the checkpoint is step 4's
    cfg = _killed_while_saving(monkeypatch, tiny_demos, tmp_path / "old", 8, after_rename=False)
    _as_legacy(tmp_path / "old" / "train_state")
    wr = _weights(pretrain(cfg, progress=False))
    assert all(torch.equal(uninterrupted[k], wr[k]) for k in uninterrupted)

    cfg = _killed_while_saving(monkeypatch, tiny_demos, tmp_path / "mixed", 8, after_rename=False)
    _as_legacy(tmp_path / "mixed" / "train_state", step=8)
    with pytest.raises(MvbenchError, match="weights of step 4 with the state.json of step 8.*delete") as info:
        pretrain(cfg, progress=False)
    assert "\n" not in str(info.value)


def test_the_checkpoint_holds_every_generator_the_loop_draws_from(tmp_path, monkeypatch):
    """CPU torch, numpy, and each CUDA device's generator where CUDA is in use (faked here: no GPU)."""
    import numpy as np

    from mvbench.train import pretrain as pt

    cuda = [torch.arange(16, dtype=torch.uint8), torch.arange(16, 32, dtype=torch.uint8)]
    restored = {}
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "is_initialized", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 2)
    monkeypatch.setattr(torch.cuda, "get_rng_state_all", lambda: [t.clone() for t in cuda])
    monkeypatch.setattr(torch.cuda, "set_rng_state", lambda state, device: restored.__setitem__(device, state))
    model = torch.nn.Linear(3, 2)
    opt = torch.optim.AdamW(model.parameters())
    model(torch.ones(1, 3)).sum().backward()
    opt.step()
    rng = np.random.default_rng(0)
    rng.random(3)
    pt._save_state(tmp_path, 1, model, opt, None, rng, [], {"id": 1})
    saved = load_file(str(tmp_path / "state.safetensors"))
    assert torch.equal(saved["rng.torch"], torch.get_rng_state())
    assert torch.equal(saved["rng.cuda.0"], cuda[0]) and torch.equal(saved["rng.cuda.1"], cuda[1])

    want_cpu, want_np = torch.get_rng_state(), rng.random(4)
    torch.rand(5)  # move both on, then restore
    meta, tensors = pt._read_state(tmp_path)
    fresh = np.random.default_rng(1)
    pt._load_state(meta, tensors, model, opt, None, fresh)
    assert torch.equal(torch.get_rng_state(), want_cpu) and np.array_equal(fresh.random(4), want_np)
    assert sorted(restored) == [0, 1] and all(torch.equal(restored[i], cuda[i]) for i in (0, 1))


def test_ema_weights_are_the_ones_saved(tiny_demos, tmp_path, monkeypatch):
    """The EMA leaves training alone and replaces the saved parameters: with its decay capped at 0 the
    average is the last iterate (the plain run's weights); at 0.9999 the weights differ, the loss curve does not."""
    from mvbench.encoders.mae import MAEEncoder

    runs = {}
    for ema in (None, 0.0, 0.9999):
        monkeypatch.setattr(MAEEncoder, "defaults", {**MAEEncoder.defaults, "ema_decay": ema})
        out = pretrain(PretrainConfig("mae", str(tiny_demos), str(tmp_path / str(ema)), steps=6, batch_size=8),
                       progress=False)  # fmt: skip
        runs[ema] = (_weights(out), [r["loss"] for r in csv.DictReader(open(out / "loss.csv"))])
    plain, capped, averaged = runs[None], runs[0.0], runs[0.9999]
    assert plain[1] == capped[1] == averaged[1]
    # s - (s - p) is p up to rounding
    assert all(torch.allclose(plain[0][k], capped[0][k], rtol=0, atol=1e-6) for k in plain[0])
    assert max((plain[0][k] - averaged[0][k]).abs().max() for k in plain[0]) > 1e-4  # 6 steps of lr 3e-4 move ~1e-3


def test_bad_pretrain_inputs(tiny_demos, tmp_path):
    with pytest.raises(MvbenchError, match="nothing to pretrain"):
        pretrain(PretrainConfig("pixels", str(tiny_demos), str(tmp_path / "p")), progress=False)
    with pytest.raises(MvbenchError, match="not an mvbench dataset"):
        pretrain(PretrainConfig("mae", str(tmp_path / "nope"), str(tmp_path / "p")), progress=False)
    with pytest.raises(MvbenchError, match="device"):
        pretrain(PretrainConfig("mae", str(tiny_demos), str(tmp_path / "p"), device="tpu"), progress=False)
    with pytest.raises(MvbenchError, match="unknown preset 'tpu' \\(did you mean 'gpu'\\?\\); valid choices: cpu, gpu"):
        pretrain(PretrainConfig("mae", str(tiny_demos), str(tmp_path / "p"), preset="tpu"), progress=False)
    with pytest.raises(MvbenchError, match="unknown mae setting 'dpeth' \\(did you mean 'depth'\\?\\); valid choices: decoder_depth, depth, dim"):
        pretrain(PretrainConfig("mae", str(tiny_demos), str(tmp_path / "p"), encoder_config={"dpeth": 2}),
                 progress=False)  # fmt: skip
    assert not (tmp_path / "p").exists()  # nothing half written


GPU_PRESETS = ["mae", "mv-mae", "tcn", "vanp", "vipila", "vipila-self-view", "vipila-pair-only"]


@pytest.mark.parametrize("encoder", GPU_PRESETS)
def test_gpu_preset_builds_and_takes_a_training_step(encoder, tiny_demos):
    """The documented GPU settings are valid: each builds on real demos and takes one step (batch 2, CPU)."""
    import numpy as np

    from mvbench.data.demos import DemoData
    from mvbench.encoders.registry import encoder_class
    from mvbench.train.pretrain import preset_settings

    cls = encoder_class(encoder)
    train, config = preset_settings(cls, "gpu", {})
    assert train["steps"] > cls.defaults["steps"] and config == cls.gpu_settings.get("config", {})
    torch.manual_seed(0)
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        demos = DemoData.load(tiny_demos)
        model = cls.from_demos(demos, **config).train()
        loss, _ = model.training_loss(model.sample_batch(demos, np.random.default_rng(0), 2))
        loss.backward()
    finally:
        torch.set_num_threads(n)
    assert torch.isfinite(loss)


def test_cli_set_parses_json_values_and_refuses_a_bad_item():
    from mvbench.cli import parse_settings

    assert parse_settings(["depth=8", "terms=all", "channels=[64,128]", "residual=false"]) == {
        "depth": 8, "terms": "all", "channels": [64, 128], "residual": False}  # fmt: skip
    with pytest.raises(MvbenchError, match="--set takes KEY=VALUE, got 'depth'"):
        parse_settings(["depth"])


def test_a_moved_dataset_resumes_its_finished_run_and_the_host_is_recorded(tiny_demos, tmp_path):
    """A run's identity holds what its dataset holds, not where it lies: the same data under another path (a
    moved $MVBENCH_CACHE) finds the finished checkpoint; other data is refused. The config records the host."""
    import shutil

    out = tmp_path / "mae"
    pretrain(PretrainConfig("mae", str(tiny_demos), str(out), steps=2, batch_size=4), progress=False)
    moved = shutil.copytree(tiny_demos, tmp_path / "moved" / "reach")
    weights = (out / "model.safetensors").read_bytes()
    assert pretrain(PretrainConfig("mae", str(moved), str(out), steps=2, batch_size=4), progress=False) == out
    assert (out / "model.safetensors").read_bytes() == weights  # found finished, not trained again
    training = json.loads((out / "config.json").read_text())["training"]
    assert "/" not in training["identity"]["dataset"]
    assert {"cpu_model", "cpu_capability", "blas", "torch_threads"} <= set(training["host"])
    with pytest.raises(MvbenchError, match="another finished training run"):
        pretrain(PretrainConfig("mae", str(moved), str(out), steps=3, batch_size=4), progress=False)
