# @package _global_
# Protocol 2b (SPEC / paper Fig. 4 right): perturbation scale 0, 0.5, 1.0, 1.5 x the training range
# at 3 mm, one frozen bank per sweep point (shared seed), the same bank for every controller. The
# paper's numbers: conf/protocol/paper/robustness_perturbation.yaml.
#   python -m bookrl.protocol +protocol=robustness_perturbation protocol.residual=[r0.pt,r1.pt,r2.pt]
#   python -m bookrl.protocol -m +protocol=robustness_perturbation protocol.point=0,0.5,1.0,1.5 hydra/launcher=joblib ...
protocol:
  name: robustness_perturbation
  figure: curves
  title: Robustness to initialisation perturbation (3 mm)
  sweep: perturbation_scale
  xlabel: Perturbation scale (x training range)
  points:
    - {x: 0.0, bank: perturbation_0p0}
    - {x: 0.5, bank: perturbation_0p5}
    - {x: 1.0, bank: perturbation_1p0}
    - {x: 1.5, bank: perturbation_1p5}
  point: null
  n: null
  residual: []
  ppo_only: []
  runs:
    - {controller: nominal}
    - {controller: residual, checkpoints: "${protocol.residual}"}

hydra:
  callbacks:
    protocol_sweep:
      _target_: bookrl.protocol.SweepCollector
