# v2's pretraining budgets and the policy seed's share of the variance (issue "Leaderboard v2", points 2 and 4),
# on VALIDATION episodes only (env seeds 20,000,000 + 1000 s + i: no test episode of any table).
#
# Every pretrained encoder of v2 except supervised-state (the positive control keeps its default budget)
# pretrains once per seed on the default demos of all of v2's tasks (pretrain_on: all, as v2 does), at
# its CPU default and at one other budget (2x; mv-mae 0.5x, which v1's study preferred), with pretraining seeds
# 100 and 101 (none of v2's), each CROSSED with policy seeds 100 and 101: the nested design that separates the
# pretraining seed's variance from the policy seed's (mvbench/reports/variance.py). In view only, 10 episodes.
#
#   mvbench sweep leaderboard/sweeps/v2-budgets.yaml --dry-run
#   mvbench sweep leaderboard/sweeps/v2-budgets.yaml --workers 2          # resumable
#   python scripts/v2_budgets.py runs/v2-budgets --json docs/evidence/v2-budgets.json --md docs/evidence/v2-budgets.md
#
# Across sessions, from a clean checkout: the finished cells and the cost lines are kept in
# docs/evidence/v2-budgets-sweep/; `bash scripts/sweep_session.sh leaderboard/sweeps/v2-budgets.yaml SECONDS` restores
# them, resumes, and keeps them again (docs/sweeps.md). Started 2026-12-24 at d4a21a1. One run's cost line is
# missing: the run at b92781e (2026-12-25, about 1300 s of wall time, one unit ended) was stopped by a SIGTERM
# that timeout(1) delivered twice, and the second interrupted the writing of its line (fixed at 7b1a9a3).
#
# The tasks and demo counts are leaderboard/tasks.md's admitted ones.
out: runs/v2-budgets
encoders: [tcn, vanp, mae, vipila, mv-mae]
envs: [MultiView-PickPlace-v0, MultiView-Push-v1, MultiView-LiftWide-v0, MultiView-FetchReach-v0, MultiView-FetchPush-v0]
demos: {MultiView-PickPlace-v0: 600, MultiView-Push-v1: 300, MultiView-LiftWide-v0: 600, MultiView-FetchReach-v0: 500,
        MultiView-FetchPush-v0: 2000}
pretrain_on: all
pretrain_seeds: [100, 101]
seeds: [100, 101]
pair_seeds: false
pretrain_steps: {tcn: [300, 600], vanp: [400, 800], mae: [1500, 3000], vipila: [300, 600], mv-mae: [750, 1500]}
split: validation
episodes: 10
evaluations:
  - train_views: front
    eval_views: front
    train_jitter: small
    eval_jitter: none
