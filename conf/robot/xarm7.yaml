# UFactory xArm7 + parallel gripper (our own URDF, see urdf/ufactory_xarm7/README.md).
name: xarm7                                  # robot identifier
urdf: urdf/ufactory_xarm7/xarm7.urdf         # repo-relative URDF path (panda: "pybullet_data:franka_panda/panda.urdf")
base_position: [0.0, 0.0, 0.0]               # world position of link_base (m); loaded with a fixed base
tcp_link: link_tcp                           # tool frame: z = approach, y = finger closing axis, 0.172 m from the flange
arm_joints: [joint1, joint2, joint3, joint4, joint5, joint6, joint7]   # revolute arm joints, base to wrist
finger_joints: [left_finger_joint, right_finger_joint]                 # prismatic; 0 = closed, +q opens; gear-coupled (ratio -1)
finger_max_m: 0.0425                         # per-finger travel (m); opening between pads = 2*q, ~85 mm max
finger_force_n: 40.0                         # torque-hold squeeze force per finger (N)
fingertip_ahead_m: 0.015                     # finger collision boxes end 15.0 mm ahead of the TCP along the approach axis (measured in the scene)
# Joint limits (rad): the manufacturer's official working range (J1,J3,J5,J7 +-360 deg; J2 -118..120;
# J4 -11..225; J6 -97..180), clipped to the URDF limits where the URDF is narrower (J2 lower -2.059, J4 lower -0.19198).
joint_lower: [-6.283185, -2.059, -6.283185, -0.19198, -6.283185, -1.692969, -6.283185]
joint_upper: [6.283185, 2.094395, 6.283185, 3.926991, 6.283185, 3.141593, 6.283185]
joint_max_velocity: [3.14, 3.14, 3.14, 3.14, 3.14, 3.14, 3.14]         # rad/s (180 deg/s)
joint_max_force: [50.0, 50.0, 30.0, 30.0, 30.0, 20.0, 20.0]            # N*m, URDF effort limits
# Pre-insertion ready pose (seed of the start-pose IK table): TCP at (0.454, 0.0, 0.720), the nominal start pose
# for the shelf of conf/env/default.yaml (base-board top z = 0.60), in bookrl.robot.tool_rotation's orientation:
# approach (TCP z) = world +x, TCP x = world +z, finger axis (TCP y) = world -y. Planar elbow-up branch found by
# damped-least-squares IK (J1 = J3 = J5 = J7 = 0): margins to the limited joints J2 / J4 / J6 are 1.31 / 1.19 / 1.81 rad
# over the whole row (slot y in [-0.3, 0.3], table from this seed: joints change by <= 0.034 rad per 10 mm of y) and
# >= 1.19 rad along the 200 mm insertion stroke.
# "+x" rather than "-x": the two differ by pi on J7 only (same margins), and "-x" is mis-built by
# bookrl.robot.tool_rotation (its approach axis comes out as world -x).
tcp_up_axis: "+x"                  # TCP axis that points world-up in the insertion pose
ready_q: [0.0, -0.6896, 0.0, 1.0, 0.0, 0.1188, 0.0]
