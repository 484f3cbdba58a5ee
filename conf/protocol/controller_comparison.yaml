# @package _global_
# Protocol 1 (SPEC / paper Fig. 3b): nominal, ppo_only x3 seeds, residual x3 seeds on the frozen
# 2,000-condition bank at 3 mm clearance. The paper's numbers: conf/protocol/paper/controller_comparison.yaml.
#   python -m bookrl.protocol +protocol=controller_comparison \
#       protocol.residual=[r0.pt,r1.pt,r2.pt] protocol.ppo_only=[p0.pt,p1.pt,p2.pt]
protocol:
  name: controller_comparison
  figure: bars               # bars: controller_bars per point | curves: robustness_curves over the points
  title: Controller comparison (3 mm clearance)
  sweep: null                # not a sweep: one point
  xlabel: null
  points:                    # x (the swept value, here the clearance in mm) -> frozen bank
    - {x: 3.0, bank: controller_3mm}
  point: null                # evaluate only the point with this x (null = all points)
  n: null                    # evaluate the first n conditions of each bank (null = the whole bank)
  residual: []               # checkpoint paths (one per training seed); none = controller skipped
  ppo_only: []
  runs:                      # controllers in order; nominal needs no checkpoint
    - {controller: nominal}
    - {controller: ppo_only, checkpoints: "${protocol.ppo_only}"}
    - {controller: residual, checkpoints: "${protocol.residual}"}
