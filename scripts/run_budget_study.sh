#!/usr/bin/env bash
# The pretraining-budget study of issue "credible verdicts" (docs/evidence/budget.*), resumable across
# sessions: re-run it after an interruption; pretraining resumes from its last checkpoint and finished
# cells are skipped. Run it from a clean checkout so every cell's git_sha is a commit.
#
#     bash scripts/run_budget_study.sh [ROOT]     # ROOT defaults to ../mvbench-budget
#     python scripts/budget_study.py --out ROOT --report docs/evidence/budget   # the table and plot so far
set -euo pipefail
cd "$(dirname "$0")/.."
root=${1:-../mvbench-budget}
export OMP_NUM_THREADS=1   # pretraining pins one torch thread anyway; this keeps BLAS and the BC fit at one
python scripts/budget_study.py --out "$root" --encoders tcn,vanp,mae,mv-mae,vipila --seeds 0,1,2 \
  --fractions 0.5,1,2,4 --episodes 20
python scripts/budget_study.py --out "$root" --report "$root/budget"
