# Root config. Compose with an experiment: python -m bookrl.evaluate +experiment=nominal
defaults:
  - bookrl_schema   # typed schema of every group (bookrl/config_schema.py); values come from the YAML files
  - robot: panda
  - env: default
  - nominal: geometric
  - controller: nominal
  - eval: default
  - train: ppo
  - logger: csv
  - bench: default
  - _self_

seed: 0
checkpoint: null     # path to a training checkpoint (residual / ppo_only evaluation, rollout, export)
resume: null         # path to a checkpoint to continue training from
init_from: null      # path to a trained checkpoint whose networks and observation statistics start a new run
                     # (fine-tuning: frames, optimiser and random streams start fresh; resume wins over it)

hydra:
  job:
    chdir: false
  run:
    dir: outputs/${hydra:job.name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: outputs/multirun/${hydra:job.name}/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra:job.num}
