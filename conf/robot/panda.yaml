# Franka Panda from pybullet_data (franka_panda/panda.urdf; moving joints 0-6 arm, 9-10 fingers; TCP link
# panda_grasptarget, 0.105 m from panda_hand along z, vendor TCP 0.1034 m). Joint limits, velocities and
# torques: Franka Emika's published robot specification ("Control parameters" of the Franka Control
# Interface documentation); the pybullet_data model has placeholder inertias (0.1 kg m^2 on every link),
# approximate masses and a finger effort of 20 N (vendor: 100 N continuous).
name: panda
urdf: pybullet_data:franka_panda/panda.urdf   # "pybullet_data:" prefix = file shipped with pybullet; else repo-relative
base_position: [0.0, 0.0, 0.0]                # world position of the fixed base (m)
tcp_link: panda_grasptarget                   # tool centre point: z = approach, y = finger closing axis
arm_joints: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6, panda_joint7]
finger_joints: [panda_finger_joint1, panda_finger_joint2]
finger_max_m: 0.04                            # per-finger stroke (m); opening = sum of both
fingertip_ahead_m: 0.011                      # finger collision boxes end 11.2 mm ahead of the TCP along the approach axis (measured in the scene)
finger_force_n: 40.0                          # torque-hold squeeze per finger (N); URDF effort limit is 20 -> raised below
# Vendor limits (the pybullet_data URDF declares wider hard limits; we clamp to these).
joint_lower: [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]
joint_upper: [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]
joint_max_velocity: [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]   # rad/s
joint_max_force: [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]          # N*m
tcp_up_axis: "+x"                             # TCP axis that points world-up in the insertion pose (z = approach)
# Seed for the start-pose IK: tool horizontal into the shelf at (0.45, 0, 0.72), elbow up, no wrist flip
# (a horizontal tool at lower heights needs joint 6 beyond its 3.75 rad limit or a wrist flip).
ready_q: [0.0, -0.75, 0.0, -2.50, 0.0, 3.32, 0.785]
