# VANP's claim (issue "Each paper's headline claim"; leaderboard/claims.yaml, rows vanp-*): a small CNN pretrained
# with VANP's vision-action objective matches an ImageNet-pretrained encoder, with far less data. Closed loop on
# MultiView-SocialNav-v0, BC from the `ego` camera with the embodiment jitter, evaluated in view and under the
# held-out embodiment (camera heights and pitches no training episode had). Five paired runs: run i is
# pretraining seed i with policy seed i (imagenet-effnet-lite0 is not trained here: it varies the policy seed;
# random-cnn's initialisation is its pretraining seed). Test episodes. VANP at code version 3 (its targets are
# the future positions on SocialNav; docs/encoders.md).
#
#   mvbench sweep leaderboard/sweeps/claims-vanp.yaml --workers 2          # resumable
#   python -m mvbench.reports.archive pack runs/claims-vanp --out docs/evidence/claims-vanp-sweep/cells.jsonl.gz
#   mvbench claims                                                          # leaderboard/claims.md
out: runs/claims-vanp
encoders: [vanp, imagenet-effnet-lite0, random-cnn]
envs: [MultiView-SocialNav-v0]
pretrain_seeds: [0, 1, 2, 3, 4]
seeds: [0, 1, 2, 3, 4]
pair_seeds: true
protocols: [bc]
split: test
evaluations:
  - train_views: ego
    eval_views: ego
    train_jitter: embodiment
    eval_jitter: none
  - train_views: ego
    eval_views: ego
    train_jitter: embodiment
    eval_jitter: embodiment-heldout
demos: 50
episodes: 20
