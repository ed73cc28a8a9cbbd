# v2's remedy rows (issue "What works off-view"): the same tasks, demos, runs and test episodes as
# leaderboard/sweeps/v2.yaml, and the same default checkpoints (cached under the same keys: pretrained once, by
# whichever sweep runs first), each remedy an evaluation entry of its own, so that the leaderboard compares each
# with v2's plain row (condition none, fixed scene, small train jitter). NOT YET RUN.
#
# * camera conditioning: every encoder with `condition: plucker` (the Plücker ray map of the camera, encoded by a
#   conv net trained with the policy), evaluated where v2 is;
# * view-diverse training: demos rendered under `medium` (+-15 deg azimuth) and `large` (+-45 deg) jitter for
#   pixels, random-cnn, imagenet-effnet-lite0 and the three seed methods (the issue's list); `shift_range` in every row says whether
#   a cell is inside the training range (interpolation) or outside it (extrapolation);
# * the positive control's diagnostic: `supervised-state-head`, the same network with its state prediction as the
#   features, under v2's plain protocol (if supervised-state fails off-view and this does not, the network sees
#   the state and the policy fails on its other feature directions);
# * scenes: pixels and tcn trained in `randomised` scenes and evaluated in `randomised-heldout` ones, with and
#   without conditioning (Jiang et al.'s shortcut: with a fixed scene the policy can read the camera off the
#   background).
#
#   mvbench sweep leaderboard/sweeps/v2-remedies.yaml --dry-run
#   mvbench sweep leaderboard/sweeps/v2-remedies.yaml --workers 2          # resumable, from a clean checkout
out: runs/v2-remedies
encoders: [supervised-state-head, pixels, random-cnn, imagenet-effnet-lite0, supervised-state, tcn, vanp, mae, vipila, mv-mae]
envs: [MultiView-PickPlace-v0, MultiView-Push-v1, MultiView-LiftWide-v0, MultiView-FetchReach-v0, MultiView-FetchPush-v0]
demos: {MultiView-PickPlace-v0: 600, MultiView-Push-v1: 300, MultiView-LiftWide-v0: 600, MultiView-FetchReach-v0: 500,
        MultiView-FetchPush-v0: 2000}
pretrain_on: all
pretrain_seeds: [0, 1, 2, 3, 4]
# chosen on validation episodes by scripts/v2_budgets.py (docs/evidence/v2-budgets.md): the higher budget for each;
# supervised-state's in docs/evidence/v2-budgets-supervised.md, and its head variant reads those same checkpoints
pretrain_steps: {tcn: 600, vanp: 800, mae: 3000, vipila: 600, mv-mae: 1500, supervised-state: 3000,
                 supervised-state-head: 3000}
seeds: [0, 1, 2, 3, 4]
pair_seeds: true
split: test
episodes: 10
evaluations:
  # the positive control's diagnostic: v2's plain protocol on its regression head's state prediction (the same
  # checkpoints as supervised-state): does the network see the state from the turned cameras?
  - {train_views: front, eval_views: "front,front@+10,front@+20,front@+30,left", train_jitter: small,
     encoders: [supervised-state-head]}
  # camera conditioning
  - {train_views: front, eval_views: "front,front@+10,front@+20,front@+30,left", condition: plucker,
     encoders: [pixels, random-cnn, imagenet-effnet-lite0, supervised-state, tcn, vanp, mae, vipila]}
  - {train_views: front, eval_views: "front,front@+10,front@+20,front@+30", condition: plucker, encoders: [mv-mae]}
  # view-diverse training
  - {train_views: front, eval_views: "front,front@+10,front@+20,front@+30,left", train_jitter: medium,
     encoders: [pixels, random-cnn, imagenet-effnet-lite0, vanp, vipila]}
  - {train_views: front, eval_views: "front,front@+10,front@+20,front@+30,left", train_jitter: large,
     encoders: [pixels, random-cnn, imagenet-effnet-lite0, vanp, vipila]}
  - {train_views: front, eval_views: "front,front@+10,front@+20,front@+30", train_jitter: medium, encoders: [mv-mae]}
  - {train_views: front, eval_views: "front,front@+10,front@+20,front@+30", train_jitter: large, encoders: [mv-mae]}
  # scenes, with and without conditioning
  - {train_views: front, eval_views: "front,front@+20,left", train_scene: randomised, eval_scene: randomised-heldout,
     encoders: [pixels, tcn]}
  - {train_views: front, eval_views: "front,front@+20,left", train_scene: randomised, eval_scene: randomised-heldout,
     condition: plucker, encoders: [pixels, tcn]}
