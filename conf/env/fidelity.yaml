# The stiffest contact model measured so far (issue 9, docs/contact_fidelity.md), as one choice:
#   python -m bookrl.evaluate +experiment=nominal env=fidelity eval.bank=clearance_1mm eval.n=100
# Book and neighbour boxes as polyhedral hulls (face-clipped manifolds), a stiff book contact spring,
# a force-limited servo (gravity compensation, 15 N / 1 N m task wrench) and 240 Hz physics with 15
# solver iterations. Measured, first 100 conditions, nominal: lateral overlap median / p90 / max
# 0.17 / 0.30 / 0.56 mm at 1 mm clearance (the default model: 0.74 / 1.49 / 6.59 mm), at ~1.4x the
# default's physics CPU cost. Not the default: the issue's target (p90 <= 0.2, max <= 0.5 mm for a trained
# residual too) and its cost bound are not met, and a residual trained on it does not beat the nominal
# at 3M transitions (docs/results/contact/sat_hull_quick_s0.md).
defaults:
  - default
  - _self_

physics_hz: 240
solver_iterations: 15
contact:
  box_contacts: sat_hull
  book_stiffness: 1.0e6
  book_damping: 5.0e3
control:
  drive:
    gravity_compensation: true
    wrench_limit: [15.0, 15.0, 15.0, 1.0, 1.0, 1.0]
    torque_floor_nm: 0.5
