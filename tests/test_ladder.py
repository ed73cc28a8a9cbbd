"""The sanity ladder on the quick preset: the benchmark must discriminate (slow: ~15 min on 2 cores).

The published numbers are in docs/evaluation.md; this guards them.
"""

import pytest

from mvbench.evaluation.evaluate import EvalConfig, evaluate

VOLATILE = ("date", "wall_s", "git_sha")


@pytest.mark.slow
@pytest.mark.timeout(3600)
def test_sanity_ladder_on_the_quick_preset(tmp_path, monkeypatch):
    monkeypatch.setenv("MVBENCH_CACHE", str(tmp_path / "cache"))
    state = evaluate(EvalConfig(encoder="state", out=str(tmp_path / "state")), progress=False)
    assert len(state) == 5 and all(r["success"] >= 0.8 for r in state), [(r["eval_view"], r["success"]) for r in state]

    pixels = evaluate(EvalConfig(encoder="pixels", out=str(tmp_path / "pixels")), progress=False)
    by_view = {r["eval_view"]: r for r in pixels}
    home = by_view["front"]
    assert home["success"] >= 0.7
    far = [r for r in pixels if r["shift_deg"] >= 29.9]
    assert far and all(home["success"] - r["success"] >= 0.2 for r in far), [
        (r["eval_view"], r["success"]) for r in far
    ]
    assert all(r["ci_low"] <= r["success"] <= r["ci_high"] for r in state + pixels)

    again = evaluate(EvalConfig(encoder="pixels", out=str(tmp_path / "pixels-again")), progress=False)
    strip = lambda rows: [{k: v for k, v in r.items() if k not in VOLATILE} for r in rows]  # noqa: E731
    assert strip(again) == strip(pixels)
