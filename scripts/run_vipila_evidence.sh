#!/usr/bin/env bash
# The ViPILA evidence of docs/encoders.md, resumable across sessions: collects the three datasets (training
# paired episodes, env seeds 0-15; unpaired, seeds 0-19; held-out paired, seeds 1000-1003, disjoint from both),
# then runs scripts/evidence_vipila.py for pretraining seeds 0-9 (Table 2 for seeds 0-2, cosine only after),
# skipping a seed whose evidence.json holds both encoders. Re-run it after an interruption: pretraining resumes
# from its last checkpoint and finished seeds are skipped.
#
#     bash scripts/run_vipila_evidence.sh [ROOT]     # ROOT defaults to $MVBENCH_EVIDENCE or ../mvbench-evidence
set -euo pipefail
cd "$(dirname "$0")/.."
root=${1:-${MVBENCH_EVIDENCE:-../mvbench-evidence}}
mkdir -p "$root"
export OMP_NUM_THREADS=1
common=(--env MultiView-PickPlace-v0 --views front,wrist --jitter small)
mvbench collect "${common[@]}" --episodes 16 --seed 0 --out "$root/vp"
mvbench collect "${common[@]}" --episodes 20 --seed 0 --mode unpaired --out "$root/vu"
mvbench collect "${common[@]}" --episodes 4 --seed 1000 --out "$root/vp-heldout"
for seed in 0 1 2 3 4 5 6 7 8 9; do
  out="$root/vipila-s$seed"
  if python -c "import json,sys; e=json.load(open(sys.argv[1]))['encoders']; sys.exit(0 if {'vipila','vipila-self-view'} <= set(e) else 1)" \
      "$out/evidence.json" 2>/dev/null; then
    echo "seed $seed: done ($out/evidence.json)"; continue
  fi
  ddim=10; [ "$seed" -ge 3 ] && ddim=0
  python scripts/evidence_vipila.py --dataset "$root/vp" --unpaired "$root/vu" --heldout-dataset "$root/vp-heldout" \
    --out "$out" --seed "$seed" --threads 1 --set z_norm=view --ddim-steps "$ddim"
done
python scripts/summarise_vipila.py "$root"/vipila-s?/evidence.json
