"""scripts/sweep_queue.sh: sweeps one after another in one time budget, the next only once one is whole."""

import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

# A stand-in for scripts/sweep_session.sh: logs its arguments and ends as the real one does, with the sweep's exit
# status in its last line (here the config file's first line).
STAND_IN = """#!/usr/bin/env bash
echo "$1 $2 $3" >> "$CALLS"
echo "kept 3 cells in $3 (sweep exit status $(head -n 1 "$1"); 124: the time limit)"
"""


def _queue(tmp_path, limit, statuses):
    session = tmp_path / "session.sh"
    session.write_text(STAND_IN)
    configs = []
    for i, status in enumerate(statuses):
        path = tmp_path / f"sweep{i}.yaml"
        path.write_text(f"{status}\n")
        configs.append(str(path))
    calls = tmp_path / "calls.txt"
    calls.touch()
    out = subprocess.run(["bash", "scripts/sweep_queue.sh", str(limit), "keep", *configs], cwd=REPO, text=True,
                         capture_output=True, env={"PATH": "/usr/bin:/bin", "SWEEP_SESSION": str(session),
                                                   "CALLS": str(calls)})  # fmt: skip
    return out, [line.split() for line in calls.read_text().splitlines()]


def test_the_next_sweep_starts_only_once_the_one_before_is_whole(tmp_path):
    out, calls = _queue(tmp_path, 3600, [0, 124, 0])
    assert out.returncode == 0, out.stderr
    assert [Path(c[0]).name for c in calls] == ["sweep0.yaml", "sweep1.yaml"]  # sweep2 waits for sweep1
    assert [c[2] for c in calls] == ["keep/sweep0-sweep", "keep/sweep1-sweep"]
    assert all(3500 <= int(c[1]) <= 3600 for c in calls)  # each gets the seconds left
    assert "sweep1.yaml did not finish (sweep exit status 124); the queue stops here" in out.stdout


def test_too_little_time_starts_nothing_and_bad_arguments_are_one_line(tmp_path):
    out, calls = _queue(tmp_path, 200, [0])
    assert out.returncode == 0 and calls == [] and "under 5 minutes left" in out.stdout
    for args, message in ((["ten", "keep", "x.yaml"], "SECONDS must be a whole number of seconds, not 'ten'"),
                          (["60", "keep", str(tmp_path / "none.yaml")], "no sweep config"),
                          (["60"], "usage:")):  # fmt: skip
        bad = subprocess.run(["bash", "scripts/sweep_queue.sh", *args], cwd=REPO, text=True, capture_output=True)
        assert bad.returncode == 2 and message in bad.stderr and len(bad.stderr.strip().splitlines()) == 1


def test_a_whole_queue_says_so(tmp_path):
    out, calls = _queue(tmp_path, 3600, [0, 0])
    assert len(calls) == 2 and out.stdout.count("is whole") == 2


# A stand-in for `mvbench sweep` stopped before its first cell (a long pretraining): it writes its cost line only.
STOPPED_SWEEP = """#!/usr/bin/env bash
mkdir -p "$OUT_DIR"
echo '{"wall_s": 300, "interrupted": true}' >> "$OUT_DIR/sweep-cost.jsonl"
exit 130
"""


def test_a_session_stopped_before_its_first_cell_keeps_its_cost_line_and_says_how_it_ended(tmp_path):
    """scripts/sweep_session.sh: with no cells/ yet there is nothing to pack, and that is not an error: the cost
    line is kept (the time was spent) and the last line still names the sweep's exit status for the queue."""
    import sys

    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    (bin_dir / "mvbench").write_text(STOPPED_SWEEP)
    (bin_dir / "mvbench").chmod(0o755)
    (bin_dir / "python").symlink_to(sys.executable)
    out_dir, keep = tmp_path / "out", tmp_path / "keep"
    config = tmp_path / "long.yaml"
    config.write_text(f"out: {out_dir}\n")
    done = subprocess.run(["bash", "scripts/sweep_session.sh", str(config), "0", str(keep)], cwd=REPO, text=True,
                          capture_output=True, env={"PATH": f"{bin_dir}:/usr/bin:/bin", "OUT_DIR": str(out_dir)})  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines()[-1] == f"kept 0 cells in {keep} (sweep exit status 130; 124: the time limit)"
    assert (keep / "sweep-cost.jsonl").read_text() == '{"wall_s": 300, "interrupted": true}\n'
    assert not (keep / "cells.jsonl.gz").exists()
