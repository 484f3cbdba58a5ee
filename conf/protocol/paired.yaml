# @package _global_
# Protocol 4 (SPEC / paper Sec. IV-D, Table IV): the hardware paired study, in simulation on the
# xArm7 at the deployment rate (20 Hz) with movable neighbour books (the paper's named sim-to-real gap).
# 30 matched conditions = 3 constraint levels x 10 perturbations; 3 shelf locations as blocking
# (location = locations[(perturbation + level) % 3], so all 9 level-location pairs appear). Each
# condition runs once per controller; exact two-sided McNemar test on the discordant pairs.
#   python -m bookrl.protocol +protocol=paired protocol.residual=[r0.pt]
# robot, env.control_hz, env.neighbours are ordinary overrides (e.g. robot=panda env.neighbours=static).
# The paper's numbers: conf/protocol/paper/paired.yaml.
defaults:
  - override /robot: xarm7

# The hardware study runs whatever policy it is given on the xArm7 at 20 Hz: a policy trained on the Panda at 60 Hz
# is transferred there on purpose, and every summary records it (transfer: {key: {trained, used}}; bookrl.binding).
transfer: [robot.name, env.control_hz]

env:
  control_hz: 20             # paper: real deployment evaluates the policy at 20 Hz
  neighbours: dynamic        # real books shift under contact; fixed geometry = env.neighbours=static

protocol:
  name: paired
  levels: [loose, medium, tight]
  # The paper's levels are categorical physical configurations, not calibrated clearances; these are
  # our choice: loose = the 5 mm sweep end, medium = the deployment-matched 3.84 mm, tight = training 3 mm.
  clearances_mm: [5.0, 3.84, 3.0]
  locations: [2, 5, 8]       # slot indices (of env.shelf.num_locations) standing in for the 3 physical locations
  lateral_mm: 3.0            # +- lateral start offset (paper: 3 mm)
  yaw_deg: 3.0               # +- yaw start offset (paper: 3 deg)
  # Perceived-slot-frame error (env.perturbation.slot_lateral_m / slot_yaw_deg: the vision estimate of the slot
  # vs the true gap), which every frozen bank carries: none = the paper's 30 conditions as listed (exact slot);
  # drawn = each condition also carries one, drawn as the banks draw it (uniform, training range, scale 1) from
  # (seed, condition): the same shelf, levels, locations and offsets, frozen by the seed.
  slot_error: none           # none | drawn
  seed: 3006                 # shelf layout (neighbour sizes, recesses, other gaps) from sample_row(seed, ...)
  shared_layout: true        # one shelf for all 30 conditions (one physical shelf); false = a layout per condition
  n: null                    # run only the first n perturbations of every level (smoke tests; null = all 10)
  controller_a: nominal      # the table's A and B (report: controller_a / controller_b)
  controller_b: residual
  residual: []               # checkpoint(s) of controller_b; several = one paired table per checkpoint
  ppo_only: []
