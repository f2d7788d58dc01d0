<?xml version="1.0"?>
<!--
  PR2 stand-in, made of primitives only (nothing to download).

  Frame: origin on the floor under the base centre, x forward, y left, z up.
  Kinematics in the spirit of the PR2: a wide square base, a torso column with the right shoulder on
  its front at 0.95 m, a 0.1 m offset from shoulder pan to shoulder lift, roll joints in the upper arm,
  forearm and wrist (7 DoF), and a parallel gripper with two prismatic fingers.
  Link lengths are longer than the real robot's (0.55 m upper arm, 0.50 m forearm) so that the arm
  reaches past the table centre with a top-down grasp.
  A head on a neck carries `head_camera` at 1.45 m, pitched 55 deg down at the table: the simulated
  Kinect of the vision node renders from that link (x along the optical axis, z up, as a ROS
  camera_link; its child `head_camera_optical_frame` is the optical frame of the camera topics).
  `r_gripper_tool_frame` is the grasp point: on the gripper axis, 2 cm up from the fingertips.
  Only the right arm exists: it is the arm that does the work in the paper.
-->
<robot name="pr2">
  <material name="pr2_base_grey"><color rgba="0.42 0.42 0.45 1"/></material>
  <material name="pr2_white"><color rgba="0.88 0.88 0.86 1"/></material>
  <material name="pr2_dark"><color rgba="0.12 0.12 0.14 1"/></material>
  <material name="pr2_blue"><color rgba="0.25 0.35 0.60 1"/></material>

  <link name="base_link">
    <inertial><origin xyz="0 0 0.15"/><mass value="80"/>
      <inertia ixx="2.3" ixy="0" ixz="0" iyy="2.3" iyz="0" izz="3.3"/></inertial>
    <visual><origin xyz="0 0 0.15"/><geometry><box size="0.5 0.5 0.3"/></geometry>
      <material name="pr2_base_grey"/></visual>
    <collision><origin xyz="0 0 0.15"/><geometry><box size="0.5 0.5 0.3"/></geometry></collision>
  </link>

  <joint name="torso_joint" type="fixed">
    <parent link="base_link"/><child link="torso_link"/><origin xyz="-0.05 0 0.3"/>
  </joint>
  <link name="torso_link">
    <inertial><origin xyz="0 0 0.4"/><mass value="20"/>
      <inertia ixx="1.3" ixy="0" ixz="0" iyy="1.2" iyz="0" izz="0.4"/></inertial>
    <visual><origin xyz="0 0 0.4"/><geometry><box size="0.3 0.4 0.8"/></geometry>
      <material name="pr2_white"/></visual>
    <collision><origin xyz="0 0 0.4"/><geometry><box size="0.3 0.4 0.8"/></geometry></collision>
  </link>

  <joint name="head_joint" type="fixed">
    <parent link="torso_link"/><child link="head_link"/><origin xyz="0 0 0.8"/>
  </joint>
  <link name="head_link">
    <inertial><origin xyz="0 0 0.3"/><mass value="3"/>
      <inertia ixx="0.03" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.03"/></inertial>
    <visual><origin xyz="0 0 0.14"/><geometry><cylinder radius="0.04" length="0.28"/></geometry>
      <material name="pr2_dark"/></visual>
    <visual><origin xyz="0.0 0 0.33"/><geometry><box size="0.2 0.3 0.12"/></geometry>
      <material name="pr2_white"/></visual>
    <!-- the Kinect bar, behind the camera origin so it never enters the rendered image -->
    <visual><origin xyz="0.09 0 0.42"/><geometry><box size="0.06 0.28 0.04"/></geometry>
      <material name="pr2_dark"/></visual>
    <collision><origin xyz="0.0 0 0.33"/><geometry><box size="0.2 0.3 0.12"/></geometry></collision>
  </link>

  <joint name="head_camera_joint" type="fixed">
    <parent link="head_link"/><child link="head_camera"/>
    <origin xyz="0.14 0 0.35" rpy="0 0.9599 0"/>
  </joint>
  <link name="head_camera">
    <inertial><mass value="0.01"/><inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial>
  </link>
  <!-- the optical frame the camera topics are stamped with: z along the optical axis, x right, y down -->
  <joint name="head_camera_optical_joint" type="fixed">
    <parent link="head_camera"/><child link="head_camera_optical_frame"/>
    <origin xyz="0 0 0" rpy="-1.5708 0 -1.5708"/>
  </joint>
  <link name="head_camera_optical_frame">
    <inertial><mass value="0.001"/><inertia ixx="1e-7" ixy="0" ixz="0" iyy="1e-7" iyz="0" izz="1e-7"/></inertial>
  </link>

  <!-- right arm: 7 revolute joints -->
  <joint name="r_shoulder_pan_joint" type="revolute">
    <parent link="torso_link"/><child link="r_shoulder_pan_link"/>
    <origin xyz="0.0 -0.19 0.65"/><axis xyz="0 0 1"/>
    <limit lower="-2.0" upper="2.0" effort="300" velocity="2.0"/>
  </joint>
  <link name="r_shoulder_pan_link">
    <inertial><mass value="3.0"/><inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.01"/></inertial>
    <visual><geometry><cylinder radius="0.07" length="0.18"/></geometry><material name="pr2_white"/></visual>
    <collision><geometry><cylinder radius="0.07" length="0.18"/></geometry></collision>
  </link>

  <joint name="r_shoulder_lift_joint" type="revolute">
    <parent link="r_shoulder_pan_link"/><child link="r_shoulder_lift_link"/>
    <origin xyz="0.1 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.0" upper="1.4" effort="300" velocity="2.0"/>
  </joint>
  <link name="r_shoulder_lift_link">
    <inertial><mass value="2.0"/><inertia ixx="0.005" ixy="0" ixz="0" iyy="0.005" iyz="0" izz="0.005"/></inertial>
    <visual><geometry><sphere radius="0.07"/></geometry><material name="pr2_blue"/></visual>
  </link>

  <joint name="r_upper_arm_roll_joint" type="revolute">
    <parent link="r_shoulder_lift_link"/><child link="r_upper_arm_link"/>
    <origin xyz="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-2.5" upper="2.5" effort="200" velocity="3.0"/>
  </joint>
  <link name="r_upper_arm_link">
    <inertial><origin xyz="0.275 0 0"/><mass value="2.0"/>
      <inertia ixx="0.003" ixy="0" ixz="0" iyy="0.04" iyz="0" izz="0.04"/></inertial>
    <visual><origin xyz="0.275 0 0" rpy="0 1.5708 0"/><geometry><cylinder radius="0.05" length="0.45"/></geometry>
      <material name="pr2_white"/></visual>
    <collision><origin xyz="0.275 0 0" rpy="0 1.5708 0"/><geometry><cylinder radius="0.05" length="0.41"/></geometry></collision>
  </link>

  <joint name="r_elbow_flex_joint" type="revolute">
    <parent link="r_upper_arm_link"/><child link="r_elbow_flex_link"/>
    <origin xyz="0.55 0 0"/><axis xyz="0 1 0"/>
    <limit lower="0.0" upper="3.05" effort="200" velocity="3.0"/>
  </joint>
  <link name="r_elbow_flex_link">
    <inertial><mass value="1.0"/><inertia ixx="0.002" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.002"/></inertial>
    <visual><geometry><sphere radius="0.055"/></geometry><material name="pr2_blue"/></visual>
  </link>

  <joint name="r_forearm_roll_joint" type="revolute">
    <parent link="r_elbow_flex_link"/><child link="r_forearm_link"/>
    <origin xyz="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-3.0" upper="3.0" effort="100" velocity="3.0"/>
  </joint>
  <link name="r_forearm_link">
    <inertial><origin xyz="0.25 0 0"/><mass value="1.5"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.027" iyz="0" izz="0.027"/></inertial>
    <visual><origin xyz="0.25 0 0" rpy="0 1.5708 0"/><geometry><cylinder radius="0.045" length="0.4"/></geometry>
      <material name="pr2_white"/></visual>
    <collision><origin xyz="0.25 0 0" rpy="0 1.5708 0"/><geometry><cylinder radius="0.045" length="0.36"/></geometry></collision>
  </link>

  <joint name="r_wrist_flex_joint" type="revolute">
    <parent link="r_forearm_link"/><child link="r_wrist_flex_link"/>
    <origin xyz="0.50 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.2" upper="2.2" effort="100" velocity="3.0"/>
  </joint>
  <link name="r_wrist_flex_link">
    <inertial><mass value="0.3"/><inertia ixx="0.0003" ixy="0" ixz="0" iyy="0.0003" iyz="0" izz="0.0003"/></inertial>
    <visual><geometry><sphere radius="0.04"/></geometry><material name="pr2_blue"/></visual>
  </link>

  <joint name="r_wrist_roll_joint" type="revolute">
    <parent link="r_wrist_flex_link"/><child link="r_gripper_palm_link"/>
    <origin xyz="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-3.1" upper="3.1" effort="100" velocity="3.0"/>
  </joint>
  <link name="r_gripper_palm_link">
    <inertial><origin xyz="0.03 0 0"/><mass value="0.4"/>
      <inertia ixx="0.0007" ixy="0" ixz="0" iyy="0.0002" iyz="0" izz="0.0007"/></inertial>
    <visual><origin xyz="0.03 0 0"/><geometry><box size="0.06 0.13 0.05"/></geometry><material name="pr2_dark"/></visual>
    <collision><origin xyz="0.03 0 0"/><geometry><box size="0.06 0.13 0.05"/></geometry></collision>
  </link>

  <joint name="r_gripper_l_finger_joint" type="prismatic">
    <parent link="r_gripper_palm_link"/><child link="r_gripper_l_finger_link"/>
    <origin xyz="0.06 0 0"/><axis xyz="0 1 0"/>
    <limit lower="0.0" upper="0.055" effort="40" velocity="0.2"/>
  </joint>
  <link name="r_gripper_l_finger_link">
    <inertial><origin xyz="0.03 0.006 0"/><mass value="0.05"/>
      <inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial>
    <visual><origin xyz="0.03 0.006 0"/><geometry><box size="0.06 0.012 0.025"/></geometry><material name="pr2_base_grey"/></visual>
    <collision><origin xyz="0.03 0.006 0"/><geometry><box size="0.06 0.012 0.025"/></geometry></collision>
  </link>

  <joint name="r_gripper_r_finger_joint" type="prismatic">
    <parent link="r_gripper_palm_link"/><child link="r_gripper_r_finger_link"/>
    <origin xyz="0.06 0 0"/><axis xyz="0 -1 0"/>
    <limit lower="0.0" upper="0.055" effort="40" velocity="0.2"/>
  </joint>
  <link name="r_gripper_r_finger_link">
    <inertial><origin xyz="0.03 -0.006 0"/><mass value="0.05"/>
      <inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial>
    <visual><origin xyz="0.03 -0.006 0"/><geometry><box size="0.06 0.012 0.025"/></geometry><material name="pr2_base_grey"/></visual>
    <collision><origin xyz="0.03 -0.006 0"/><geometry><box size="0.06 0.012 0.025"/></geometry></collision>
  </link>

  <joint name="r_gripper_tool_joint" type="fixed">
    <parent link="r_gripper_palm_link"/><child link="r_gripper_tool_frame"/><origin xyz="0.10 0 0"/>
  </joint>
  <link name="r_gripper_tool_frame">
    <inertial><mass value="0.001"/><inertia ixx="1e-7" ixy="0" ixz="0" iyy="1e-7" iyz="0" izz="1e-7"/></inertial>
  </link>
</robot>
