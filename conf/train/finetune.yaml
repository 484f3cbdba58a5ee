# Fine-tuning a trained policy in new conditions (with init_from=PATH, e.g. +experiment=deployment):
# the paper's PPO sizes and coefficients, no narrow stage (the source policy went through both stages),
# frequent checkpoints and evaluations (runs here are slow: movable neighbours, 20 Hz).
defaults:
  - ppo
  - _self_
total_frames: 5_000_000
curriculum:
  switch_frac: 0.0         # broad start perturbations from the first batch
checkpoint_every_frames: 250_000
eval_every_frames: 500_000
