# The published leaderboard (issue "credible verdicts"): every encoder x 3 Meta-World tasks x (in view, +10, +20,
# +30, left at 60 deg, randomised held-out viewpoints) x 5 pretraining seeds x 50 episodes per cell, BC on frozen
# features trained from `front` with `small` jitter. mv-mae encodes only the views it is pretrained on (front,
# wrist), so it has its own config without `left` (published-mv-mae.yaml), writing into the same `out`.
#
# NOT YET RUN. The pretraining budgets (`pretrain_steps`) are to be set from the budget study
# (scripts/run_budget_study.sh -> docs/evidence/budget.*) before the run; until then the encoders'
# CPU defaults apply. Run from a clean checkout, resumable across sessions:
#
#   mvbench sweep leaderboard/sweeps/published.yaml --dry-run
#   mvbench sweep leaderboard/sweeps/published.yaml --workers 2
#   mvbench sweep leaderboard/sweeps/published-mv-mae.yaml --workers 2
#   mvbench leaderboard runs/published --out leaderboard --name published
out: runs/published
encoders: [state, blind, pixels, random-cnn, tcn, vanp, mae, vipila]
envs: [MultiView-ButtonPress-v0, MultiView-PickPlace-v0, MultiView-DrawerOpen-v0]
pretrain_seeds: [0, 1, 2, 3, 4]
seeds: [0]
protocols: [bc]
evaluations:
  - train_views: front
    eval_views: front,front@+10,front@+20,front@+30,left
    train_jitter: small
    eval_jitter: none
  - train_views: front
    eval_views: front
    train_jitter: small
    eval_jitter: small-heldout
demos: 50
episodes: 50
