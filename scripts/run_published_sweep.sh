#!/usr/bin/env bash
# The published leaderboard's sweep (leaderboard/sweeps/published.yaml), run over several sessions on
# machines that keep nothing but the repository: the finished cells (packed into one archive, cells.jsonl.gz:
# mvbench/reports/archive.py) and the sweep's cost lines are kept in docs/evidence/published-sweep/ and
# committed, and each session restores them before it resumes.
#
#   scripts/run_published_sweep.sh run        # in a clean checkout: unpack the kept cells, resume the sweep
#   scripts/run_published_sweep.sh keep DEST  # pack finished cells (with those DEST keeps already) and copy the
#                                             # cost lines into DEST/docs/evidence/published-sweep
#   scripts/run_published_sweep.sh stop       # SIGTERM the running sweep: it writes its cost line ("interrupted")
#
# WORKERS (default 2) sets --workers. A unit whose cells are all kept is not pretrained again (docs/sweeps.md,
# "Resume on another machine"). A unit still running when the sweep stops is redone next time: its finished
# cells are kept, its pretraining is not. The sweep's wall time is the sum of the cost lines' wall_s.
set -euo pipefail
cd "$(dirname "$0")/.."
kept=docs/evidence/published-sweep
archive=cells.jsonl.gz
out=runs/published
config=leaderboard/sweeps/published.yaml

case "${1:-}" in
  run)
    if [ -n "$(git status --porcelain --untracked-files=no)" ]; then
      echo "run_published_sweep.sh: the checkout has uncommitted changes; run from a clean one" >&2
      exit 2
    fi
    mkdir -p "$out/cells"
    if [ -f "$kept/$archive" ]; then  # cells already in $out/cells are kept as they are
      python -m mvbench.reports.archive unpack "$kept/$archive" --out "$out"
    fi
    if [ -f "$kept/sweep-cost.jsonl" ] && [ ! -f "$out/sweep-cost.jsonl" ]; then
      cp "$kept/sweep-cost.jsonl" "$out/sweep-cost.jsonl"
    fi
    echo "restored $(ls "$out/cells" | wc -l) cells; running at $(git rev-parse --short HEAD)"
    mvbench sweep "$config" --workers "${WORKERS:-2}"
    ;;
  keep)
    dest="${2:?usage: run_published_sweep.sh keep DEST (a checkout to keep the cells in)}/$kept"
    mkdir -p "$dest"
    sources=("$out")
    if [ -f "$dest/$archive" ]; then sources+=("$dest/$archive"); fi  # cells kept earlier stay kept
    if [ -f "$out/sweep-cost.jsonl" ]; then cp "$out/sweep-cost.jsonl" "$dest/sweep-cost.jsonl"; fi
    python -m mvbench.reports.archive pack "${sources[@]}" --out "$dest/$archive"
    ;;
  stop)
    pkill -TERM -f "mvbench sweep leaderboard/sweeps/published" || echo "no sweep running"
    ;;
  *)
    echo "usage: run_published_sweep.sh run | keep DEST | stop" >&2
    exit 2
    ;;
esac
