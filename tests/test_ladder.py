"""The sanity ladder on the quick preset: the benchmark must discriminate (slow: ~15 min on 2 cores).

The published numbers are in docs/evaluation.md; this guards them.
"""

import pytest

from mvbench.diagnostics.ladder import rungs
from mvbench.evaluation.evaluate import EvalConfig, evaluate

VOLATILE = ("date", "wall_s", "git_sha")


@pytest.mark.slow
@pytest.mark.timeout(3600)
def test_sanity_ladder_on_the_quick_preset(tmp_path, monkeypatch):
    monkeypatch.setenv("MVBENCH_CACHE", str(tmp_path / "cache"))
    state = evaluate(EvalConfig(encoder="state", out=str(tmp_path / "state")), progress=False)
    pixels = evaluate(EvalConfig(encoder="pixels", out=str(tmp_path / "pixels")), progress=False)
    assert len(state) == 5 and len(pixels) == 5
    cells = {enc: [(r["eval_view"], r["success"]) for r in rows] for enc, rows in (("state", state), ("pixels", pixels))}
    assert all(rungs(state, pixels).values()), (rungs(state, pixels), cells)
    assert all(r["ci_low"] <= r["success"] <= r["ci_high"] for r in state + pixels)

    again = evaluate(EvalConfig(encoder="pixels", out=str(tmp_path / "pixels-again")), progress=False)
    strip = lambda rows: [{k: v for k, v in r.items() if k not in VOLATILE} for r in rows]  # noqa: E731
    assert strip(again) == strip(pixels)


def test_the_rungs_read_the_cells():
    """Each rung fails on the cell that breaks it (synthetic rows, no evaluation)."""

    def rows(*cells):
        return [{"eval_view": v, "shift_deg": d, "success": s} for v, d, s in cells]

    state = rows(("front", 0, 0.9), ("front@+30", 30, 0.85), ("left", 60, 0.8))
    pixels = rows(("front", 0, 0.75), ("front@+30", 30, 0.5), ("left", 60, 0.1))
    assert all(rungs(state, pixels).values())
    assert rungs(rows(("front", 0, 0.9), ("left", 60, 0.75)), pixels) == {
        "state >= 0.8 in every cell": False, "pixels >= 0.7 in view": True,
        "pixels >= 0.2 lower at every cell >= 30 deg": True,
    }  # fmt: skip
    assert not rungs(state, rows(("front", 0, 0.65), ("left", 60, 0.0)))["pixels >= 0.7 in view"]
    assert not rungs(state, rows(("front", 0, 0.75), ("front@+30", 30, 0.6)))["pixels >= 0.2 lower at every cell >= 30 deg"]
    assert not rungs(state, rows(("front", 0, 0.75), ("front@+20", 20, 0.0)))["pixels >= 0.2 lower at every cell >= 30 deg"]
