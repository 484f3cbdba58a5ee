<?xml version="1.0"?>
<!-- UFactory xArm7 + parallel gripper, bookrl project (MIT). Written from the numeric facts in
     shared/facts/xarm7.md (vendor kinematics, masses, COMs); primitive geometry and estimated
     inertias are ours. See README.md in this folder. -->
<robot name="xarm7">

  <material name="xarm_white"><color rgba="0.92 0.92 0.92 1"/></material>
  <material name="xarm_grey"><color rgba="0.25 0.25 0.27 1"/></material>
  <material name="xarm_pad"><color rgba="0.1 0.1 0.1 1"/></material>

  <link name="link_base">
    <inertial>
      <origin xyz="-0.021131 -0.0016302 0.056488" rpy="0 0 0"/>
      <mass value="0.88556"/>
      <inertia ixx="1.9414e-03" ixy="0" ixz="0" iyy="1.9414e-03" iyz="0" izz="1.7574e-03"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.063" length="0.12"/></geometry>
      <material name="xarm_white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.063" length="0.12"/></geometry>
    </collision>
  </link>

  <link name="link1">
    <inertial>
      <origin xyz="-0.0002 0.02905 -0.01233" rpy="0 0 0"/>
      <mass value="2.382"/>
      <inertia ixx="9.1923e-03" ixy="0" ixz="0" iyy="9.1923e-03" iyz="0" izz="2.9775e-03"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.0735" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.147"/></geometry>
      <material name="xarm_white"/>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.05"/></geometry>
      <material name="xarm_white"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.0735" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.147"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.05"/></geometry>
    </collision>
  </link>

  <link name="link2">
    <inertial>
      <origin xyz="0.00022 -0.12856 0.01735" rpy="0 0 0"/>
      <mass value="1.869"/>
      <inertia ixx="1.9492e-02" ixy="0" ixz="0" iyy="2.3363e-03" iyz="0" izz="1.9492e-02"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.12"/></geometry>
      <material name="xarm_white"/>
    </visual>
    <visual>
      <origin xyz="0 -0.1465 0" rpy="0 1.5708 -1.5708"/>
      <geometry><cylinder radius="0.045" length="0.293"/></geometry>
      <material name="xarm_white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.12"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 -0.1465 0" rpy="0 1.5708 -1.5708"/>
      <geometry><cylinder radius="0.045" length="0.293"/></geometry>
    </collision>
  </link>

  <link name="link3">
    <inertial>
      <origin xyz="0.0466 -0.02463 -0.00768" rpy="0 0 0"/>
      <mass value="1.6383"/>
      <inertia ixx="2.9899e-03" ixy="0" ixz="0" iyy="2.9899e-03" iyz="0" izz="2.0479e-03"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.03" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.12"/></geometry>
      <material name="xarm_white"/>
    </visual>
    <visual>
      <origin xyz="0.02625 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.045" length="0.0525"/></geometry>
      <material name="xarm_white"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.03" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.12"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.02625 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.045" length="0.0525"/></geometry>
    </collision>
  </link>

  <link name="link4">
    <inertial>
      <origin xyz="0.07047 -0.11575 0.012" rpy="0 0 0"/>
      <mass value="1.7269"/>
      <inertia ixx="2.3145e-02" ixy="4.7488e-03" ixz="0" iyy="3.2332e-03" iyz="0" izz="2.4220e-02"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.12"/></geometry>
      <material name="xarm_white"/>
    </visual>
    <visual>
      <origin xyz="0.03875 -0.17125 0" rpy="0 1.5708 -1.34827"/>
      <geometry><cylinder radius="0.045" length="0.351159"/></geometry>
      <material name="xarm_white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.12"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.03875 -0.17125 0" rpy="0 1.5708 -1.34827"/>
      <geometry><cylinder radius="0.045" length="0.351159"/></geometry>
    </collision>
  </link>

  <link name="link5">
    <inertial>
      <origin xyz="-0.00032 0.01604 -0.026" rpy="0 0 0"/>
      <mass value="1.3203"/>
      <inertia ixx="2.2528e-03" ixy="0" ixz="0" iyy="2.2528e-03" iyz="0" izz="1.3368e-03"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.04" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.12"/></geometry>
      <material name="xarm_white"/>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.045"/></geometry>
      <material name="xarm_white"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.04" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.12"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.045"/></geometry>
    </collision>
  </link>

  <link name="link6">
    <inertial>
      <origin xyz="0.06469 0.03278 0.02141" rpy="0 0 0"/>
      <mass value="1.325"/>
      <inertia ixx="4.0299e-03" ixy="-2.1064e-03" ixz="0" iyy="2.9919e-03" iyz="0" izz="5.6803e-03"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.1"/></geometry>
      <material name="xarm_white"/>
    </visual>
    <visual>
      <origin xyz="0.038 0.0485 0" rpy="0 1.5708 0.906194"/>
      <geometry><cylinder radius="0.04" length="0.123227"/></geometry>
      <material name="xarm_white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.1"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.038 0.0485 0" rpy="0 1.5708 0.906194"/>
      <geometry><cylinder radius="0.04" length="0.123227"/></geometry>
    </collision>
  </link>

  <link name="link7">
    <inertial>
      <origin xyz="0 -0.00677 -0.01098" rpy="0 0 0"/>
      <mass value="0.17"/>
      <inertia ixx="8.0750e-05" ixy="0" ixz="0" iyy="8.0750e-05" iyz="0" izz="1.3600e-04"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.015" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.03"/></geometry>
      <material name="xarm_white"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.015" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.03"/></geometry>
    </collision>
  </link>

  <joint name="joint1" type="revolute">
    <parent link="link_base"/>
    <child link="link1"/>
    <origin xyz="0 0 0.267" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185" upper="6.283185" effort="50" velocity="3.14"/>
    <dynamics damping="10" friction="1"/>
  </joint>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0" rpy="-1.5708 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.059" upper="2.0944" effort="50" velocity="3.14"/>
    <dynamics damping="10" friction="1"/>
  </joint>

  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0 -0.293 0" rpy="1.5708 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185" upper="6.283185" effort="30" velocity="3.14"/>
    <dynamics damping="5" friction="1"/>
  </joint>

  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0.0525 0 0" rpy="1.5708 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.19198" upper="3.927" effort="30" velocity="3.14"/>
    <dynamics damping="5" friction="1"/>
  </joint>

  <joint name="joint5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0.0775 -0.3425 0" rpy="1.5708 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185" upper="6.283185" effort="30" velocity="3.14"/>
    <dynamics damping="5" friction="1"/>
  </joint>

  <joint name="joint6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0 0 0" rpy="1.5708 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.69297" upper="3.141593" effort="20" velocity="3.14"/>
    <dynamics damping="2" friction="1"/>
  </joint>

  <joint name="joint7" type="revolute">
    <parent link="link6"/>
    <child link="link7"/>
    <origin xyz="0.076 0.097 0" rpy="-1.5708 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185" upper="6.283185" effort="20" velocity="3.14"/>
    <dynamics damping="2" friction="1"/>
  </joint>

  <link name="link_eef">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="1.0000e-06" ixy="0" ixz="0" iyy="1.0000e-06" iyz="0" izz="1.0000e-06"/>
    </inertial>
  </link>

  <joint name="joint_eef" type="fixed">
    <parent link="link7"/>
    <child link="link_eef"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

  <link name="xarm_gripper_base">
    <inertial>
      <origin xyz="-0.00065 -0.00185 0.04803" rpy="0 0 0"/>
      <mass value="0.54156"/>
      <inertia ixx="1.4906e-03" ixy="0" ixz="0" iyy="8.9037e-04" iyz="0" izz="9.2517e-04"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.015" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.03"/></geometry>
      <material name="xarm_grey"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.0785" rpy="0 0 0"/>
      <geometry><box size="0.06 0.13 0.097"/></geometry>
      <material name="xarm_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.015" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.03"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0.0785" rpy="0 0 0"/>
      <geometry><box size="0.06 0.13 0.097"/></geometry>
    </collision>
  </link>

  <joint name="gripper_fix" type="fixed">
    <parent link="link_eef"/>
    <child link="xarm_gripper_base"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

  <link name="left_finger">
    <inertial>
      <origin xyz="0 0.008 -0.025" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="1.9271e-05" ixy="0" ixz="0" iyy="2.1354e-05" iyz="0" izz="5.4167e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 0.005 -0.0145" rpy="0 0 0"/>
      <geometry><box size="0.03 0.01 0.051"/></geometry>
      <material name="xarm_pad"/>
    </visual>
    <visual>
      <origin xyz="0 0.016 -0.0525" rpy="0 0 0"/>
      <geometry><box size="0.03 0.012 0.025"/></geometry>
      <material name="xarm_pad"/>
    </visual>
    <collision>
      <!-- the pad box as a convex hull: PyBullet's box-box detector makes no contact before penetration -->
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="finger_pad.obj"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0.016 -0.0525" rpy="0 0 0"/>
      <geometry><box size="0.03 0.012 0.025"/></geometry>
    </collision>
  </link>

  <joint name="left_finger_joint" type="prismatic">
    <parent link="xarm_gripper_base"/>
    <child link="left_finger"/>
    <origin xyz="0 0 0.172" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="0.0425" effort="50" velocity="0.2"/>
    <dynamics damping="0.1" friction="0"/>
  </joint>

  <link name="right_finger">
    <inertial>
      <origin xyz="0 0.008 -0.025" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="1.9271e-05" ixy="0" ixz="0" iyy="2.1354e-05" iyz="0" izz="5.4167e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 0.005 -0.0145" rpy="0 0 0"/>
      <geometry><box size="0.03 0.01 0.051"/></geometry>
      <material name="xarm_pad"/>
    </visual>
    <visual>
      <origin xyz="0 0.016 -0.0525" rpy="0 0 0"/>
      <geometry><box size="0.03 0.012 0.025"/></geometry>
      <material name="xarm_pad"/>
    </visual>
    <collision>
      <!-- the pad box as a convex hull: PyBullet's box-box detector makes no contact before penetration -->
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="finger_pad.obj"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0.016 -0.0525" rpy="0 0 0"/>
      <geometry><box size="0.03 0.012 0.025"/></geometry>
    </collision>
  </link>

  <joint name="right_finger_joint" type="prismatic">
    <parent link="xarm_gripper_base"/>
    <child link="right_finger"/>
    <origin xyz="0 0 0.172" rpy="0 0 3.14159"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="0.0425" effort="50" velocity="0.2"/>
    <dynamics damping="0.1" friction="0"/>
  </joint>

  <link name="link_tcp">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="1.0000e-06" ixy="0" ixz="0" iyy="1.0000e-06" iyz="0" izz="1.0000e-06"/>
    </inertial>
  </link>

  <joint name="joint_tcp" type="fixed">
    <parent link="xarm_gripper_base"/>
    <child link="link_tcp"/>
    <origin xyz="0 0 0.172" rpy="0 0 0"/>
  </joint>

</robot>
