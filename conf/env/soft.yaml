# The soft contact model every figure before the honest physics was measured on: box-box contacts, the solver's
# own ERP, the servo at the vendor torque limits, 120 Hz physics with 50 solver iterations, and the paper's release
# and reward. The book sinks
# 0.3-0.8 mm into its neighbours in the median episode (nominal, 1-5 mm clearance) and a policy trained on it
# learns to push through (docs/physics.md). Kept so that the earlier figures reproduce:
#   python -m bookrl.evaluate +experiment=nominal env=soft env.success.max_overlap_mm=null
# (max_overlap_mm=null: the paper's verdict those figures were judged by; with the bound, the same episodes under
# the task's verdict).
defaults:
  - default
  - _self_

physics_hz: 120
solver_iterations: 50
reward:
  overlap_per_mm: 0.0
contact:
  box_contacts: box
  book_stiffness: null
  book_damping: null
control:
  stuck_release:
    enabled: false
  release_ceiling:
    enabled: false
  release_at_rest: false
  drive:
    gravity_compensation: false
    wrench_limit: null
    torque_floor_nm: 0.0
