"""``supervised-state``: the pixel positive control (a CNN that regresses the privileged state from many views)."""

import csv
from pathlib import Path

import numpy as np
import pytest
import torch

from mvbench.data import dataset as ds
from mvbench.data.demos import DemoData
from mvbench.encoders.base import Pretrainable, to_unit_float
from mvbench.encoders.check import check_encoder, sample_batch
from mvbench.encoders.registry import build_encoder, encoder_class
from mvbench.encoders.supervised_state import SupervisedStateEncoder
from mvbench.encoders.weights import load_encoder, read_config, save_encoder
from mvbench.errors import MvbenchError
from mvbench.train.pretrain import PretrainConfig, pretrain

ENV = "MultiView-ButtonPress-v0"
SMALL = {"channels": (8, 16, 32, 32), "dim": 64}  # a narrower net for the learning test: seconds, not minutes


def _episode(rng: np.random.Generator, steps: int = 30) -> ds.Episode:
    """A toy episode: the state is a square's position (x, y in pixels), a padded zero and a constant; view
    ``a`` shows the square on a dark ground, view ``b`` the same scene mirrored on a grey one (another camera)."""
    xy = np.clip(rng.uniform(8, 48, size=2) + np.cumsum(rng.normal(0, 2.0, size=(steps, 2)), axis=0), 4, 52)
    a = np.full((steps, 64, 64, 3), 20, np.uint8)
    b = np.full((steps, 64, 64, 3), 120, np.uint8)
    for t, (x, y) in enumerate(xy.astype(int)):
        a[t, y : y + 8, x : x + 8] = (255, 200, 40)
        b[t, y : y + 8, 56 - x : 64 - x] = (40, 255, 200)
    state = np.concatenate([xy, np.zeros((steps, 1)), np.full((steps, 1), 3.0)], axis=1)
    z = np.zeros((steps, 1))
    return ds.Episode(actions=np.zeros((steps, 4)), rewards=z[:, 0], dones=z[:, 0].astype(bool), states=z,
                      images={"a": a, "b": b}, proprio=z, success=z[:, 0].astype(bool), cameras={}, seed=0,
                      instruction="", privileged=state)  # fmt: skip


def _toy(n: int, seed: int) -> DemoData:
    rng = np.random.default_rng(seed)
    return DemoData(Path("toy"), [_episode(rng) for _ in range(n)], {})


def test_the_registry_builds_it_and_pretrain_can_train_it():
    enc = build_encoder("supervised-state")
    assert isinstance(enc, SupervisedStateEncoder) and issubclass(encoder_class("supervised-state"), Pretrainable)
    assert enc.feature_dim == 256 and enc.views is None


def test_features_have_the_declared_shape_for_any_view():
    enc = build_encoder("supervised-state")
    check_encoder(enc, views=("front", "top", "wrist"))
    with torch.no_grad():
        out = enc.encode(sample_batch(["front", "some-new-view"], batch=3))
    assert {v: tuple(f.shape) for v, f in out.per_view.items()} == {"front": (3, 256), "some-new-view": (3, 256)}
    assert tuple(out.fused.shape) == (3, enc.fused_dim(["front", "some-new-view"])) == (3, 512)


def test_targets_are_standardised_on_the_training_data_and_constant_dimensions_left_out():
    demos = _toy(3, seed=0)
    enc = SupervisedStateEncoder.from_demos(demos)
    states = np.concatenate([ep.privileged for ep in demos.episodes])
    assert enc.state_dim == 4 and enc.image_size == 64
    np.testing.assert_allclose(enc.state_mean.numpy(), states.mean(0), rtol=1e-6)
    np.testing.assert_allclose(enc.state_scale.numpy()[:2], states.std(0)[:2], rtol=1e-6)
    assert enc.target_mask.tolist() == [1.0, 1.0, 0.0, 0.0]
    no_state = DemoData(Path("toy"), [ds.Episode(**{**vars(demos.episodes[0]), "privileged": None})], {})
    with pytest.raises(MvbenchError, match="lacks"):
        SupervisedStateEncoder.from_demos(no_state)


def test_the_state_regression_beats_the_mean_on_held_out_episodes(one_torch_thread):
    """A short seeded training on toy episodes: held-out R² of the state from the features, in both views."""
    train, test = _toy(8, seed=0), _toy(3, seed=1)
    torch.manual_seed(0)
    enc = SupervisedStateEncoder.from_demos(train, **SMALL)
    opt = torch.optim.AdamW(enc.parameters(), lr=2e-3)
    rng = np.random.default_rng(0)
    losses = []
    for _ in range(150):
        loss, _ = enc.training_loss(enc.sample_batch(train, rng, 32))
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert np.mean(losses[-10:]) < 0.5 * np.mean(losses[:10])
    enc.freeze()
    truth = np.concatenate([ep.privileged for ep in test.episodes])[:, :2]
    for view in ("a", "b"):
        x = to_unit_float(torch.as_tensor(np.concatenate([ep.images[view] for ep in test.episodes])))
        with torch.no_grad():
            pred = enc.predict_state(x).numpy()[:, :2]
        r2 = 1 - ((pred - truth) ** 2).sum(0) / ((truth - truth.mean(0)) ** 2).sum(0)
        assert (r2 > 0.5).all(), (view, r2)


def test_mvbench_pretrain_lowers_the_loss_and_the_checkpoint_round_trips(tiny_demos, tmp_path, one_torch_thread):
    out = pretrain(PretrainConfig("supervised-state", str(tiny_demos), str(tmp_path / "sup"), steps=100, batch_size=16,
                                  encoder_config=SMALL), progress=False)  # fmt: skip
    rows = list(csv.DictReader(open(out / "loss.csv")))
    first = np.mean([float(r["loss"]) for r in rows[:10]])
    last = np.mean([float(r["loss"]) for r in rows[-10:]])
    assert last < 0.8 * first, (first, last)
    assert read_config(out)["config"]["state_dim"] == 39  # Reach's privileged state
    a, b = load_encoder(out, expect_id="supervised-state").freeze(), load_encoder(out).freeze()
    assert torch.count_nonzero(a.target_mask) < 39 and not torch.equal(a.state_mean, torch.zeros(39))
    batch = sample_batch(["front", "wrist"], batch=3)
    with torch.no_grad():
        assert torch.equal(a.encode(batch).fused, b.encode(batch).fused)
    # a save of the loaded encoder loads to the same features and the same standardisation
    again = load_encoder(save_encoder(a, tmp_path / "again")).freeze()
    with torch.no_grad():
        assert torch.equal(again.encode(batch).fused, a.encode(batch).fused)
        x = to_unit_float(torch.as_tensor(batch["front"]))
        assert torch.equal(again.predict_state(x), a.predict_state(x))


def test_its_default_checkpoint_is_pretrained_on_every_orbit_view_under_large_jitter(tmp_path, monkeypatch,
                                                                                      mvbench_cache):  # fmt: skip
    import mvbench.data.demo_sets
    import mvbench.train.pretrain
    from mvbench.train.quick import PRETRAIN_DEMOS, checkpoint_path, default_checkpoint

    asked = []
    monkeypatch.setattr(mvbench.data.demo_sets, "demo_set", lambda *a, **k: asked.append(a[:4]) or tmp_path / "data")
    monkeypatch.setattr(mvbench.train.pretrain, "pretrain", lambda cfg, progress=True: Path(cfg.out))
    ours = default_checkpoint("supervised-state", ENV, progress=False)
    default_checkpoint("mae", ENV, progress=False)
    assert asked == [(ENV, 50, ["front", "left", "right", "top"], "large"),
                     (ENV, PRETRAIN_DEMOS, ["front", "wrist"], "small")]  # fmt: skip
    assert ours == checkpoint_path("supervised-state", ENV) and ours.name.startswith(f"supervised-state-{ENV}-")
    from mvbench.envs.registry import get_task

    nav = SupervisedStateEncoder.default_pretrain_data(get_task("MultiView-SocialNav-v0"))
    assert nav["views"] == ["top"]  # navigation's one orbit view (ego and chase are mounted)


def _other_task(n: int, seed: int) -> DemoData:
    """A second toy task whose state has other dimensions: the square's (y, x) scaled by 10 and a constant."""
    import dataclasses

    toy = _toy(n, seed)
    episodes = [dataclasses.replace(ep, privileged=np.stack([10 * ep.privileged[:, 1], 10 * ep.privileged[:, 0],
                                                             np.ones(len(ep))], axis=1)) for ep in toy.episodes]
    return DemoData(Path("other"), episodes, {})


def test_several_tasks_get_a_head_slot_each_standardised_on_their_own_frames():
    one, two = _toy(3, seed=0), _other_task(2, seed=5)
    both = DemoData._merge([one, two])
    assert [list(i) for i in both.task_episodes()] == [[0, 1, 2], [3, 4]]
    enc = SupervisedStateEncoder.from_demos(both)
    assert enc.task_dims == (4, 3) and enc.state_dim == 7 and enc.config()["task_dims"] == [4, 3]
    assert "task_dims" not in SupervisedStateEncoder.from_demos(one).config()  # one task: the config as before
    second = np.concatenate([ep.privileged for ep in two.episodes])
    np.testing.assert_allclose(enc.state_mean.numpy()[4:], second.mean(0), rtol=1e-6)
    np.testing.assert_allclose(enc.state_scale.numpy()[4:6], second.std(0)[:2], rtol=1e-6)
    assert enc.target_mask.tolist() == [1.0, 1.0, 0.0, 0.0, 1.0, 1.0, 0.0]
    batch = enc.sample_batch(both, np.random.default_rng(0), 2000)
    tasks = batch["task"].numpy()
    assert abs(tasks.mean() - 0.5) < 0.05  # equal shares although the first task has more frames
    assert not batch["state"][tasks == 0, 4:].any() and not batch["state"][tasks == 1, :4].any()
    # predicting each task's mean state costs 1, whatever the task: each sample is over its own varying dims
    with torch.no_grad():
        enc.head.weight.zero_()
        enc.head.bias.zero_()
        target = (batch["state"] - enc.state_mean) / enc.state_scale
        err = enc.standardised_error(batch)
    assert not err[tasks == 0, 4:].any() and not err[tasks == 1, :4].any()
    expected = np.mean([target[i, 0:2].pow(2).mean().item() if k == 0 else target[i, 4:6].pow(2).mean().item()
                        for i, k in enumerate(tasks)])  # fmt: skip
    np.testing.assert_allclose(enc.training_loss(batch)[0].item(), expected, rtol=1e-5)
    with pytest.raises(MvbenchError, match="2 task slots; the data has 1"):
        enc.sample_batch(one, np.random.default_rng(0), 4)


def test_a_multi_task_network_learns_each_tasks_state_and_round_trips(one_torch_thread, tmp_path):
    train = DemoData._merge([_toy(8, seed=0), _other_task(8, seed=2)])
    tests = [_toy(3, seed=1), _other_task(3, seed=3)]
    torch.manual_seed(0)
    enc = SupervisedStateEncoder.from_demos(train, **SMALL)
    opt = torch.optim.AdamW(enc.parameters(), lr=2e-3)
    rng = np.random.default_rng(0)
    for _ in range(200):
        loss, _ = enc.training_loss(enc.sample_batch(train, rng, 32))
        opt.zero_grad()
        loss.backward()
        opt.step()
    enc.freeze()
    again = load_encoder(save_encoder(enc, tmp_path / "multi")).freeze()
    for task, test in enumerate(tests):
        truth = np.concatenate([ep.privileged for ep in test.episodes])[:, :2]
        x = to_unit_float(torch.as_tensor(np.concatenate([ep.images["a"] for ep in test.episodes])))
        with torch.no_grad():
            pred = enc.predict_state(x, task).numpy()
            assert pred.shape[1] == (4, 3)[task] and torch.equal(again.predict_state(x, task), enc.predict_state(x, task))
        r2 = 1 - ((pred[:, :2] - truth) ** 2).sum(0) / ((truth - truth.mean(0)) ** 2).sum(0)
        assert (r2 > 0.5).all(), (task, r2)


def test_the_head_variant_reads_the_same_checkpoint_and_encodes_the_standardised_state(tiny_demos, tmp_path,
                                                                                     one_torch_thread):  # fmt: skip
    # supervised-state-head: the diagnostic that tells "the network does not see the state off-view" from "the
    # policy reads the other directions of its features"; fails without the weights_of plumbing
    from mvbench.evaluation.frozen import check_input, load_frozen
    from mvbench.train.quick import checkpoint_path

    out = pretrain(PretrainConfig("supervised-state", str(tiny_demos), str(tmp_path / "sup"), steps=5, batch_size=8,
                                  encoder_config=SMALL), progress=False)  # fmt: skip
    base, head = load_frozen("supervised-state", str(out)), load_frozen("supervised-state-head", str(out))
    assert type(head).__name__ == "SupervisedStateHeadEncoder" and head.weights_hash == base.weights_hash
    assert head.feature_dim == 39
    batch = sample_batch(["front", "wrist"], batch=3)
    x = to_unit_float(torch.as_tensor(batch["front"]))
    with torch.no_grad():
        f = head.encode(batch).per_view["front"]
        assert f.shape == (3, 39) and torch.count_nonzero(f[:, head.target_mask == 0]) == 0  # constant dims: 0
        state = f * head.state_scale + head.state_mean
        varying = head.target_mask == 1
        torch.testing.assert_close(state[:, varying], base.predict_state(x)[:, varying])
    # its default checkpoints are supervised-state's (one pretraining serves both)
    assert checkpoint_path("supervised-state-head", ENV) == checkpoint_path("supervised-state", ENV)
    with pytest.raises(MvbenchError, match="holds encoder 'supervised-state', not 'mae'"):
        load_frozen("mae", str(out))
    # evaluate's (and so a sweep's) check before anything is built takes the checkpoint too (it refused it once,
    # failing every supervised-state-head unit of a sweep), and still refuses it for another encoder
    assert check_input("supervised-state-head", str(out), ["front"], 64).id == "supervised-state-head"
    with pytest.raises(MvbenchError, match="holds encoder 'supervised-state', not 'tcn'$"):
        check_input("tcn", str(out), ["front"], 64)
