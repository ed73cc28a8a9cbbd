# The published leaderboard (issue "credible verdicts"): every encoder x 3 Meta-World tasks x (in view, +10, +20,
# +30, left at 60 deg, randomised held-out viewpoints) x 5 pretraining seeds x 50 episodes per cell, BC on frozen
# features trained from `front` with `small` jitter. mv-mae encodes only the views it is pretrained on (front,
# wrist), so it has an evaluation entry of its own, without `left`: 87 units, 507 cells.
#
# PUBLISHED as leaderboard/published.md (leaderboard/README.md reads it): run by scripts/run_published_sweep.sh
# from clean checkouts, resumed across sessions from 2026-12-17 to 2026-12-24, 10 runs on 2 workers, 53,340 s
# (14.8 h) of wall time in all (the cost lines in docs/evidence/published-sweep/, with the 507 cells; a first
# run from abad845, 2026-12-16 23:43 to 2026-12-17 07:05, reached 26 units, but its cells were lost with that
# machine and it is not in that sum). Every row names its commit (`git_sha`).
# The pretraining budgets (`pretrain_steps`) come from the budget study (docs/evidence/budget.*:
# in-view success on ButtonPress against 0.5x, 1x, 2x, 4x each encoder's CPU default, 3 pretraining seeds, 20
# episodes each, one draw of the policy): the budget with the highest mean, the cheaper one where two are within
# 0.02 of each other. vanp 800 (0.98 against 0.87 at the default 400), tcn 600 (0.68 against 0.60), mae 1500
# (the default; 0.60 against 0.62 at 3000, whose spread is 0.49), mv-mae 750 (0.35, tied with 3000, against
# 0.25 at the default 1500), vipila 600 (0.62 against 0.55 at the default 300). With 3 seeds the spreads (SD
# 0.03-0.49) are as large as most of these differences: the choice is the best guess the study allows, not a
# significant optimum. Run from a clean checkout, resumable across sessions:
#
#   mvbench sweep leaderboard/sweeps/published.yaml --dry-run
#   scripts/run_published_sweep.sh run     # --workers 2, after restoring the kept cells
#   mvbench leaderboard runs/published --out leaderboard --name published
out: runs/published
encoders: [state, blind, pixels, random-cnn, tcn, vanp, mae, vipila, mv-mae]
envs: [MultiView-ButtonPress-v0, MultiView-PickPlace-v0, MultiView-DrawerOpen-v0]
pretrain_seeds: [0, 1, 2, 3, 4]
pretrain_steps: {tcn: 600, vanp: 800, mae: 1500, vipila: 600, mv-mae: 750}
seeds: [0]
protocols: [bc]
evaluations:
  - train_views: front
    eval_views: front,front@+10,front@+20,front@+30,left
    train_jitter: small
    eval_jitter: none
    encoders: [state, blind, pixels, random-cnn, tcn, vanp, mae, vipila]
  - train_views: front
    eval_views: front,front@+10,front@+20,front@+30
    train_jitter: small
    eval_jitter: none
    encoders: [mv-mae]
  - train_views: front
    eval_views: front
    train_jitter: small
    eval_jitter: small-heldout
demos: 50
episodes: 50
