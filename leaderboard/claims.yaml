# Each paper's headline claim, tested in its own protocol where this machine allows (issue "Each paper's headline
# claim"). `mvbench claims` reads the result files each claim names and writes leaderboard/claims.md and
# claims.csv; a claim whose file is missing, or has fewer than min_runs runs a side, says so and what to run.
# The rule is in mvbench/reports/claims.py (and claims.md's header). The sweeps are leaderboard/sweeps/claims-*.yaml
# and v2's core sweep; their kept cells go under docs/evidence/, like every table's.
alpha: 0.05
min_runs: 5
claims:
  - id: vipila-fig4
    paper: ViPILA
    figure: Figure 4
    claim: pseudo-pairing unpaired episodes raises the cross-view latent cosine over training on the true pairs alone
    paper_result: cosine 0.792 with pseudo-pairs vs 0.680 without
    kind: values
    source: docs/evidence/claims/vipila-fig4.json
    command: bash scripts/run_vipila_multitask_evidence.sh ROOT 1 && python scripts/summarise_vipila.py ROOT/vipila-s?/evidence.json --against vipila-pair-only --json docs/evidence/claims/vipila-fig4.json
    note: at ViPILA code version 2 (z BatchNorm recalibrated on true pairs), on one thread; vipila-fig4-threads2 repeats it on two
    x: measures.raw.vipila
    y: measures.raw.pair_only
    # unpaired: five paired seeds cannot give a sign-flip p below 2/32 = 0.0625, so a paired "better" could never
    # hold; seed i of both sides shares only its seed, and the permutation test over the 10 runs is valid (if
    # anything conservative where seed i's two runs are alike)
    paired: false
    expect: better
    differences: >-
      16 paired PickPlace episodes and 20 unpaired ones of each of six Meta-World tasks instead of LIBERO's and
      BridgeData's; 300 CPU steps at batch 8, one of the four loss terms drawn per sample; the forward model
      diffuses the frame change with FiLM instead of the frame with cross-attention; pseudo-pairs by a
      parameter-free motion profile instead of a pretrained video encoder (docs/encoders.md).
  - id: vipila-fig4-threads2
    paper: ViPILA
    figure: Figure 4
    claim: the same, every run pretrained on two threads (a sign that holds must not depend on the thread count)
    paper_result: cosine 0.792 with pseudo-pairs vs 0.680 without
    kind: values
    source: docs/evidence/claims/vipila-fig4-threads2.json
    command: bash scripts/run_vipila_multitask_evidence.sh ROOT 2 && python scripts/summarise_vipila.py ROOT/threads2/vipila-s?/evidence.json --against vipila-pair-only --json docs/evidence/claims/vipila-fig4-threads2.json
    x: measures.raw.vipila
    y: measures.raw.pair_only
    paired: false  # as vipila-fig4
    expect: better
    differences: as vipila-fig4.
  - id: vipila-table3-metaworld
    paper: ViPILA
    figure: Table 3
    claim: a latent-prompt policy trained with exo prompts works with ego prompts, better with ViPILA than with self-view latents
    paper_result: ViPILA above Self-View with ego prompts (AUC, max and last-4 success)
    kind: cells
    source: docs/evidence/claims-vipila-table3-sweep/cells.jsonl.gz
    sweep: leaderboard/sweeps/claims-vipila-table3.yaml
    where: {env: MultiView-PickPlace-v0, protocol: latent-prompt, eval_view: "front[prompt:wrist]", eval_jitter: none}
    x: {encoder: vipila}
    y: {encoder: vipila-self-view}
    score: last4
    expect: better
    differences: >-
      Meta-World PickPlace at 64 px with BC on [features; proprio; z] instead of LIBERO with a diffusion policy;
      the encoder's departures are those of vipila-fig4.
  - id: vipila-table3-robosuite
    paper: ViPILA
    figure: Table 3
    claim: the same, on a robosuite pick-and-place task (LIBERO runs on robosuite)
    paper_result: ViPILA above Self-View with ego prompts
    kind: cells
    source: docs/evidence/claims-vipila-table3-sweep/cells.jsonl.gz
    sweep: leaderboard/sweeps/claims-vipila-table3.yaml
    where: {env: MultiView-PickPlaceCan-v0, protocol: latent-prompt, eval_view: "front[prompt:wrist]", eval_jitter: none}
    x: {encoder: vipila}
    y: {encoder: vipila-self-view}
    score: last4
    expect: better
    differences: as vipila-table3-metaworld, on robosuite's PickPlaceCan (one object) instead of LIBERO's scenes.
  - id: mvmae-vs-mae-bc
    paper: MV-MAE
    figure: Figures 5 and 6
    claim: single-view (front) control on representations pretrained on front + wrist beats the single-view MAE trained on the same images
    paper_result: 62.3% vs 42.3% success (six RLBench tasks, masked world models)
    kind: cells
    source: docs/evidence/v2-sweep/cells.jsonl.gz
    sweep: leaderboard/sweeps/v2.yaml
    where: {protocol: bc, eval_view: front, eval_jitter: none}
    x: {encoder: mv-mae}
    y: {encoder: mae}
    expect: better
    differences: >-
      Behaviour cloning on frozen features over v2's five tasks (Meta-World, robosuite, Fetch) instead of RL
      on RLBench; 64 px, 3 + 2 layers at width 128, pretrained multi-task on 20 demos of each task
      (docs/encoders.md lists the departures kept).
  - id: mvmae-vs-mae-rl
    paper: MV-MAE
    figure: Figures 5 and 6
    claim: the same with reinforcement learning
    paper_result: 62.3% vs 42.3% success
    kind: cells
    source: docs/evidence/claims-mvmae-rl-sweep/cells.jsonl.gz
    sweep: leaderboard/sweeps/claims-mvmae-rl.yaml
    where: {env: MultiView-FetchReach-v0, protocol: ppo-bc, eval_view: front, eval_jitter: none}
    x: {encoder: mv-mae}
    y: {encoder: mae}
    expect: better
    differences: PPO started from behaviour cloning (SB3, 20,000 env steps) on Fetch reach instead of masked world models on RLBench.
  - id: mvmae-views
    paper: MV-MAE
    figure: Figure 6
    claim: pretraining on front + wrist beats pretraining on front + left + right for front-camera control
    paper_result: front + wrist ahead
    kind: cells
    source: docs/evidence/claims-mvmae-sweep/cells.jsonl.gz
    sweep: leaderboard/sweeps/claims-mvmae.yaml
    where: {protocol: bc, eval_view: front, eval_jitter: none}
    x: {encoder: mv-mae}
    y: {encoder: mv-mae-front-left-right}
    expect: better
    differences: as mvmae-vs-mae-bc.
  - id: mvmae-mask95-vs-75
    paper: MV-MAE
    figure: Figure 7b
    claim: masking 95% of the tokens beats masking 75%
    paper_result: 95% best of 50 / 75 / 95%
    kind: cells
    source: docs/evidence/claims-mvmae-sweep/cells.jsonl.gz
    sweep: leaderboard/sweeps/claims-mvmae.yaml
    where: {protocol: bc, eval_view: front, eval_jitter: none}
    x: {encoder: mv-mae-mask95}
    y: {encoder: mv-mae-mask75}
    expect: better
    differences: as mvmae-vs-mae-bc; the CPU default (mv-mae) masks 90%, chosen on reconstruction at 1,500 steps.
  - id: mvmae-mask95-vs-50
    paper: MV-MAE
    figure: Figure 7b
    claim: masking 95% of the tokens beats masking 50%
    paper_result: 95% best of 50 / 75 / 95%
    kind: cells
    source: docs/evidence/claims-mvmae-sweep/cells.jsonl.gz
    sweep: leaderboard/sweeps/claims-mvmae.yaml
    where: {protocol: bc, eval_view: front, eval_jitter: none}
    x: {encoder: mv-mae-mask95}
    y: {encoder: mv-mae-mask50}
    expect: better
    differences: as mvmae-mask95-vs-75.
  - id: vanp-vs-imagenet
    paper: VANP
    figure: the abstract and Table 1
    claim: a small CNN pretrained with VANP matches an ImageNet-pretrained encoder (within 0.1 success), in view
    paper_result: VANP on par with ImageNet-pretrained encoders, with a fraction of the data
    kind: cells
    source: docs/evidence/claims-vanp-sweep/cells.jsonl.gz
    sweep: leaderboard/sweeps/claims-vanp.yaml
    where: {env: MultiView-SocialNav-v0, protocol: bc, eval_view: ego, eval_jitter: none}
    x: {encoder: vanp}
    y: {encoder: imagenet-effnet-lite0}
    expect: not-worse
    margin: 0.1
    differences: >-
      Closed-loop BC in mvbench's crowd simulator instead of real-robot navigation (MuSoHu, SCAND); a half-width
      ResNet-18 on 50 demos; the ImageNet encoder is EfficientNet-Lite0 (4.7 M parameters), not the paper's
      ResNet-50 or ViT.
  - id: vanp-vs-imagenet-embodiment
    paper: VANP
    figure: the abstract and Table 1
    claim: the same under the held-out embodiment (camera heights and pitches no demo had)
    paper_result: VANP on par with ImageNet-pretrained encoders
    kind: cells
    source: docs/evidence/claims-vanp-sweep/cells.jsonl.gz
    sweep: leaderboard/sweeps/claims-vanp.yaml
    where: {env: MultiView-SocialNav-v0, protocol: bc, eval_view: ego, eval_jitter: embodiment-heldout}
    x: {encoder: vanp}
    y: {encoder: imagenet-effnet-lite0}
    expect: not-worse
    margin: 0.1
    differences: as vanp-vs-imagenet.
  - id: vanp-vs-random-cnn
    paper: VANP
    figure: Table 1
    claim: VANP's pretraining beats the same kind of network left at its random initialisation
    paper_result: pretrained above untrained
    kind: cells
    source: docs/evidence/claims-vanp-sweep/cells.jsonl.gz
    sweep: leaderboard/sweeps/claims-vanp.yaml
    where: {env: MultiView-SocialNav-v0, protocol: bc, eval_view: ego, eval_jitter: none}
    x: {encoder: vanp}
    y: {encoder: random-cnn}
    expect: better
    differences: random-cnn is mvbench's small random conv net, not an untrained ResNet-18; otherwise as vanp-vs-imagenet.
  - id: vanp-future-vs-imagenet
    paper: VANP
    figure: Figure 3b (downstream training)
    claim: offline, frozen VANP features predict where the robot will be 3 s ahead with less error than ImageNet-trained ones
    paper_result: VANP-18's downstream loss below the ImageNet ResNet-18's (and slightly below DINOv2's)
    kind: values
    source: docs/evidence/claims/vanp-future.json
    command: python scripts/vanp_future_claim.py --probes docs/evidence/claims/vanp-future --json docs/evidence/claims/vanp-future.json
    x: measures.mse_3s.vanp
    y: measures.mse_3s.imagenet-effnet-lite0
    score: future-position MSE at 3 s, m²
    better: lower
    expect: better
    differences: >-
      A ridge regression from the frozen features, the goal and the velocity (docs/probe.md, Future positions) instead
      of the paper's goal encoder and transformer controller trained on 20 future steps; 40 held-out expert episodes
      of mvbench's crowd simulator per run (run i: VANP pretraining seed i, episodes no other run has) instead of
      MuSoHu and SCAND; the ImageNet encoder is EfficientNet-Lite0, not ResNet-18; the runs are unpaired.
  - id: vanp-future-vs-random-cnn
    paper: VANP
    figure: Figure 3b (downstream training)
    claim: the same against the small conv net left at its random initialisation
    paper_result: pretrained VANP-18 below an ImageNet ResNet-18, itself a trained network
    kind: values
    source: docs/evidence/claims/vanp-future.json
    command: python scripts/vanp_future_claim.py --probes docs/evidence/claims/vanp-future --json docs/evidence/claims/vanp-future.json
    x: measures.mse_3s.vanp
    y: measures.mse_3s.random-cnn
    score: future-position MSE at 3 s, m²
    better: lower
    expect: better
    differences: as vanp-future-vs-imagenet; random-cnn run i is its init seed i.
