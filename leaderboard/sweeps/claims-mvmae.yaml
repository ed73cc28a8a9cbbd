# MV-MAE's ablations (issue "Each paper's headline claim"; leaderboard/claims.yaml, rows mvmae-views and
# mvmae-mask*): front-camera control on MV-MAE pretrained on front + wrist (`mv-mae`) against front + left + right
# (`mv-mae-front-left-right`, the paper's Figure 6), and at mask ratios 0.5 / 0.75 / 0.95 (`mv-mae-mask50/75/95`,
# Figure 7b; the CPU default `mv-mae` masks 0.9). Each pretrains once per seed on the default demos of v2's five
# tasks (pretrain_on: all, as v2 does) and is evaluated in view with BC from `front` on each, at the demo count
# the task was admitted at. Five paired runs, test episodes.
#
#   mvbench sweep leaderboard/sweeps/claims-mvmae.yaml --workers 2          # resumable
#   python -m mvbench.reports.archive pack runs/claims-mvmae --out docs/evidence/claims-mvmae-sweep/cells.jsonl.gz
#   mvbench claims
out: runs/claims-mvmae
encoders: [mv-mae, mv-mae-front-left-right, mv-mae-mask50, mv-mae-mask75, mv-mae-mask95]
envs: [MultiView-PickPlace-v0, MultiView-Push-v1, MultiView-LiftWide-v0, MultiView-FetchReach-v0, MultiView-FetchPush-v0]
demos: {MultiView-PickPlace-v0: 600, MultiView-Push-v1: 300, MultiView-LiftWide-v0: 600, MultiView-FetchReach-v0: 500,
        MultiView-FetchPush-v0: 2000}
pretrain_on: all
pretrain_seeds: [0, 1, 2, 3, 4]
seeds: [0, 1, 2, 3, 4]
pair_seeds: true
protocols: [bc]
split: test
evaluations:
  - train_views: front
    eval_views: front
    train_jitter: small
    eval_jitter: none
episodes: 20
