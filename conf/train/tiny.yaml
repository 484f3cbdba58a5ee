# A few thousand transitions: smoke tests of the whole loop (checkpoint, resume, evaluate).
defaults:
  - ppo
  - _self_
num_envs: 8
rollout_steps: 16
total_frames: 1024
minibatch_size: 64
epochs: 2
checkpoint_every_frames: 256
eval_n: 2
eval_every_frames: 0
