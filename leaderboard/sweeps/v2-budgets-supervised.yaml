# The positive control's pretraining budget, chosen on VALIDATION episodes as v2's other budgets were
# (leaderboard/sweeps/v2-budgets.yaml, whose design this copies: env seeds 20,000,000 + 1000 s + i, no test episode).
#
# Why: at its default budget (1500 steps) v2's multi-task supervised-state fails in view (PickPlace 0.0, Push 0.2
# with seed 0, where 16x16 raw pixels get 0.78 and 0.80), and its own training loss is still falling at step 1500
# (0.41 of the standardised state's variance unexplained on its training frames). v2-budgets.yaml left it at its
# default; this sweep measures whether two and four times the budget help. Cost: a multi-task pretraining takes
# about 0.2 s a step with two workers (1500 steps in 5 minutes at f9ea032), so 6000 steps for v2's 5 seeds would
# add about 40 minutes of wall time to v2 (docs/evaluation.md).
# supervised-state-head (the same checkpoints, the state prediction as the features) rides along as a diagnostic:
# scripts/v2_budgets.py's rule is read for supervised-state only.
#
#   mvbench sweep leaderboard/sweeps/v2-budgets-supervised.yaml --dry-run
#   bash scripts/sweep_session.sh leaderboard/sweeps/v2-budgets-supervised.yaml SECONDS ../main/docs/evidence/v2-budgets-supervised-sweep
#   python scripts/v2_budgets.py docs/evidence/v2-budgets-supervised-sweep/cells.jsonl.gz \
#       --json docs/evidence/v2-budgets-supervised.json --md docs/evidence/v2-budgets-supervised.md
#
# Started 2026-12-25.
out: runs/v2-budgets-supervised
encoders: [supervised-state, supervised-state-head]
envs: [MultiView-PickPlace-v0, MultiView-Push-v1, MultiView-LiftWide-v0, MultiView-FetchReach-v0, MultiView-FetchPush-v0]
demos: {MultiView-PickPlace-v0: 600, MultiView-Push-v1: 300, MultiView-LiftWide-v0: 600, MultiView-FetchReach-v0: 500,
        MultiView-FetchPush-v0: 2000}
pretrain_on: all
pretrain_seeds: [100, 101]
seeds: [100, 101]
pair_seeds: false
pretrain_steps: {supervised-state: [1500, 3000, 6000], supervised-state-head: [1500, 3000, 6000]}
split: validation
episodes: 10
evaluations:
  - train_views: front
    eval_views: front
    train_jitter: small
    eval_jitter: none
