#!/usr/bin/env bash
# Every row of leaderboard/quick.md, resumable across sessions (finished cells are skipped), then the
# leaderboard itself. Run it from a clean checkout so every cell's git_sha is a commit:
#
#     bash scripts/run_quick_leaderboard.sh [RUNS]      # RUNS defaults to runs/quick-all
#     # then, to publish: mvbench leaderboard RUNS/bc RUNS/mv-mae RUNS/diffusion --out leaderboard --name quick
set -euo pipefail
cd "$(dirname "$0")/.."
runs=${1:-runs/quick-all}
export OMP_NUM_THREADS=1
# cheapest first, so an interrupted session has published the most rows
python scripts/quick_leaderboard.py --encoders state,blind,pixels,random-cnn,tcn,vanp,mae,vipila --out "$runs/bc" \
  --leaderboard "$runs/lb-bc"
# mv-mae encodes only the views it was pretrained on (front, wrist): no `left` cell
mvbench evaluate --encoder mv-mae --eval-views front,front@+10,front@+20,front@+30 --out "$runs/mv-mae"
mvbench evaluate --encoder pixels --protocol diffusion --out "$runs/diffusion"
mvbench leaderboard "$runs/bc" "$runs/mv-mae" "$runs/diffusion" --out "$runs/leaderboard" --name quick
