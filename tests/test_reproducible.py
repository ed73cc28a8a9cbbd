"""The quick preset (README's main job) gives the same rows, bit for bit, from empty caches on one host.

Two runs of ``mvbench evaluate --encoder vipila``, each in a process of its own with an empty
``MVBENCH_CACHE`` (so the demos are collected, the encoder pretrained and the policy trained twice): the same
weights hash and the same successes in every cell. ``.ci/run`` names the README's own run, made from an
empty cache just before, in ``MVBENCH_QUICKSTART_RESULTS``, so CI runs the preset once more instead of twice.
The slow lane: ~8 minutes a run on 2 cores.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = [pytest.mark.slow, pytest.mark.timeout(3600)]


def quick_preset(root: Path) -> Path:
    """Run the README's main job with an empty cache under ``root``; its results directory."""
    out = root / "eval"
    env = {k: v for k, v in os.environ.items() if k != "MVBENCH_NATIVE_DISPATCH"} | {"MVBENCH_CACHE": str(root / "cache")}
    res = subprocess.run([sys.executable, "-m", "mvbench.cli", "evaluate", "--encoder", "vipila", "--out", str(out)],
                         env=env, capture_output=True, text=True, timeout=3000)  # fmt: skip
    assert res.returncode == 0, res.stderr[-3000:]
    return out


def rows(out: Path) -> dict[str, tuple]:
    """eval view -> what must reproduce: the encoder's weights, the cell, its successes of its episodes."""
    cells = [json.loads(p.read_text()) for p in sorted((out / "cells").glob("*.json"))]
    assert cells, f"no cells in {out}"
    return {c["eval_view"]: (c["weights_hash"], c["cell_hash"], c["successes"], c["n"], c["cpu_capability"])
            for c in cells}  # fmt: skip


def test_the_quick_preset_reproduces_from_empty_caches(tmp_path):
    given = os.environ.get("MVBENCH_QUICKSTART_RESULTS")
    first = Path(given) if given else quick_preset(tmp_path / "first")
    again = quick_preset(tmp_path / "again")
    assert rows(again) == rows(first)
