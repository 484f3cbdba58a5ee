# Nominal geometric controller (bookrl/control/nominal.py); gains in action units per control step.
gain: 0.5                 # fraction of each alignment error corrected per step
gate_lateral_m: 0.001     # forward motion only while |lateral error| < 1 mm ...
gate_vertical_m: 0.002    # ... |height error| < 2 mm ...
gate_yaw_deg: 0.5         # ... |yaw| < 0.5 deg ...
gate_pitch_deg: 1.0       # ... and |pitch| < 1 deg
forward_max: 1.0          # forward step outside the slot (1 unit = 2 mm per step)
forward_min: 0.25         # forward step at the release depth
release_depth_m: 0.115    # release once the leading face is this deep (fingertips still outside the mouth)
push_forward: 0.5         # post-release push step (units)
