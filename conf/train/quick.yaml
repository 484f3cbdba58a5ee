# About 20-30 minutes on a 2-core machine: the paper's sizes, a shorter run.
defaults:
  - ppo
  - _self_
total_frames: 3_000_000
checkpoint_every_frames: 500_000
eval_every_frames: 1_000_000
curriculum:
  switch_frac: 0.2         # a short run spends most of its budget on the broad training range
