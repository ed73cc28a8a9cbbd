"""Where the time goes: nested stage totals, merged across processes, and the stages a run records."""

from __future__ import annotations

import time

import pytest

from mvbench import timing
from mvbench.evaluation.evaluate import EvalConfig, evaluate


def test_nested_stages_are_counted_apart_and_parents_include_children():
    timing.reset()
    with timing.timed("episodes"):
        with timing.timed("render"):
            time.sleep(0.02)
        with timing.timed("render"):
            pass
    with timing.timed("demos"):
        with timing.timed("render"):
            time.sleep(0.01)
    snap = timing.snapshot()
    assert set(snap) == {"episodes", "episodes/render", "demos", "demos/render"}
    assert snap["episodes/render"]["calls"] == 2 and snap["demos/render"]["calls"] == 1
    assert snap["episodes"]["s"] >= snap["episodes/render"]["s"] >= 0.02
    assert snap["demos/render"]["s"] >= 0.01
    report = timing.format_report(snap, wall=1.0)
    assert "  render" in report and "(other)" in report and "wall time" in report
    merged = timing.merge([snap, snap])
    assert merged["episodes/render"]["calls"] == 4
    assert merged["demos"]["s"] == pytest.approx(2 * snap["demos"]["s"])
    timing.reset()
    assert timing.snapshot() == {}


def test_a_stage_that_raises_is_still_counted():
    timing.reset()
    with pytest.raises(ValueError), timing.timed("policy training"):
        raise ValueError
    assert timing.snapshot()["policy training"]["calls"] == 1
    with timing.timed("next"):  # the stack was unwound: not recorded as policy training/next
        pass
    assert "next" in timing.snapshot()


def test_an_evaluation_records_every_stage_of_its_cost(tmp_path, mvbench_cache):
    timing.reset()
    evaluate(EvalConfig(encoder="random-cnn", env="MultiView-Reach-v0", train_views="front", eval_views="front",
                        demos=2, episodes=1, budget=20, out=str(tmp_path)), progress=False)  # fmt: skip
    snap = timing.snapshot()
    for stage in ("demos", "demos/render", "demos/physics", "encoding", "policy training", "episodes",
                  "episodes/render", "episodes/physics", "episodes/encode", "episodes/act"):  # fmt: skip
        assert snap.get(stage, {}).get("calls", 0) > 0, (stage, sorted(snap))
    # one call of each per step of the episode (plus the reset's render)
    assert snap["episodes/act"]["calls"] == snap["episodes/physics"]["calls"] == snap["episodes/encode"]["calls"]
    assert snap["episodes/render"]["calls"] == snap["episodes/physics"]["calls"] + 1
