#!/usr/bin/env bash
# One session's share of a sweep longer than a session (docs/sweeps.md, "A sweep over several sessions").
#
#     bash scripts/sweep_session.sh CONFIG [SECONDS [KEEP]]
#     bash scripts/sweep_session.sh leaderboard/sweeps/v2.yaml 9000 ../main/docs/evidence/v2-sweep
#
# Run it from a clean checkout (cells record the commit; a tracked file changed marks them +dirty). It restores
# the cells and cost lines kept in KEEP (default docs/evidence/<config name>-sweep) into the config's `out`,
# runs `mvbench sweep CONFIG --workers 2` until it ends or SECONDS pass (0, the default: no limit; then SIGTERM,
# which the sweep records as interrupted and resumes from), and writes them back into KEEP: the cells as one
# archive (python -m mvbench.reports.archive), the cost lines of every session so far as sweep-cost.jsonl, so
# that `mvbench sweep CONFIG --cost` and the breakdown add up over sessions. Commit KEEP afterwards. Pass a KEEP
# outside this checkout to keep it clean for a second run in the same session. ENCODERS=a,b runs only those
# encoders' units (mvbench sweep --encoders).
set -euo pipefail
cd "$(dirname "$0")/.."
config=$1
limit=${2:-0}
name=$(basename "$config" .yaml)
keep=${3:-docs/evidence/$name-sweep}
out=$(python -c "import sys, yaml; print(yaml.safe_load(open(sys.argv[1]))['out'])" "$config")
mkdir -p "$out" "$keep"
if [ -f "$keep/cells.jsonl.gz" ]; then
  python -m mvbench.reports.archive unpack "$keep/cells.jsonl.gz" --out "$out"
fi
if [ -f "$keep/sweep-cost.jsonl" ] && [ ! -s "$out/sweep-cost.jsonl" ]; then
  cp "$keep/sweep-cost.jsonl" "$out/sweep-cost.jsonl"   # earlier sessions' lines; this run appends its own
fi
status=0
if [ "$limit" -gt 0 ]; then
  timeout --signal=TERM --kill-after=120 "$limit" mvbench sweep "$config" --workers 2 ${ENCODERS:+--encoders "$ENCODERS"} || status=$?
else
  mvbench sweep "$config" --workers 2 ${ENCODERS:+--encoders "$ENCODERS"} || status=$?
fi
if [ -d "$out/cells" ]; then
  python -m mvbench.reports.archive pack "$out" --out "$keep/cells.jsonl.gz"
fi
if [ -f "$out/sweep-cost.jsonl" ]; then
  cp "$out/sweep-cost.jsonl" "$keep/sweep-cost.jsonl"   # kept even before the first cell: the time is spent
fi
kept=0
if [ -f "$keep/cells.jsonl.gz" ]; then
  kept=$(python -c "import sys; from mvbench.reports.archive import iter_cells; print(sum(1 for _ in iter_cells(sys.argv[1])))" "$keep/cells.jsonl.gz")
fi
echo "kept $kept cells in $keep (sweep exit status $status; 124: the time limit)"
exit 0
