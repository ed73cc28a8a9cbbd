# The 1 -> 2 worker speedup of `mvbench sweep --backend local` (issue: credible verdicts): four units
# (two encoders with nothing to pretrain x two envs) of about equal cost, each collecting its own demos.
# Measured by `python scripts/sweep_speedup.py leaderboard/sweeps/speedup.yaml --json FILE`, which runs it
# with --workers 1 and --workers 2, each from an empty cache. Its success numbers mean little (10 demos,
# 10 episodes per cell, 500 gradient steps).
out: runs/sweep-speedup
encoders: [state, random-cnn]
envs: [MultiView-Reach-v0, MultiView-ButtonPress-v0]
pretrain_seeds: [0]
seeds: [0]
protocols: [bc]
evaluations:
  - train_views: front
    eval_views: front,front@+30
    train_jitter: small
    eval_jitter: none
demos: 10
episodes: 10
budget: 500
