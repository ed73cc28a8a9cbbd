"""The ``state`` encoder, except that the process using it SIGKILLs itself once, right after its first result
cell is written: a kill at a known point of a run, for the resume tests (no race with a watcher).

The results directory is named by ``MVBENCH_TEST_KILL_AFTER_FIRST_CELL`` (inherited by spawned workers); the
first process to see a cell there writes ``killed.json`` beside it (the cells and their mtimes at that moment)
and kills itself, so a re-run, or the sweep's redo of the unit, finds the marker and runs on.
"""

import json
import os
import signal
from pathlib import Path

from mvbench.encoders.baselines import StateEncoder


class KillAfterFirstCell(StateEncoder):
    id = "kill-after-first-cell"

    def encode(self, batch):
        out = os.environ.get("MVBENCH_TEST_KILL_AFTER_FIRST_CELL")
        if out:
            cells, marker = Path(out) / "cells", Path(out) / "killed.json"
            found = sorted(cells.glob("*.json")) if cells.exists() else []
            if found and not marker.exists():
                marker.write_text(json.dumps({p.name: p.stat().st_mtime_ns for p in found}))
                os.kill(os.getpid(), signal.SIGKILL)
        return super().encode(batch)
