"""mvbench probe: the result's shape, the metrics on encoders whose answer is known, determinism, bad input."""

import json
import math

import numpy as np
import pytest

from mvbench.diagnostics.probe import ProbeConfig, Ridge, format_probe, r2_score, run_probe
from mvbench.errors import MvbenchError

VIEWS = ["front", "left"]
SMALL = {"env": "MultiView-ButtonPress-v0", "views": VIEWS, "episodes": 3, "frames": 120}

FAKES = '''
import numpy as np
import torch
from mvbench.encoders.base import FrozenEncoder, LatentActionEncoder


class NaNEncoder(FrozenEncoder):
    id = "nan-fake"
    feature_dim = 4

    def encode_view(self, x, view):
        f = x.mean(dim=(2, 3)).repeat(1, 2)[:, :4]
        f[0, 0] = float("nan") if view == "left" else f[0, 0]
        return f


class FrontOnly(FrozenEncoder):
    id = "front-only-fake"
    views = ("front",)
    feature_dim = 3

    def encode_view(self, x, view):
        return x.mean(dim=(2, 3))


class ColourChange(LatentActionEncoder):
    """z = the change of mean colour over the image's four quadrants between t and t+k."""

    id = "colour-change-fake"
    feature_dim = 12
    latent_dim = 12

    def encode_view(self, x, view):
        return torch.nn.functional.adaptive_avg_pool2d(x, 2).flatten(1)

    def latent_action(self, o_t, o_tk, view):
        return self.encode_view(self.preprocess(o_tk), view) - self.encode_view(self.preprocess(o_t), view)
'''


pytestmark = pytest.mark.usefixtures("one_torch_thread", "mvbench_cache")


@pytest.fixture(scope="module")
def fakes(tmp_path_factory):
    path = tmp_path_factory.mktemp("fakes") / "probe_fakes.py"
    path.write_text(FAKES)
    return path


@pytest.fixture(scope="module")
def pixels(module_cache):
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MVBENCH_CACHE", str(module_cache))
        return run_probe(ProbeConfig(encoder="pixels", **SMALL), progress=False)


def _metrics(result):
    """Everything but when and how long, and where the result was written."""
    out = {k: v for k, v in result.items() if k not in ("provenance", "wall_s")}
    out["config"] = {k: v for k, v in out["config"].items() if k != "out"}
    return out


def test_result_has_every_matrix_over_the_views(pixels, tmp_path, mvbench_cache):
    r = pixels
    assert r["encoder"] == "pixels" and r["env"] == SMALL["env"] and r["views"] == VIEWS
    assert len(r["weights_hash"]) == 64 and r["n_frames"] == 120 and r["features"] == "per_view"
    assert r["n_train_frames"] + r["n_test_frames"] == 120 and r["n_test_frames"] > 0
    assert set(r["split"]["test"]).isdisjoint(r["split"]["train"])
    assert {"mvbench_version", "git_sha", "date"} <= set(r["provenance"])
    matrices = [r["cosine"][k] for k in ("raw", "raw_mismatched", "centred", "centred_mismatched")]
    matrices += [r["linear_probe"]["r2"], r["retrieval"]["top1"], r["retrieval"]["within_2"]]
    for m in matrices:
        assert list(m) == VIEWS and all(list(row) == VIEWS for row in m.values())
        assert all(math.isfinite(x) for row in m.values() for x in row.values())
    assert r["retrieval"]["chance"] == pytest.approx(1 / r["n_test_frames"])
    assert 0 not in r["linear_probe"]["target_dims"][3:] and 39 > len(r["linear_probe"]["target_dims"]) > 3
    assert r["latent_action"] is None and r["next_frame"] is None
    top1 = r["retrieval"]["top1"]
    assert r["summary"]["retrieval_top1"] == {
        "same_view": 1.0,
        "cross_view": (top1["front"]["left"] + top1["left"]["front"]) / 2,
    }
    assert json.loads(json.dumps(r)) == r
    text = format_probe(r)
    assert "linear probe" in text and "retrieval" in text and "left" in text

    out = tmp_path / "sub" / "probe.json"  # the cached collection is reused: no new episodes
    again = run_probe(ProbeConfig(encoder="pixels", out=str(out), **SMALL), progress=False)
    assert _metrics(json.loads(out.read_text())) == _metrics(again) == _metrics(r)
    assert len([d for d in (mvbench_cache / "probe").iterdir() if d.is_dir()]) == 1  # (and its .lock file)


def test_state_oracle_decodes_the_state_from_every_view():
    """The oracle sees the same state whatever the view, so every cross-view probe must decode it."""
    r = run_probe(ProbeConfig(encoder="state", **SMALL), progress=False)
    assert r["features"] == "fused" and "fused" in format_probe(r)
    for a in VIEWS:
        for b in VIEWS:
            assert r["linear_probe"]["r2"][a][b] >= 0.9, (a, b)
            assert r["cosine"]["centred"][a][b] == pytest.approx(1.0)
            assert r["retrieval"]["top1"][a][b] >= 0.9
        assert r["cosine"]["centred_mismatched"][a][a] < 0.5


def test_pixels_of_another_view_are_another_vector(pixels):
    c = pixels["cosine"]
    assert c["centred"]["front"]["front"] == pytest.approx(1.0)
    assert c["centred"]["front"]["left"] < 0.5 < c["centred"]["front"]["front"]
    assert c["raw"]["front"]["left"] > 0.8  # why the raw cosine is not the informative one
    r2 = pixels["linear_probe"]["r2"]
    assert r2["front"]["left"] < r2["front"]["front"] and r2["left"]["front"] < r2["left"]["left"]
    assert pixels["retrieval"]["top1"]["front"]["front"] == 1.0 > pixels["retrieval"]["top1"]["front"]["left"]


def test_deterministic_for_a_seed_from_a_fresh_collection(pixels, tmp_path, monkeypatch):
    monkeypatch.setenv("MVBENCH_CACHE", str(tmp_path / "fresh"))
    assert _metrics(run_probe(ProbeConfig(encoder="pixels", **SMALL), progress=False)) == _metrics(pixels)


def test_the_subsample_follows_frames(pixels):
    other = run_probe(ProbeConfig(encoder="pixels", **{**SMALL, "frames": 100}), progress=False)
    assert other["n_frames"] == 100
    assert other["cosine"]["centred"]["front"]["left"] != pixels["cosine"]["centred"]["front"]["left"]


@pytest.mark.parametrize(
    "change, match",
    [
        ({"views": ["front", "lfet"]}, "unknown view 'lfet'.*did you mean 'left'"),
        ({"env": "MultiView-ButtonPres-v0"}, "unknown env id .*did you mean 'MultiView-ButtonPress-v0'"),
        ({"jitter": "enormous"}, "unknown jitter preset"),
        ({"episodes": 2}, "at least 3"),
        ({"encoder": "random-cnm"}, "unknown encoder 'random-cnm'"),
        ({"device": "gpu"}, "unknown device 'gpu'; valid choices: auto, cpu, cuda"),
        ({"init_seed": 1}, "'pixels' takes no seed"),
        ({"encoder": "mae", "init_seed": 1}, "--init-seed 1 seeds an encoder built without a checkpoint"),
    ],
)
def test_bad_input_is_one_line_before_any_collection(change, match, tmp_path, monkeypatch):
    monkeypatch.setenv("MVBENCH_CACHE", str(tmp_path / "cache"))
    with pytest.raises(MvbenchError, match=match) as info:
        run_probe(ProbeConfig(**{"encoder": "pixels", **SMALL, **change}), progress=False)
    assert "\n" not in str(info.value)
    assert not (tmp_path / "cache" / "probe").exists()


def test_an_init_seed_probes_that_initialisation(pixels, module_cache, monkeypatch):
    # the probe proxy probes each random-cnn run of a table at its own init seed, matched by weights hash
    from mvbench.envs.registry import get_task
    from mvbench.evaluation.frozen import load_frozen

    monkeypatch.setenv("MVBENCH_CACHE", str(module_cache))
    seeded = run_probe(ProbeConfig(encoder="random-cnn", init_seed=3, **SMALL), progress=False)
    task = get_task(SMALL.get("env", ProbeConfig.env))
    assert seeded["weights_hash"] == load_frozen("random-cnn", task=task, init_seed=3).weights_hash
    assert seeded["weights_hash"] != load_frozen("random-cnn", task=task).weights_hash
    assert seeded["config"]["init_seed"] == 3


def test_an_encoder_that_cannot_encode_a_view_is_an_error(fakes, tmp_path, monkeypatch):
    monkeypatch.setenv("MVBENCH_CACHE", str(tmp_path / "cache"))
    with pytest.raises(MvbenchError, match="front-only-fake.*cannot encode 'left'"):
        run_probe(ProbeConfig(encoder=f"{fakes}:FrontOnly", **SMALL), progress=False)
    assert not (tmp_path / "cache" / "probe").exists()


def test_non_finite_features_name_the_encoder_and_view(fakes):
    with pytest.raises(MvbenchError, match="'nan-fake'.*non-finite.*'left'"):
        run_probe(ProbeConfig(encoder=f"{fakes}:NaNEncoder", **SMALL), progress=False)


def test_latent_action_encoders_get_the_cross_view_latent_cosine(fakes):
    r = run_probe(ProbeConfig(encoder=f"{fakes}:ColourChange", **SMALL), progress=False)
    la = r["latent_action"]
    assert la["k"] == 8 and 2 <= la["n"] <= 120
    for key in ("cosine", "cosine_mismatched", "cosine_centred", "cosine_centred_mismatched"):
        assert list(la[key]) == VIEWS and all(list(row) == VIEWS for row in la[key].values())
    assert la["cosine"]["front"]["front"] == pytest.approx(1.0)
    assert la["cosine_centred"]["front"]["front"] == pytest.approx(1.0)
    assert la["cosine_centred_mismatched"]["front"]["front"] < 0.9
    assert la["cosine"]["front"]["left"] == pytest.approx(la["cosine"]["left"]["front"])
    assert r["next_frame"] is None  # no forward model
    assert "latent-action cosine" in format_probe(r)


def test_ridge_recovers_a_linear_map_and_r2_is_variance_weighted():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(200, 6)) * [1, 2, 3, 0.5, 1, 1e-9]  # the last feature (nearly) never varies
    w = rng.normal(size=(6, 3))
    y = x @ w + 0.5
    fit = Ridge(x[:150], y[:150]).set_alpha(1e-8)
    assert r2_score(y[150:], fit.predict(x[150:])) == pytest.approx(1.0, abs=1e-6)
    assert r2_score(y, np.broadcast_to(y.mean(0), y.shape)) == pytest.approx(0.0)
    pred = y + rng.normal(size=y.shape) * [0.1, 1.0, 0.0]
    y_const = np.concatenate([y, np.full((200, 1), 3.0)], axis=1)  # a constant dimension weighs nothing
    pred_const = np.concatenate([pred, np.full((200, 1), 2.0)], axis=1)
    assert r2_score(y_const, pred_const) == pytest.approx(r2_score(y, pred))
    from sklearn.metrics import r2_score as sklearn_r2  # scikit-learn is in the test extra: this never skips

    assert r2_score(y, pred) == pytest.approx(sklearn_r2(y, pred, multioutput="variance_weighted"))


def test_vipila_gets_the_next_frame_table(tmp_path):
    from mvbench.encoders.registry import build_encoder
    from mvbench.encoders.weights import save_encoder

    tiny = build_encoder("vipila", dim=64, depth=1, latent_dim=16, channels=[16, 32, 32], sample_steps=1, ego="left")
    save_encoder(tiny, tmp_path / "vipila")
    r = run_probe(ProbeConfig(encoder="vipila", checkpoint=str(tmp_path / "vipila"), **SMALL), progress=False)
    nf = r["next_frame"]
    assert (nf["ego"], nf["exo"]) == ("left", "front") and nf["n"] > 0
    assert {"Ego→Ego", "Exo→Ego", "Exo→Exo", "Ego→Exo", "copy o_t (Ego)", "copy o_t (Exo)"} == set(nf["table"])
    assert all(math.isfinite(v["psnr"]) and v["mse"] > 0 for v in nf["table"].values())
    assert list(r["latent_action"]["cosine"]) == VIEWS and "PSNR" in format_probe(r)


def test_the_collection_is_recorded_under_the_cache_lock(tmp_path, monkeypatch):
    """Like features.demo_set, the probe collects into the shared cache only while holding its lock."""
    import mvbench.data.collect
    from mvbench.storage import file_lock

    monkeypatch.setenv("MVBENCH_CACHE", str(tmp_path / "cache"))
    real, held = mvbench.data.collect.collect, []

    def checking(cc, progress=True):
        with file_lock(f"{cc.out}.lock", blocking=False) as free:
            held.append(not free)
        return real(cc, progress=progress)

    monkeypatch.setattr(mvbench.data.collect, "collect", checking)
    run_probe(ProbeConfig(encoder="pixels", **SMALL), progress=False)
    assert held == [True]


def _probe_in_a_process(cache: str, out: str) -> None:
    """One ``mvbench probe`` in a fresh (spawned) process, on a cache shared with another one."""
    import os

    import torch

    os.environ["MVBENCH_CACHE"] = cache
    torch.set_num_threads(1)
    run_probe(ProbeConfig(encoder="pixels", out=out, **SMALL), progress=False)


@pytest.mark.integration  # two spawned processes, each a full probe
def test_two_concurrent_probes_on_one_cache_both_succeed_with_the_same_result(tmp_path):
    import multiprocessing

    ctx = multiprocessing.get_context("spawn")
    outs = [tmp_path / f"probe{i}.json" for i in range(2)]
    procs = [ctx.Process(target=_probe_in_a_process, args=(str(tmp_path / "cache"), str(o))) for o in outs]
    for p in procs:
        p.start()
    for p in procs:
        p.join(timeout=540)
        if p.is_alive():
            p.kill()
    assert [p.exitcode for p in procs] == [0, 0]
    a, b = (_metrics(json.loads(o.read_text())) for o in outs)
    assert a == b
