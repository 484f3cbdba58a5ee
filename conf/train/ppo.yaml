# PPO of the paper's final policy (SPEC table). Every loss coefficient set explicitly: TorchRL's
# defaults differ from Stable-Baselines3's.
num_envs: 256              # parallel scenes (overrides env.num_envs for training)
rollout_steps: 32          # steps per env per batch -> frames_per_batch = 256 x 32 = 8192
frames_per_batch: ${mul:${train.num_envs},${train.rollout_steps}}
total_frames: 30_000_000
epochs: 10
minibatch_size: 8192       # SB3 batch_size: one minibatch per epoch at the paper's sizes
lr: 1.0e-4
adam_eps: 1.0e-5           # SB3's Adam epsilon
gamma: 0.99
gae_lambda: 0.95
clip_epsilon: 0.2
entropy_coeff: 0.003
critic_coeff: 1.0
loss_critic_type: l2       # SB3: MSE value loss, no value clipping
normalize_advantage: true  # SB3 normalises advantages per minibatch
max_grad_norm: 1.0
hidden: [256, 256]
init_std: 0.3              # initial exploration std in action units (state independent, learned)
init_std_release: 0.1      # release dim: release (a_g > 0.5) is irreversible, 0.3 released at random
last_layer_gain: 0.0       # residual starts exactly at zero (= nominal); gradients still flow
obs_clip: 10.0
obs_stats_dtype: float64   # learner=torchrl: the observation statistics' running means, float64 | float32
                           # (learner=sb3 always has VecNormalize's float64). In float32 a step's increment below
                           # half an ulp of the mean is lost, so a near-constant feature's variance is not resolved;
                           # the shipped policies trained before this default keep their float32 statistics
                           # (docs/training.md, "Observation statistics")
curriculum:
  switch_frac: 0.5         # narrow start perturbations until this fraction of the run, then broad
trailing_frames: 1_000_000 # window of the logged rollout success (the paper: last 1M transitions)
log_every_batches: 1
checkpoint_every_frames: 1_000_000
eval_every_frames: 2_000_000  # deterministic policy on eval_n conditions of eval_bank; 0 = only at the end
eval_bank: controller_3mm
eval_n: 64
torch_threads: 2           # intra-op threads for the PPO update (the env uses one while collecting)
precision: auto           # the PPO update's matrix products: fp32 | bf16 (autocast; outputs, losses and Adam stay fp32) |
                          # auto (bf16 where the CPU has AMX tiles, ~2.5x faster there; fp32 elsewhere: bf16 without them is slower)
learner: torchrl          # the PPO implementation: torchrl (TorchRL's) | sb3 (Stable-Baselines3's, docs/training.md)
collector:                 # where the transitions are collected (docs/cluster.md)
  backend: local           # local: one collector in this process | multiprocess: TorchRL's MultiSyncCollector |
                           # ray: TorchRL's RayCollector (a local Ray cluster, or the one at ray_address)
  num_collectors: 1        # collector processes; each owns num_envs / num_collectors scenes and env.num_workers workers
  ray_address: null        # ray: null starts a local cluster for the run; "auto" or "HOST:PORT" joins a running one
  cpus_per_collector: 1    # ray: CPUs each collector actor requests (its scene workers run inside that share)
sb3:
  squash: false            # learner=sb3 only. false: SB3's diagonal Gaussian, actions clipped to [-1, 1] (the paper's SB3 PPO);
                           # true: a tanh-squashed Gaussian as the torchrl learner's actor (the distribution ablation)
