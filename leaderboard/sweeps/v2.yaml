# Leaderboard v2 (issue "Leaderboard v2"): the core sweep. Started 2026-12-25 with the encoders that need no
# budget (state, blind, pixels, random-cnn, imagenet-effnet-lite0, supervised-state), whose cost lines plan the
# rest; the pretraining budgets were chosen on validation episodes (leaderboard/sweeps/v2-budgets.yaml,
# docs/evidence/v2-budgets.md). Kept across sessions in docs/evidence/v2-sweep/ (scripts/sweep_session.sh).
#
# The tasks are leaderboard/tasks.md's admitted ones, each with the demo count it was admitted at. Every encoder
# of v1, the positive control (supervised-state) and the ImageNet encoder, over paired runs: run i is pretraining
# seed i with policy seed i (random-cnn's initialisation is its pretraining seed; state, blind, pixels and
# imagenet-effnet-lite0 vary the policy seed alone). Each pretrained encoder pretrains once per seed on the
# default demos of all five tasks (pretrain_on: all) and is evaluated on each. The positive control too, with one
# head slot per task (each task's own privileged state): per task it would be 25 pretrainings of about 430 s
# instead of 5, some 1.2 more hours (docs/encoders.md, "v2 pretrains it multi-task"); the per-task
# setting stays available (pretrain_per_task: [supervised-state]). Test episodes,
# BC trained from `front` with `small` jitter, evaluated in view, at +10, +20, +30 deg, from `left` (60 deg) and
# under held-out jitter. The runs x episodes come from the power analysis (docs/evaluation.md) and the cost
# measured by the budget sweep.
#
#   mvbench sweep leaderboard/sweeps/v2.yaml --dry-run
#   mvbench sweep leaderboard/sweeps/v2.yaml --workers 2          # resumable, from a clean checkout
#   mvbench leaderboard runs/v2 --out leaderboard --name published
out: runs/v2
encoders: [state, blind, pixels, random-cnn, imagenet-effnet-lite0, supervised-state, tcn, vanp, mae, vipila, mv-mae]
envs: [MultiView-PickPlace-v0, MultiView-Push-v1, MultiView-LiftWide-v0, MultiView-FetchReach-v0, MultiView-FetchPush-v0]
demos: {MultiView-PickPlace-v0: 600, MultiView-Push-v1: 300, MultiView-LiftWide-v0: 600, MultiView-FetchReach-v0: 500,
        MultiView-FetchPush-v0: 2000}
pretrain_on: all
pretrain_seeds: [0, 1, 2, 3, 4]
# chosen on validation episodes by scripts/v2_budgets.py (docs/evidence/v2-budgets.md): the higher budget for each;
# supervised-state's by the same rule in docs/evidence/v2-budgets-supervised.md (3000 of 1500, 3000 and 6000; until
# 2026-12-25 it had its default 1500, and the one run at that budget is kept apart in docs/evidence/v2-supervised-1500)
pretrain_steps: {tcn: 600, vanp: 800, mae: 3000, vipila: 600, mv-mae: 1500, supervised-state: 3000}
seeds: [0, 1, 2, 3, 4]
pair_seeds: true
split: test
episodes: 10
evaluations:
  - train_views: front
    eval_views: front,front@+10,front@+20,front@+30,left
    train_jitter: small
    eval_jitter: none
    encoders: [state, blind, pixels, random-cnn, imagenet-effnet-lite0, supervised-state, tcn, vanp, mae, vipila]
  - train_views: front
    eval_views: front,front@+10,front@+20,front@+30
    train_jitter: small
    eval_jitter: none
    encoders: [mv-mae]
  - train_views: front
    eval_views: front
    train_jitter: small
    eval_jitter: small-heldout
