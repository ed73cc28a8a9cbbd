# MV-MAE's claim with reinforcement learning (issue "Each paper's headline claim"; leaderboard/claims.yaml, row
# mvmae-vs-mae-rl): single-view control from the front camera on representations pretrained on front + wrist
# beats the single-view MAE trained on the same images of both views (the paper: 62.3% vs 42.3%, masked world
# models on six RLBench tasks). Here: PPO started from behaviour cloning (`ppo-bc`, SB3; the closest protocol to
# the paper's model-based RL that trains in minutes on a CPU) on MultiView-FetchReach-v0, 20,000 env steps,
# at the demo count the task was admitted at. Five paired runs, test episodes.
#
#   mvbench sweep leaderboard/sweeps/claims-mvmae-rl.yaml --workers 2          # resumable
#   python -m mvbench.reports.archive pack runs/claims-mvmae-rl --out docs/evidence/claims-mvmae-rl-sweep/cells.jsonl.gz
#   mvbench claims
out: runs/claims-mvmae-rl
encoders: [mv-mae, mae]
envs: [MultiView-FetchReach-v0]
pretrain_seeds: [0, 1, 2, 3, 4]
seeds: [0, 1, 2, 3, 4]
pair_seeds: true
protocols: [ppo-bc]
split: test
evaluations:
  - train_views: front
    eval_views: front
    train_jitter: small
    eval_jitter: none
demos: 500
episodes: 20
