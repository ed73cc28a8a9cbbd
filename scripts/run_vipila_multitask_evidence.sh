#!/usr/bin/env bash
# ViPILA in its own setting: paired PickPlace episodes plus *unpaired* episodes (one view each) of six
# Meta-World tasks with their language instructions, so that the pseudo-pairing (video + language) and
# its language weight have work to do. vipila, vipila-pair-only (the true pairs only) and vipila-self-view
# are trained with the same budget and seed and compared on the cross-view latent cosine of held-out paired
# PickPlace episodes (env seeds 1000-1003, shared with no training episode), for pretraining seeds 0-7.
# Resumable across sessions: finished seeds are skipped, pretraining resumes from its last checkpoint.
#
#     bash scripts/run_vipila_multitask_evidence.sh [ROOT [THREADS]]    # ROOT defaults to ../mvbench-evidence-mt
#
# THREADS (default 1) is each pretraining run's torch thread count: ViPILA's weights depend on it, and the
# claim of Figure 4 (leaderboard/claims.yaml) must keep its sign on 1 and on 2 threads. With 2, the runs go under
# ROOT/threads2/ (the demos are shared); summarise each thread count apart. Seeds 0-7 by default (SEEDS="0 1 2"
# for fewer): the claim's paired sign-flip test cannot pass Holm over ViPILA's claims with fewer than 8.
set -euo pipefail
cd "$(dirname "$0")/.."
root=${1:-../mvbench-evidence-mt}
threads=${2:-1}
mkdir -p "$root"
runs=$root
if [ "$threads" != 1 ]; then runs=$root/threads$threads; mkdir -p "$runs"; fi
export OMP_NUM_THREADS=$threads
common=(--views front,wrist --jitter small)
mvbench collect --env MultiView-PickPlace-v0 "${common[@]}" --episodes 16 --seed 0 --out "$root/vp"
mvbench collect --env MultiView-PickPlace-v0 "${common[@]}" --episodes 4 --seed 1000 --out "$root/vp-heldout"
unpaired=()
for task in PickPlace Reach Push DrawerOpen ButtonPress DoorOpen; do
  mvbench collect --env "MultiView-$task-v0" "${common[@]}" --episodes 20 --seed 0 --mode unpaired --out "$root/vu-$task"
  unpaired+=("$root/vu-$task")
done
unpaired_list=$(IFS=,; echo "${unpaired[*]}")
for seed in ${SEEDS:-0 1 2 3 4 5 6 7}; do
  out="$runs/vipila-s$seed"
  if python -c "import json,sys; e=json.load(open(sys.argv[1]))['encoders']; sys.exit(0 if {'vipila','vipila-pair-only','vipila-self-view'} <= set(e) else 1)" \
      "$out/evidence.json" 2>/dev/null; then
    echo "seed $seed: done ($out/evidence.json)"; continue
  fi
  python scripts/evidence_vipila.py --dataset "$root/vp" --unpaired "$unpaired_list" --heldout-dataset "$root/vp-heldout" \
    --out "$out" --seed "$seed" --threads "$threads" --set z_norm=view --ddim-steps 0 \
    --encoders vipila,vipila-pair-only,vipila-self-view
done
python scripts/summarise_vipila.py "$runs"/vipila-s?/evidence.json
