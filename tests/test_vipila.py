"""ViPILA: the contract, pseudo-pairing by language, the sampler, and that the loss goes down (tiny budgets)."""

import csv
import dataclasses

import numpy as np
import pytest
import torch

from mvbench.data.demos import DemoData
from mvbench.encoders.check import check_encoder
from mvbench.encoders.registry import build_encoder
from mvbench.errors import MvbenchError

TARGETS = ["mvbench.encoders.vipila:ViPILAEncoder", "mvbench.encoders.vipila:ViPILASelfViewEncoder",
           "mvbench.encoders.vipila:ViPILAPairOnlyEncoder"]  # fmt: skip
TINY = {"dim": 64, "depth": 1, "latent_dim": 16, "channels": [16, 32, 32]}


@pytest.fixture(scope="module", autouse=True)
def one_thread():
    """Two cores shared by several processes: one torch thread avoids spin-waiting (restored afterwards)."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture(scope="module")
def unpaired(tmp_path_factory):
    """Four unpaired Reach episodes: front, wrist, front, wrist."""
    from mvbench.data.collect import CollectConfig, collect

    root = tmp_path_factory.mktemp("unpaired") / "reach"
    collect(CollectConfig(env="MultiView-Reach-v0", episodes=4, out=str(root), views=["front", "wrist"],
                          jitter="small", mode="unpaired", seed=50), progress=False)  # fmt: skip
    return DemoData.load(root)


def _relabel(demos, instructions):
    eps = [dataclasses.replace(ep, instruction=s) for ep, s in zip(demos.episodes, instructions)]
    return DemoData(demos.root, eps, demos.config)


@pytest.mark.parametrize("target", TARGETS)
def test_contract(target):
    enc = build_encoder(target, **TINY)
    check_encoder(enc)
    z = enc.latent_action(*np.zeros((2, 3, 64, 64, 3), np.uint8), "front")
    assert z.shape == (3, enc.latent_dim) and z.dtype == torch.float32


def test_frozen_features_are_the_current_frame_inside_the_pair():
    enc = build_encoder(TARGETS[0], **TINY).freeze()
    a, b = torch.rand(2, 2, 3, 64, 64) * 2 - 1
    with torch.no_grad():
        assert torch.allclose(enc.idm.frame_features(a), enc.idm.tokens([a, b])[:, 0].mean(1), atol=1e-5)


def test_pseudo_pairing_follows_language_and_weights_by_it(unpaired):
    from mvbench.encoders.language import similarity
    from mvbench.encoders.pseudo_pairs import pseudo_pair

    reach, drawer = "move the gripper to the red goal", "pull the drawer open"
    demos = _relabel(unpaired, [reach, drawer, "open the drawer", reach])  # exo, ego, exo, ego
    pairs = {p.exo: p for p in pseudo_pair(demos, "wrist", "front")}
    assert pairs[0].ego == 3 and pairs[2].ego == 1
    assert pairs[0].weight == pytest.approx(1.0, abs=1e-5)
    expected = float(similarity(["open the drawer"], [drawer])[0, 0])
    assert 0.3 < expected < 0.99 and pairs[2].weight == pytest.approx(expected, abs=1e-5)
    # swapping the ego instructions swaps the matches
    pairs = {p.exo: p for p in pseudo_pair(_relabel(unpaired, [reach, reach, "open the drawer", drawer]),
                                           "wrist", "front")}  # fmt: skip
    assert pairs[0].ego == 1 and pairs[2].ego == 3

    enc = build_encoder(TARGETS[0], **TINY)
    batch = enc.sample_batch(demos, np.random.default_rng(0), 32)
    assert np.allclose(np.unique(batch["weight"].numpy()), [expected, 1.0], atol=1e-5)
    assert batch["ego_t"].shape == (32, 64, 64, 3) and batch["ego_t"].dtype == torch.uint8
    assert batch["k"].min() >= enc.k_min and batch["k"].max() <= enc.k_max


def test_dataset_checks(unpaired):
    from mvbench.encoders.vipila import ViPILAEncoder, ViPILAPairOnlyEncoder

    with pytest.raises(MvbenchError, match="no time-synchronised episodes"):
        ViPILAPairOnlyEncoder.from_demos(unpaired, **TINY)  # unpaired data only
    with pytest.raises(MvbenchError, match="no view 'left'"):
        ViPILAEncoder.from_demos(unpaired, exo="left", **TINY)
    assert len(ViPILAEncoder.from_demos(unpaired, **TINY).sources(unpaired)) == 2  # the two exo episodes


def test_loss_is_reproducible_and_goes_down(tiny_demos, unpaired, tmp_path):
    from mvbench.encoders.vipila import ViPILAEncoder
    from mvbench.train.pretrain import PretrainConfig, pretrain

    mixed = DemoData.load(tiny_demos)
    mixed = DemoData(mixed.root, mixed.episodes + unpaired.episodes, mixed.config)
    losses = []
    for _ in range(2):
        torch.manual_seed(0)
        enc = ViPILAEncoder.from_demos(mixed, terms="all", **TINY)
        loss, metrics = enc.training_loss(enc.sample_batch(mixed, np.random.default_rng(0), 4))
        loss.backward()
        losses.append(loss.item())
    assert losses[0] == losses[1] and set(metrics) == {"self", "cross", "weight", "z_gain"}

    out = pretrain(PretrainConfig(TARGETS[0], str(tiny_demos), str(tmp_path / "v"), steps=40, batch_size=4,
                                  lr=2e-3, encoder_config=TINY), progress=False)  # fmt: skip
    rows = list(csv.DictReader(open(out / "loss.csv")))
    first = sum(float(r["loss"]) for r in rows[:8]) / 8
    last = sum(float(r["loss"]) for r in rows[-8:]) / 8
    assert last < 0.7 * first, (first, last)


@pytest.mark.parametrize("residual", [True, False])
def test_forward_model_target_and_frame_invert_each_other(residual):
    from mvbench.encoders.vipila_nets import ForwardDynamics

    fdm = ForwardDynamics(16, (16, 32, 32), 64, 10, residual=residual)
    o_t, o_tk = torch.rand(2, 3, 64, 64) * 2 - 1, torch.rand(2, 3, 64, 64) * 2 - 1
    x0 = fdm.target(o_t, o_tk)
    assert x0.abs().max() <= 1  # what is diffused stays in the scheduler's clip range
    torch.testing.assert_close(fdm.frame(o_t, x0), o_tk)


@pytest.mark.parametrize("prediction", ["epsilon", "sample", "v_prediction"])
def test_z_gain_compares_own_and_other_latents_on_the_same_noise(prediction):
    from mvbench.encoders.vipila_nets import ForwardDynamics

    torch.manual_seed(0)
    fdm = ForwardDynamics(16, (16, 32, 32), 64, 10, prediction=prediction)
    o_t, o_tk, z = torch.rand(4, 3, 64, 64) * 2 - 1, torch.rand(4, 3, 64, 64) * 2 - 1, torch.randn(4, 16)
    d, same = fdm.loss(o_t, o_tk, z, 0.0, z_other=z[:2])
    assert d.shape == (4,) and same.shape == (2,)
    torch.testing.assert_close(same, d[:2].detach())  # the same latent gives the same loss: z_gain 0
    _, other = fdm.loss(o_t, o_tk, z, 0.0, z_other=torch.randn(2, 16) * 10)
    assert not torch.allclose(other, d[:2].detach())  # another latent changes the prediction


def test_bad_prediction_is_refused():
    from mvbench.encoders.vipila import ViPILAEncoder

    with pytest.raises(MvbenchError, match="'epsilon', 'sample' or 'v_prediction', got 'x0'"):
        ViPILAEncoder(prediction="x0", **TINY)


def _frozen_latents(tiny_demos, tmp_path, z_norm: str) -> dict[str, torch.Tensor]:
    """A tiny vipila trained 40 steps with ``z_norm``; its frozen latents of 128 training transitions per view."""
    from mvbench.encoders.weights import load_encoder, read_config
    from mvbench.train.pretrain import PretrainConfig, pretrain

    out = pretrain(PretrainConfig(TARGETS[0], str(tiny_demos), str(tmp_path / "v"), steps=40, batch_size=4,
                                  lr=2e-3, encoder_config={**TINY, "z_norm": z_norm}), progress=False)  # fmt: skip
    enc = load_encoder(out).freeze()
    assert read_config(out)["training"]["z_norm_recalibrated_batches"] == 32
    demos, rng = DemoData.load(tiny_demos), np.random.default_rng(7)
    batches = [enc.sample_batch(demos, rng, 8) for _ in range(16)]
    view = {"ego": enc.ego, "exo": enc.exo}
    return {v: torch.cat([enc.latent_action(b[f"{v}_t"].numpy(), b[f"{v}_tk"].numpy(), view[v]) for b in batches])
            for v in ("ego", "exo")}  # fmt: skip


def test_frozen_latents_are_standardised_with_the_final_weights(tiny_demos, tmp_path):
    """z's BatchNorm statistics are recomputed after the last step: frozen z on training transitions
    has mean ~0 and spread ~1. With the running averages of training, they were offset by many stds."""
    z = torch.cat(list(_frozen_latents(tiny_demos, tmp_path, "batch").values()))
    assert float(z.mean(0).abs().mean()) < 0.5 and 0.5 < float(z.std(0).mean()) < 2.0, (z.mean(0), z.std(0))


def test_per_view_norm_standardises_each_views_latents(tiny_demos, tmp_path):
    """z_norm="view": the ego latents and the exo latents each have mean ~0 and spread ~1 on their own."""
    for v, z in _frozen_latents(tiny_demos, tmp_path, "view").items():
        assert float(z.mean(0).abs().mean()) < 0.3 and 0.7 < float(z.std(0).mean()) < 1.4, (v, z.mean(0), z.std(0))


def test_per_view_norm_rows_use_their_own_views_statistics():
    from mvbench.encoders.vipila_nets import ViewNorm

    norm = ViewNorm(3)
    z = torch.cat([torch.randn(64, 3) + 5.0, torch.randn(64, 3) * 3.0 - 5.0])
    group = torch.arange(128) // 64
    out = norm(z, group)  # training mode: each group standardised by its own batch statistics
    for g in (0, 1):
        assert torch.allclose(out[group == g].mean(0), torch.zeros(3), atol=1e-5)
        assert torch.allclose(out[group == g].var(0, unbiased=False), torch.ones(3), atol=1e-4)
    norm.eval()
    assert torch.allclose(norm(z[:2], torch.tensor([0, 0])), norm.norms[0](z[:2]))
    assert torch.allclose(norm(z[:2], torch.tensor([1, 1])), norm.norms[1](z[:2]))


def test_z_norm_values():
    from mvbench.encoders.vipila import ViPILAEncoder

    assert ViPILAEncoder(z_norm=True, **TINY).z_norm == "batch" and ViPILAEncoder(z_norm=False, **TINY).z_norm == "none"
    with pytest.raises(MvbenchError, match="'batch', 'view' or 'none', got 'layer'"):
        ViPILAEncoder(z_norm="layer", **TINY)
    enc = ViPILAEncoder(z_norm="view", **TINY)
    with pytest.raises(MvbenchError, match="needs batch_size >= 4, got 2"):
        enc.training_loss({k: torch.zeros(2, 64, 64, 3, dtype=torch.uint8) for k in ("ego_t", "ego_tk", "exo_t", "exo_tk")}
                          | {"weight": torch.ones(2)})  # fmt: skip


def test_cross_view_cosine_separates_the_transition_from_each_views_offset():
    """Latents = a per-view offset + a per-transition signal shared by both views."""
    from mvbench.encoders.vipila_eval import cross_view_cosine

    signal = torch.randn(64, 8, generator=torch.Generator().manual_seed(0))
    offsets = {"wrist": torch.full((8,), 10.0), "front": torch.cat([torch.full((4,), 10.0), torch.full((4,), -10.0)])}

    class Fake:
        ego, exo = "wrist", "front"

        def eval(self):
            return self

        def latent_action(self, o_t, o_tk, view):
            return offsets[view] + signal[torch.as_tensor(o_t[:, 0, 0, 0]).long()]

    idx = np.arange(64, dtype=np.uint8)[:, None, None, None] * np.ones((1, 2, 2, 3), np.uint8)
    r = cross_view_cosine(Fake(), {"ego_t": idx, "ego_tk": idx, "exo_t": idx, "exo_tk": idx})
    assert r["cosine_centred"] > 0.95 and abs(r["cosine_centred_mismatched"]) < 0.3
    assert abs(r["cosine"]) < 0.1 and abs(r["view_mean_cosine"]) < 0.1  # orthogonal offsets hide the match
    assert r["offset_to_spread"] == pytest.approx(40.0 / 8**0.5, rel=0.15)  # |(0,0,0,0,20,20,20,20)| / |N(0, I_8)|
    # isotropic latents use most of their 8 directions; the offsets move the mean, not the spread
    assert 5 < r["participation_ratio_ego"] <= 8 and r["top_pc_share_ego"] < 0.35


def test_latent_health_tells_collapsed_latents_from_spread_ones():
    from mvbench.encoders.vipila_eval import latent_health

    g = torch.Generator().manual_seed(0)
    line = torch.randn(200, 1, generator=g) * torch.ones(1, 32) + 1e-3 * torch.randn(200, 32, generator=g)
    spread = torch.randn(200, 32, generator=g)
    assert latent_health(line)["participation_ratio"] == pytest.approx(1.0, abs=0.05)
    assert latent_health(line)["top_pc_share"] > 0.99
    assert latent_health(spread)["participation_ratio"] > 20
    assert latent_health(torch.ones(10, 4)) == {"participation_ratio": 0.0, "top_pc_share": 1.0}


def test_seed_summary_pairs_the_two_encoders_per_seed(tmp_path):
    """scripts/summarise_vipila.py: per-seed differences, the count ahead, a t-interval; refuses mixed budgets."""
    import importlib.util
    import json
    from pathlib import Path

    path = Path(__file__).parents[1] / "scripts" / "summarise_vipila.py"
    spec = importlib.util.spec_from_file_location("summarise_vipila", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)

    def write(name, seed, encoders, steps=300):
        f = tmp_path / name
        f.write_text(json.dumps({"seed": seed, "encoders": {e: {"steps": steps, "cosine": c, "cosine_centred": c + 0.5}
                                                            for e, c in encoders.items()}}))  # fmt: skip
        return str(f)

    files = [write("a.json", 0, {"vipila": 0.3, "vipila-self-view": 0.1}),
             write("b.json", 1, {"vipila": 0.2}), write("c.json", 1, {"vipila-self-view": 0.25}),
             write("d.json", 2, {"vipila": 0.6, "vipila-self-view": 0.2})]  # fmt: skip
    s = mod.summarise(mod.load_runs(files))
    raw = s["measures"]["raw"]
    assert s["seeds"] == [0, 1, 2] and raw["diff"] == [0.2, -0.05, 0.4] and raw["ahead"] == 2
    assert raw["diff_ci95"][0] < raw["mean_diff"] < raw["diff_ci95"][1] and abs(raw["mean_diff"] - 0.55 / 3) < 1e-9
    assert s["measures"]["centred"]["diff"] == raw["diff"]
    with pytest.raises(SystemExit, match="different budgets"):
        mod.load_runs(files + [write("e.json", 3, {"vipila": 0.1, "vipila-self-view": 0.0}, steps=900)])
    with pytest.raises(SystemExit, match="seed 1: no vipila-self-view"):
        mod.load_runs(files[1:2])
    other = tmp_path / "f.json"
    other.write_text(json.dumps({**json.loads(Path(files[0]).read_text()), "seed": 4, "settings": {"z_norm": False}}))
    with pytest.raises(SystemExit, match="different --set settings"):
        mod.load_runs(files + [str(other)])


def test_frozen_statistics_come_from_the_true_pairs_when_the_data_has_them(tiny_demos, unpaired, monkeypatch):
    """Code version 2: with paired and pseudo-paired sources, finish_training draws its batches from the true
    pairs alone (the pseudo-pairs' exo latents come from other episodes), and training goes on with every source."""
    from mvbench.encoders.vipila import ViPILAEncoder

    paired = DemoData.load(tiny_demos)
    mixed = DemoData(paired.root, paired.episodes + unpaired.episodes, paired.config)
    enc = ViPILAEncoder.from_demos(mixed, **TINY)
    before = list(enc.sources(mixed))
    assert {s.paired for s in before} == {True, False}
    seen = []
    real = enc.sample_batch

    def spy(demos, rng, batch_size):
        seen.append({s.paired for s in enc.sources(demos)})
        return real(demos, rng, batch_size)

    monkeypatch.setattr(enc, "sample_batch", spy)
    info = enc.finish_training(mixed, np.random.default_rng(0), 4, batches=3)
    assert seen == [{True}] * 3 and info["z_norm_recalibrated_on"] == "pairs"
    assert enc.sources(mixed) == before  # training (and a resumed run) sees every source again
