# Numbers from which generate.py writes xarm7.urdf and finger_pad.obj (python urdf/ufactory_xarm7/generate.py).
# Units: m, rad, kg, N, N*m, m/s, rad/s. Each group names its source; SOURCES.md lists the sources in full.
#   [V-kin]  vendor kinematics: xarm_ros xarm_description/config/kinematics/default/xarm7_default_kinematics.yaml
#   [V-urdf] vendor description: xarm_ros xarm_description/urdf/xarm7/xarm7.urdf.xacro (limits, effort,
#            velocity, damping / friction, link_base mass and COM)
#   [V-inert] vendor link inertial yaml "type7 HT BR2": xarm_ros
#            xarm_description/config/link_inertial/xarm7_type7_HT_BR2.yaml (masses and COMs of link1..link7)
#   [V-grip] vendor gripper description: xarm_ros xarm_description/urdf/gripper/xarm_gripper.urdf.xacro
#            (gripper base mass and COM, TCP 0.172 m from the flange)
#   [V-spec] manufacturer's published specification / support pages (126 mm footprint, ~85 mm gripper stroke)
#   [ours]   bookrl's own choices (primitive geometry, finger model, inertia estimates); README.md explains them.
# Numbers written as published go into the URDF as written here; derived geometry (shape centres and sizes,
# bone lengths and angles) is written to 6 significant digits and inertias as %.4e.

name: xarm7                      # robot name

materials:                     # [ours] rgba
  xarm_white: [0.92, 0.92, 0.92, 1]
  xarm_grey: [0.25, 0.25, 0.27, 1]
  xarm_pad: [0.1, 0.1, 0.1, 1]

# Shapes (visual and collision are the same primitive) in the link frame [ours]:
#   cylinder: {r, z: [z0, z1]}    a cylinder about the link's z axis, spanning z0..z1
#   sphere: {r}                   a sphere at the link origin
#   bone: {r}                     a cylinder from the link origin to the origin of the joint the link carries
#   box: {x: [x0, x1], y: [..], z: [..]}  an axis-aligned box given by its extent
#   a shape with `collision_mesh` uses that mesh (written from the same box) as its collision shape.
# Inertia models [ours]: cylinder {r, L, axis} (solid cylinder about the COM, axis in the link frame),
#   box {size} (solid box about the COM), diagonal {i} (ixx = iyy = izz = i, for frame links).
# `elements` is the file in order: links and joints.
elements:
  - link: link_base
    mass: 0.88556                                  # [V-urdf]
    com: [-0.021131, -0.0016302, 0.056488]         # [V-urdf]
    inertia: {cylinder: {r: 0.063, L: 0.12, axis: [0, 0, 1]}}   # [ours]; r: the 126 mm footprint [V-spec]
    material: xarm_white
    shapes:
      - cylinder: {r: 0.063, z: [0, 0.12]}

  - link: link1
    mass: 2.382                                    # [V-inert]
    com: [-0.0002, 0.02905, -0.01233]              # [V-inert]
    inertia: {cylinder: {r: 0.05, L: 0.197, axis: [0, 0, 1]}}
    material: xarm_white
    shapes:
      - cylinder: {r: 0.05, z: [-0.147, 0]}
      - sphere: {r: 0.05}

  - link: link2
    mass: 1.869                                    # [V-inert]
    com: [0.00022, -0.12856, 0.01735]              # [V-inert]
    inertia: {cylinder: {r: 0.05, L: 0.343, axis: [0, 1, 0]}}
    material: xarm_white
    shapes:
      - cylinder: {r: 0.05, z: [-0.06, 0.06]}
      - bone: {r: 0.045}

  - link: link3
    mass: 1.6383                                   # [V-inert]
    com: [0.0466, -0.02463, -0.00768]              # [V-inert]
    inertia: {cylinder: {r: 0.05, L: 0.12, axis: [0, 0, 1]}}
    material: xarm_white
    shapes:
      - cylinder: {r: 0.05, z: [-0.09, 0.03]}
      - bone: {r: 0.045}

  - link: link4
    mass: 1.7269                                   # [V-inert]
    com: [0.07047, -0.11575, 0.012]                # [V-inert]
    inertia: {cylinder: {r: 0.05, L: 0.401, axis: [0.0775, -0.3425, 0]}}   # axis: towards joint5
    material: xarm_white
    shapes:
      - cylinder: {r: 0.05, z: [-0.06, 0.06]}
      - bone: {r: 0.045}

  - link: link5
    mass: 1.3203                                   # [V-inert]
    com: [-0.00032, 0.01604, -0.026]               # [V-inert]
    inertia: {cylinder: {r: 0.045, L: 0.12, axis: [0, 0, 1]}}
    material: xarm_white
    shapes:
      - cylinder: {r: 0.045, z: [-0.1, 0.02]}
      - sphere: {r: 0.045}

  - link: link6
    mass: 1.325                                    # [V-inert]
    com: [0.06469, 0.03278, 0.02141]               # [V-inert]
    inertia: {cylinder: {r: 0.045, L: 0.213, axis: [0.076, 0.097, 0]}}     # axis: towards joint7
    material: xarm_white
    shapes:
      - cylinder: {r: 0.045, z: [-0.05, 0.05]}
      - bone: {r: 0.04}

  - link: link7
    mass: 0.17                                     # [V-inert]
    com: [0, -0.00677, -0.01098]                   # [V-inert]
    inertia: {cylinder: {r: 0.04, L: 0.03, axis: [0, 0, 1]}}
    material: xarm_white
    shapes:
      - cylinder: {r: 0.04, z: [-0.03, 0]}

  # Arm joints: origin xyz / rpy [V-kin]; axis, limits, effort, velocity, damping, friction [V-urdf].
  # The vendor writes quarter turns as 1.5708; the limits +-2 pi and pi are written to 6 decimals.
  - joint: joint1
    type: revolute
    parent: link_base
    child: link1
    xyz: [0, 0, 0.267]
    rpy: [0, 0, 0]
    axis: [0, 0, 1]
    limit: {lower: -6.283185, upper: 6.283185, effort: 50, velocity: 3.14}
    dynamics: {damping: 10, friction: 1}

  - joint: joint2
    type: revolute
    parent: link1
    child: link2
    xyz: [0, 0, 0]
    rpy: [-1.5708, 0, 0]
    axis: [0, 0, 1]
    limit: {lower: -2.059, upper: 2.0944, effort: 50, velocity: 3.14}
    dynamics: {damping: 10, friction: 1}

  - joint: joint3
    type: revolute
    parent: link2
    child: link3
    xyz: [0, -0.293, 0]
    rpy: [1.5708, 0, 0]
    axis: [0, 0, 1]
    limit: {lower: -6.283185, upper: 6.283185, effort: 30, velocity: 3.14}
    dynamics: {damping: 5, friction: 1}

  - joint: joint4
    type: revolute
    parent: link3
    child: link4
    xyz: [0.0525, 0, 0]
    rpy: [1.5708, 0, 0]
    axis: [0, 0, 1]
    limit: {lower: -0.19198, upper: 3.927, effort: 30, velocity: 3.14}
    dynamics: {damping: 5, friction: 1}

  - joint: joint5
    type: revolute
    parent: link4
    child: link5
    xyz: [0.0775, -0.3425, 0]
    rpy: [1.5708, 0, 0]
    axis: [0, 0, 1]
    limit: {lower: -6.283185, upper: 6.283185, effort: 30, velocity: 3.14}
    dynamics: {damping: 5, friction: 1}

  - joint: joint6
    type: revolute
    parent: link5
    child: link6
    xyz: [0, 0, 0]
    rpy: [1.5708, 0, 0]
    axis: [0, 0, 1]
    limit: {lower: -1.69297, upper: 3.141593, effort: 20, velocity: 3.14}
    dynamics: {damping: 2, friction: 1}

  - joint: joint7
    type: revolute
    parent: link6
    child: link7
    xyz: [0.076, 0.097, 0]
    rpy: [-1.5708, 0, 0]
    axis: [0, 0, 1]
    limit: {lower: -6.283185, upper: 6.283185, effort: 20, velocity: 3.14}
    dynamics: {damping: 2, friction: 1}

  # Flange frame [ours]: a tiny inertial so that PyBullet does not give the frame link a default 1 kg.
  - link: link_eef
    mass: 0.001
    com: [0, 0, 0]
    inertia: {diagonal: {i: 1.0e-6}}

  - joint: joint_eef                               # [V-urdf] the vendor's link_eef: the link7 frame (identity)
    type: fixed
    parent: link7
    child: link_eef
    xyz: [0, 0, 0]
    rpy: [0, 0, 0]

  # Gripper body: mass [V-grip]; COM [V-grip] (-0.00065489, -0.0018497, 0.048028) rounded to 5 decimals;
  # geometry and inertia box [ours]: a mount cylinder on the flange and a body box ending 0.045 m behind the TCP.
  - link: xarm_gripper_base
    mass: 0.54156
    com: [-0.00065, -0.00185, 0.04803]
    inertia: {box: {size: [0.06, 0.13, 0.127]}}
    material: xarm_grey
    shapes:
      - cylinder: {r: 0.04, z: [0, 0.03]}
      - box: {x: [-0.03, 0.03], y: [-0.065, 0.065], z: [0.03, 0.127]}

  - joint: gripper_fix                             # [V-grip] gripper on the flange with zero offset
    type: fixed
    parent: link_eef
    child: xarm_gripper_base
    xyz: [0, 0, 0]
    rpy: [0, 0, 0]

  # Fingers [ours]: two prismatic fingers instead of the vendor's linkage, frame at the TCP; 0.0425 m travel
  # each (about 85 mm stroke [V-spec]). Pad: 10 mm thick, 30 mm tall, z -0.040..+0.011 from the TCP,
  # inner face on y = 0; knuckle box behind it. Finger inertia: a 0.05 kg box about its COM.
  - link: left_finger
    <<: &finger
      mass: 0.05
      com: [0, 0.008, -0.025]
      inertia: {box: {size: [0.03, 0.02, 0.065]}}
      material: xarm_pad
      shapes:
        - box: {x: [-0.015, 0.015], y: [0, 0.01], z: [-0.04, 0.011]}
          collision_mesh: finger_pad.obj
          collision_comment: "the pad box as a convex hull: PyBullet's box-box detector makes no contact before penetration"
        - box: {x: [-0.015, 0.015], y: [0.01, 0.022], z: [-0.065, -0.04]}

  - joint: left_finger_joint
    <<: &finger_joint
      type: prismatic
      parent: xarm_gripper_base
      xyz: [0, 0, 0.172]                           # [V-grip] TCP distance
      axis: [0, 1, 0]
      limit: {lower: 0, upper: 0.0425, effort: 50, velocity: 0.2}
      dynamics: {damping: 0.1, friction: 0}
    child: left_finger
    rpy: [0, 0, 0]

  - link: right_finger
    <<: *finger

  - joint: right_finger_joint                      # the left finger's frame turned by pi about z
    <<: *finger_joint
    child: right_finger
    rpy: [0, 0, 3.14159]

  # TCP frame: 0.172 m along flange z [V-grip]; tiny inertial as for link_eef [ours].
  - link: link_tcp
    mass: 0.001
    com: [0, 0, 0]
    inertia: {diagonal: {i: 1.0e-6}}

  - joint: joint_tcp
    type: fixed
    parent: xarm_gripper_base
    child: link_tcp
    xyz: [0, 0, 0.172]
    rpy: [0, 0, 0]
