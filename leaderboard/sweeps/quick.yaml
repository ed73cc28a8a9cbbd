# The bc and mv-mae rows of leaderboard/quick.md: the quick preset (`mvbench evaluate --encoder ID` with its
# defaults, docs/evaluation.md) for every encoder, with its cached default checkpoint (pretraining seed 0, the
# CPU default budget) where it has one. Each entry plans exactly the cells of `mvbench evaluate --encoder ID`
# (same configs, same cell hashes); units with nothing to pretrain run first, so an interrupted run has the
# cheapest rows. mv-mae encodes only the views its checkpoint is pretrained on (front, wrist): no `left` cell.
#
#   mvbench sweep leaderboard/sweeps/quick.yaml --workers 2                   # 44 cells, resumable
#   mvbench evaluate --encoder pixels --protocol diffusion --out runs/quick   # the diffusion row (5 cells)
#   mvbench leaderboard runs/quick --out leaderboard --name quick
#
# The published quick.md is a record of harness version 1 (leaderboard/README.md): its 40 bc cells were
# computed at a53d68f, the 4 mv-mae and 5 diffusion cells at 050249b, by the scripts this config replaced;
# with today's code these commands compute the same table afresh, not those numbers.
out: runs/quick
encoders: [state, blind, pixels, random-cnn, tcn, vanp, mae, vipila, mv-mae]
envs: [MultiView-ButtonPress-v0]
pretrain_seeds: [0]
seeds: [0]
protocols: [bc]
evaluations:
  - encoders: [state, blind, pixels, random-cnn, tcn, vanp, mae, vipila]   # the task's views: train front,
                                                                           # eval front, +10, +20, +30, left
  - encoders: [mv-mae]
    eval_views: front,front@+10,front@+20,front@+30
