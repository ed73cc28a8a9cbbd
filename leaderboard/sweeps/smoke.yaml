# A smoke sweep: two encoders with nothing to pretrain, on the tiny Reach env, two policy seeds.
# It checks that the sweep machinery works end to end (a few minutes on 2 CPU cores); its numbers
# mean nothing (3 demos, 2 episodes per cell, 100 gradient steps).
#
#   mvbench sweep leaderboard/sweeps/smoke.yaml --dry-run
#   mvbench sweep leaderboard/sweeps/smoke.yaml --workers 2
#   mvbench leaderboard runs/sweep-smoke --out runs/sweep-smoke
out: runs/sweep-smoke
encoders: [state, random-cnn]
envs: [MultiView-Reach-v0]
pretrain_seeds: [0]      # used by pretrainable encoders only; none here
seeds: [0, 1]
protocols: [bc]
evaluations:
  - train_views: front
    eval_views: front,front@+30
    train_jitter: small
    eval_jitter: none
demos: 3
episodes: 2
budget: 100
