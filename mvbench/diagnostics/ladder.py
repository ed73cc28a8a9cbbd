"""The sanity ladder: can the benchmark tell a viewpoint-blind encoder from a viewpoint-bound one?

With the quick preset's protocol (BC on 50 demos from ``front``, 20 episodes per cell at front,
front@+10, +20, +30 and left), on any env, the ladder's three rungs:

1. the ``state`` oracle succeeds in every cell (>= 0.8): the task, the demos and the policy class are learnable;
2. raw ``pixels`` succeed in view (>= 0.7): the images carry what the policy needs;
3. ``pixels`` drop by >= 0.2 at every cell shifted >= 30 degrees: the shifts are hard for an encoder
   that is not viewpoint-robust.

``scripts/sanity_ladder.py`` runs it on any env; tests/test_ladder.py holds it on the quick preset's.
``demos`` is the one knob: an env whose expert episodes are short gives the policy few transitions from 50
demos (FetchReach: 7.6 steps each, 380 in all, against ButtonPress's 2,980), so its ladder may be run on
more; docs/evaluation.md says which count each published ladder used.
"""

from __future__ import annotations

from pathlib import Path

from mvbench.evaluation.evaluate import EvalConfig, evaluate

STATE_MIN, PIXELS_HOME_MIN, DROP_MIN, FAR_DEG = 0.8, 0.7, 0.2, 29.9


def rungs(state: list[dict], pixels: list[dict], home: str = "front") -> dict[str, bool]:
    """Which rungs hold for these ``state`` and ``pixels`` rows (``home``: the training view's cell)."""
    by_view = {r["eval_view"]: r for r in pixels}
    far = [r for r in pixels if r["shift_deg"] >= FAR_DEG]
    return {
        "state >= 0.8 in every cell": bool(state) and all(r["success"] >= STATE_MIN for r in state),
        "pixels >= 0.7 in view": by_view[home]["success"] >= PIXELS_HOME_MIN,
        "pixels >= 0.2 lower at every cell >= 30 deg": bool(far)
        and all(by_view[home]["success"] - r["success"] >= DROP_MIN for r in far),
    }


def run_ladder(
    env: str, out: str | Path, demos: int = 50, progress: bool = True
) -> tuple[dict[str, list[dict]], dict[str, bool]]:
    """Evaluate ``state`` and ``pixels`` on ``env`` from ``demos`` demos (cells kept under ``out``, so a re-run
    resumes)."""
    rows = {
        enc: evaluate(EvalConfig(encoder=enc, env=env, demos=demos, out=str(Path(out) / enc)), progress=progress)
        for enc in ("state", "pixels")
    }
    return rows, rungs(rows["state"], rows["pixels"])
