# The navigation table (issue "SocialNav"): VANP pretrained on MultiView-SocialNav-v0's own demos against
# random-cnn, pixels, mae and the state oracle, over 3 pretraining seeds (the encoders with nothing to
# pretrain are one run each). BC on the frozen features of the `ego` view and the robot's state (the goal in
# polar coordinates, its velocity), trained with the `embodiment` jitter (mount height +-0.1 m, pitch and lens
# +-5 deg) and evaluated closed loop: in view, with the camera turned 30 deg on the robot, on randomised
# held-out robots (`embodiment-heldout`: 0.15-0.3 m lower or higher), on a legged robot's head (0.3 m higher,
# 0.75 m) and on a low base (0.25 m lower, 0.2 m). Every row has the social metrics (docs/environments.md).
#
# CAVEAT (found 2026-12-24): the published rows (commit 408bbe2) have vanp's default checkpoints pretrained in the
# manipulation setting (action targets), not VANP's navigation one: a re-rendered demo set did not name its env
# (docs/encoders.md, "Code version 3 of vanp"). A re-run of this config pretrains vanp code version 3.
#
# Resumable across sessions; run from a clean checkout:
#
#   mvbench sweep leaderboard/sweeps/socialnav.yaml --dry-run
#   mvbench sweep leaderboard/sweeps/socialnav.yaml --workers 1
#   mvbench leaderboard runs/socialnav --out leaderboard --name socialnav
out: runs/socialnav
encoders: [state, pixels, random-cnn, mae, vanp]
envs: [MultiView-SocialNav-v0]
pretrain_seeds: [0, 1, 2]
seeds: [0]
protocols: [bc]
evaluations:
  - train_views: ego
    eval_views: ego,ego@+30
    train_jitter: embodiment
    eval_jitter: none
  - train_views: ego
    eval_views: ego
    train_jitter: embodiment
    eval_jitter: embodiment-heldout
  - train_views: ego
    eval_views: ego
    train_jitter: embodiment
    eval_jitter: height=0.3
  - train_views: ego
    eval_views: ego
    train_jitter: embodiment
    eval_jitter: height=-0.25
demos: 50
episodes: 50
