# @package _global_
# Protocol 2a (SPEC / paper Fig. 4 left): clearance 1-5 mm, one frozen bank per sweep point (all
# sweep banks share one seed, so points differ only in the clearance); the same bank for every
# controller; residual as mean +- sample SD over its checkpoints. The paper's numbers:
# conf/protocol/paper/robustness_clearance.yaml.
#   all points in one command:
#     python -m bookrl.protocol +protocol=robustness_clearance protocol.residual=[r0.pt,r1.pt,r2.pt]
#   one job per point (figures of the whole sweep are drawn into the sweep dir when all jobs end):
#     python -m bookrl.protocol -m +protocol=robustness_clearance protocol.point=1,2,3,4,5 \
#         hydra/launcher=joblib protocol.residual=[r0.pt,r1.pt,r2.pt]
protocol:
  name: robustness_clearance
  figure: curves
  title: Robustness to slot clearance
  sweep: clearance_mm
  xlabel: Slot clearance (mm)
  points:
    - {x: 1.0, bank: clearance_1mm}
    - {x: 2.0, bank: clearance_2mm}
    - {x: 3.0, bank: clearance_3mm}
    - {x: 4.0, bank: clearance_4mm}
    - {x: 5.0, bank: clearance_5mm}
  point: null                # one sweep value (multirun: protocol.point=1,2,3,4,5); null = all points
  n: null
  residual: []
  ppo_only: []
  runs:
    - {controller: nominal}
    - {controller: residual, checkpoints: "${protocol.residual}"}

hydra:
  callbacks:
    protocol_sweep:          # after a multirun: aggregate the jobs' summaries and draw the sweep figure
      _target_: bookrl.protocol.SweepCollector
