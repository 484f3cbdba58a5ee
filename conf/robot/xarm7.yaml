# UFactory xArm7 + parallel gripper (our own URDF, see urdf/ufactory_xarm7/README.md).
name: xarm7                                  # robot identifier
urdf: urdf/ufactory_xarm7/xarm7.urdf         # repo-relative URDF path (panda: "pybullet_data:franka_panda/panda.urdf")
base_position: [0.0, 0.0, 0.0]               # world position of link_base (m); loaded with a fixed base
tcp_link: link_tcp                           # tool frame: z = approach, y = finger closing axis, 0.172 m from the flange
arm_joints: [joint1, joint2, joint3, joint4, joint5, joint6, joint7]   # revolute arm joints, base to wrist
finger_joints: [left_finger_joint, right_finger_joint]                 # prismatic; 0 = closed, +q opens; gear-coupled (ratio -1)
finger_max_m: 0.0425                         # per-finger travel (m); opening between pads = 2*q, ~85 mm max
finger_force_n: 40.0                         # torque-hold squeeze force per finger (N)
# Joint limits (rad): the manufacturer's official working range (J1,J3,J5,J7 +-360 deg; J2 -118..120;
# J4 -11..225; J6 -97..180), clipped to the URDF limits where the URDF is narrower (J2 lower -2.059, J4 lower -0.19198).
joint_lower: [-6.283185, -2.059, -6.283185, -0.19198, -6.283185, -1.692969, -6.283185]
joint_upper: [6.283185, 2.094395, 6.283185, 3.926991, 6.283185, 3.141593, 6.283185]
joint_max_velocity: [3.14, 3.14, 3.14, 3.14, 3.14, 3.14, 3.14]         # rad/s (180 deg/s)
joint_max_force: [50.0, 50.0, 30.0, 30.0, 30.0, 20.0, 20.0]            # N*m, URDF effort limits
# Pre-insertion ready pose, found by damped-least-squares IK: TCP at (0.45, 0.0, 0.37), pointing along world +x
# (TCP z = +x, y = +y, x = -z). Wrist-flipped branch (joint5 = pi), chosen for its joint-limit margin (>= 0.58 rad).
tcp_up_axis: "-x"                  # TCP axis that points world-up in the insertion pose
ready_q: [0.0, -0.7572, 0.0, 0.3904, 3.1416, 0.4232, 0.0]
