"""Time the test lanes as a contributor and CI run them, and write docs/evidence/test-lanes.json.

    python scripts/time_test_lanes.py                    # the default lane (the README's second command)
    python scripts/time_test_lanes.py default integration slow

Each lane runs as ``python -m pytest -q --durations=0 [-m LANE]`` in a process of its own, from the
checkout's root; the record holds its wall time, pytest's closing line, the failures, the seconds spent in each
test file (setup, call and teardown summed over its tests), its 30 slowest tests, the exit code,
the commit, the host (mvbench.host.host_info) and the load average before and after (the machine's other
work slows every lane). An existing file keeps the lanes not run this time.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LANES = {"default": [], "integration": ["-m", "integration"], "slow": ["-m", "slow"]}


def run_lane(name: str) -> dict:
    cmd = [sys.executable, "-m", "pytest", "-q", "-rfE", "--durations=0", "-p", "no:cacheprovider", *LANES[name]]
    load0, t0 = os.getloadavg(), time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    lines = proc.stdout.splitlines()
    summary = next((ln.strip("= ") for ln in reversed(lines) if re.search(r"\d+ (passed|failed|error)", ln)), "")
    timed = [ln.split(maxsplit=2) for ln in lines if re.match(r"^\d+\.\d+s (call|setup|teardown)", ln)]
    by_file: dict[str, float] = {}
    for secs, _, test in timed:
        by_file[test.split("::")[0]] = by_file.get(test.split("::")[0], 0.0) + float(secs[:-1])
    failed = [ln for ln in lines if ln.startswith(("FAILED", "ERROR"))]
    print(f"{name}: {wall:.0f} s, {summary}", flush=True)
    return {"command": " ".join(["python", "-m", "pytest", "-q", *LANES[name]]), "wall_s": round(wall, 1),
            "summary": summary, "returncode": proc.returncode, "failed": failed,
            "seconds_by_file": dict(sorted(by_file.items(), key=lambda kv: -kv[1])),
            "slowest": [" ".join(t) for t in timed[:30]],
            "loadavg_before": load0, "loadavg_after": os.getloadavg()}  # fmt: skip


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("lanes", nargs="*", default=["default"], help=f"any of {', '.join(LANES)} (default: default)")
    ap.add_argument("--out", default=str(ROOT / "docs" / "evidence" / "test-lanes.json"))
    args = ap.parse_args(argv)
    bad = [name for name in args.lanes if name not in LANES]
    if bad:
        ap.error(f"unknown lane {bad[0]!r}; valid choices: {', '.join(LANES)}")
    from mvbench.evaluation.results import git_sha
    from mvbench.host import host_info

    out = Path(args.out)
    record = json.loads(out.read_text()) if out.exists() else {"lanes": {}}
    for name in args.lanes:
        record["lanes"][name] = {"git_sha": git_sha(), "date": time.strftime("%Y-%m-%d %H:%M:%S"),
                                 "host": host_info(), **run_lane(name)}  # fmt: skip
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(record, indent=2) + "\n")
    print(f"wrote {out}")
    return record


if __name__ == "__main__":
    main()
