"""Held-out data shares no env seed with training data: demos (and the default checkpoints pretrained on
them), evaluation episodes and probe episodes draw from disjoint seed ranges."""

import pytest

from mvbench.data.demo_sets import DEMO_SEED
from mvbench.diagnostics.probe import PROBE_SEED, ProbeConfig
from mvbench.errors import MvbenchError
from mvbench.evaluation.closed_loop import EVAL_SEED, SPLITS, eval_seeds
from mvbench.evaluation.evaluate import EvalConfig
from mvbench.train.quick import PRETRAIN_DEMOS


def test_quick_preset_evaluates_on_seeds_no_demo_has():
    cfg = EvalConfig(encoder="vipila")
    trained_on = set(range(DEMO_SEED, DEMO_SEED + max(cfg.demos, PRETRAIN_DEMOS)))
    for run_seed in range(10):
        assert trained_on.isdisjoint(eval_seeds(run_seed, cfg.episodes))
    assert EVAL_SEED > DEMO_SEED + 10 * cfg.demos  # room for much larger demo sets


def test_probe_episodes_are_neither_demos_nor_evaluation_episodes(monkeypatch, tmp_path):
    import mvbench.data.collect

    seen = {}

    def fake_collect(cc, progress=True):
        seen["seed"] = cc.seed
        raise RuntimeError("stop after recording the config")

    monkeypatch.setenv("MVBENCH_CACHE", str(tmp_path))
    monkeypatch.setattr(mvbench.data.collect, "collect", fake_collect)
    from mvbench.diagnostics.probe import _collect

    cfg = ProbeConfig(encoder="pixels")
    try:
        _collect(cfg, ["front"], 64, progress=False)
    except RuntimeError:
        pass
    probe_seeds = set(range(seen["seed"], seen["seed"] + cfg.episodes))
    assert seen["seed"] == PROBE_SEED + cfg.seed
    assert probe_seeds.isdisjoint(range(DEMO_SEED, DEMO_SEED + 1000))
    assert min(probe_seeds) > max(eval_seeds(9_899, 1000))  # any run seed below 9,900, any episode count


def test_validation_episodes_share_no_seed_with_test_episodes_demos_or_probes():
    from mvbench.diagnostics.probe import PROBE_SEED

    test = {s for r in range(100) for s in eval_seeds(r, 1000, "test")}
    validation = {s for r in range(100) for s in eval_seeds(r, 1000, "validation")}
    assert eval_seeds(3, 5) == eval_seeds(3, 5, "test")  # the default: every cell recorded before splits
    assert test.isdisjoint(validation)
    assert min(validation) > max(test) and min(validation) > PROBE_SEED + 1_000_000
    assert set(range(DEMO_SEED, DEMO_SEED + 10_000)).isdisjoint(validation)
    with pytest.raises(MvbenchError, match="unknown split 'val'.*valid choices: test, validation"):
        eval_seeds(0, 1, "val")
    assert set(SPLITS) == {"test", "validation"}
