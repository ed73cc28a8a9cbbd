# ViPILA's Table 3 (issue "Each paper's headline claim"; leaderboard/claims.yaml, rows vipila-table3-*): a policy
# conditioned on latent actions (`latent-prompt`: BC on [features; proprio; z_t], z_t the encoder's latent
# action between frames of a prompt video) trained with exo (`front`) prompts keeps working when the prompts
# come from the ego (`wrist`) camera, and more so with ViPILA's cross-view terms than with self-view ones
# alone (vipila vs vipila-self-view). On a Meta-World task (PickPlace, at its admitted demo count) and on
# robosuite's pick-and-place (PickPlaceCan, LIBERO's simulator; its demo count is a first guess, its admission not
# measured yet). Each encoder pretrains per task. Five paired runs, test episodes; the learning curve's
# checkpoints give AUC, max and last-4 success as the paper reports.
#
#   mvbench sweep leaderboard/sweeps/claims-vipila-table3.yaml --workers 2          # resumable
#   python -m mvbench.reports.archive pack runs/claims-vipila-table3 --out docs/evidence/claims-vipila-table3-sweep/cells.jsonl.gz
#   mvbench claims
out: runs/claims-vipila-table3
encoders: [vipila, vipila-self-view]
envs: [MultiView-PickPlace-v0, MultiView-PickPlaceCan-v0]
pretrain_seeds: [0, 1, 2, 3, 4]
seeds: [0, 1, 2, 3, 4]
pair_seeds: true
protocols: [latent-prompt]
split: test
prompt_views: front,wrist
curve: 6
evaluations:
  - train_views: front
    eval_views: front
    train_jitter: small
    eval_jitter: none
demos: {MultiView-PickPlace-v0: 600, MultiView-PickPlaceCan-v0: 300}
episodes: 20
