<?xml version="1.0"?>
<!-- robocap HSR-like mobile manipulator (own model, dimensions loosely after the Toyota HSR).
     Frames: base_link origin on the floor under the base centre, x forward, z up.
     The omnidirectional base is driven through three virtual joints odom_x, odom_y, odom_t from a
     fixed world link; the nine actuated joints follow robocap_msgs_py.frame_layout.JOINT_NAMES.
     hand_r_finger_joint mirrors hand_motor_joint in code (it is not one of the nine). -->
<robot name="hsr_like">
  <material name="base_grey"><color rgba="0.25 0.25 0.28 1"/></material>
  <material name="body_white"><color rgba="0.92 0.92 0.92 1"/></material>
  <material name="dark"><color rgba="0.12 0.12 0.14 1"/></material>
  <material name="front_marker"><color rgba="0.9 0.5 0.1 1"/></material>
  <material name="arm_grey"><color rgba="0.55 0.55 0.6 1"/></material>
  <material name="finger_black"><color rgba="0.1 0.1 0.1 1"/></material>
  <link name="world">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-05" ixy="0" ixz="0" iyy="1e-05" iyz="0" izz="1e-05"/>
    </inertial>
  </link>
  <!-- Virtual omnidirectional base: x, y (world frame) and yaw. -->
  <joint name="odom_x" type="prismatic">
    <parent link="world"/>
    <child link="odom_x_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-10" upper="10" effort="5000" velocity="2"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="odom_x_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
  </link>
  <joint name="odom_y" type="prismatic">
    <parent link="odom_x_link"/>
    <child link="odom_y_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-10" upper="10" effort="5000" velocity="2"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="odom_y_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
  </link>
  <joint name="odom_t" type="continuous">
    <parent link="odom_y_link"/>
    <child link="base_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.17" rpy="0 0 0"/>
      <mass value="30"/>
      <inertia ixx="0.571688" ixy="0" ixz="0" iyy="0.571688" iyz="0" izz="0.693375"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.17" rpy="0 0 0"/>
      <geometry><cylinder radius="0.215" length="0.3"/></geometry>
      <material name="base_grey"/>
    </visual>
    <visual>
      <origin xyz="0.19 0 0.31" rpy="0 0 0"/>
      <geometry><box size="0.06 0.16 0.02"/></geometry>
      <material name="front_marker"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.17" rpy="0 0 0"/>
      <geometry><cylinder radius="0.215" length="0.3"/></geometry>
    </collision>
  </link>
  <joint name="torso_lift_joint" type="prismatic">
    <parent link="base_link"/>
    <child link="torso_lift_link"/>
    <origin xyz="-0.06 0 0.32" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="0.345" effort="500" velocity="0.1"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="torso_lift_link">
    <inertial>
      <origin xyz="0 0 0.275" rpy="0 0 0"/>
      <mass value="5"/>
      <inertia ixx="0.136708" ixy="0" ixz="0" iyy="0.132042" iyz="0" izz="0.0166667"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.275" rpy="0 0 0"/>
      <geometry><box size="0.12 0.16 0.55"/></geometry>
      <material name="body_white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.275" rpy="0 0 0"/>
      <geometry><box size="0.12 0.16 0.55"/></geometry>
    </collision>
  </link>
  <joint name="head_pan_joint" type="revolute">
    <parent link="torso_lift_link"/>
    <child link="head_pan_link"/>
    <origin xyz="0 0 0.57" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.84" upper="1.75" effort="20" velocity="1"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="head_pan_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.000266667" ixy="0" ixz="0" iyy="0.000266667" iyz="0" izz="0.0004"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.04"/></geometry>
      <material name="dark"/>
    </visual>
  </link>
  <joint name="head_tilt_joint" type="revolute">
    <parent link="head_pan_link"/>
    <child link="head_tilt_link"/>
    <origin xyz="0 0 0.04" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-1.57" upper="0.52" effort="20" velocity="1"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="head_tilt_link">
    <inertial>
      <origin xyz="0.02 0 0.06" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.009" ixy="0" ixz="0" iyy="0.00425" iyz="0" izz="0.00965"/>
    </inertial>
    <visual>
      <origin xyz="0.02 0 0.06" rpy="0 0 0"/>
      <geometry><box size="0.14 0.24 0.12"/></geometry>
      <material name="body_white"/>
    </visual>
    <visual>
      <origin xyz="0.092 0 0.065" rpy="0 0 0"/>
      <geometry><box size="0.01 0.18 0.05"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0.02 0 0.06" rpy="0 0 0"/>
      <geometry><box size="0.14 0.24 0.12"/></geometry>
    </collision>
  </link>
  <!-- Arm: lift 0..0.69 m (the torso follows at half in the code, as on the HSR), flex, roll, wrist. -->
  <joint name="arm_lift_joint" type="prismatic">
    <parent link="base_link"/>
    <child link="arm_lift_link"/>
    <origin xyz="0 0 0.4" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="0.69" effort="500" velocity="0.2"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="arm_lift_link">
    <inertial>
      <origin xyz="0.07 0 0" rpy="0 0 0"/>
      <mass value="1"/>
      <inertia ixx="0.00136667" ixy="0" ixz="0" iyy="0.00266667" iyz="0" izz="0.00296667"/>
    </inertial>
    <visual>
      <origin xyz="0.07 0 0" rpy="0 0 0"/>
      <geometry><box size="0.16 0.1 0.08"/></geometry>
      <material name="body_white"/>
    </visual>
    <collision>
      <origin xyz="0.07 0 0" rpy="0 0 0"/>
      <geometry><box size="0.16 0.1 0.08"/></geometry>
    </collision>
  </link>
  <joint name="arm_flex_joint" type="revolute">
    <parent link="arm_lift_link"/>
    <child link="arm_flex_link"/>
    <origin xyz="0.15 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.62" upper="0" effort="300" velocity="1.2"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="arm_flex_link">
    <inertial>
      <origin xyz="0 0 0.2" rpy="0 0 0"/>
      <mass value="1.2"/>
      <inertia ixx="0.01345" ixy="0" ixz="0" iyy="0.01345" iyz="0" izz="0.00098"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.2" rpy="0 0 0"/>
      <geometry><box size="0.07 0.07 0.36"/></geometry>
      <material name="arm_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.2" rpy="0 0 0"/>
      <geometry><box size="0.07 0.07 0.34"/></geometry>
    </collision>
  </link>
  <joint name="arm_roll_joint" type="revolute">
    <parent link="arm_flex_link"/>
    <child link="arm_roll_link"/>
    <origin xyz="0 0 0.4" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.09" upper="3.84" effort="100" velocity="1.5"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="arm_roll_link">
    <inertial>
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.000131875" ixy="0" ixz="0" iyy="0.000131875" iyz="0" izz="0.00018375"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.04"/></geometry>
      <material name="body_white"/>
    </visual>
  </link>
  <joint name="wrist_flex_joint" type="revolute">
    <parent link="arm_roll_link"/>
    <child link="wrist_flex_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-1.92" upper="1.22" effort="100" velocity="1.5"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="wrist_flex_link">
    <inertial>
      <origin xyz="0 0 0.015" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.000145" ixy="0" ixz="0" iyy="0.0001125" iyz="0" izz="0.0002125"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.015" rpy="0 0 0"/>
      <geometry><box size="0.06 0.07 0.03"/></geometry>
      <material name="dark"/>
    </visual>
  </link>
  <joint name="wrist_roll_joint" type="revolute">
    <parent link="wrist_flex_link"/>
    <child link="wrist_roll_link"/>
    <origin xyz="0 0 0.03" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.92" upper="3.67" effort="100" velocity="1.5"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="wrist_roll_link">
    <inertial>
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <mass value="0.4"/>
      <inertia ixx="0.000433333" ixy="0" ixz="0" iyy="0.000283333" iyz="0" izz="0.00039"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.031" rpy="0 0 0"/>
      <geometry><box size="0.06 0.09 0.062"/></geometry>
      <material name="body_white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <geometry><box size="0.06 0.09 0.066"/></geometry>
    </collision>
  </link>
  <!-- Hand (arm-tip) camera: in the palm between the finger pivots, looking out of the hand (+z), tilted
       0.45 rad towards the hand's -x (image up) so a held object fills the lower part of the image. -->
  <joint name="hand_camera_frame_joint" type="fixed">
    <parent link="wrist_roll_link"/>
    <child link="hand_camera_frame"/>
    <origin xyz="0 0 0.064" rpy="0 -0.45 0"/>
  </joint>
  <link name="hand_camera_frame">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-05" ixy="0" ixz="0" iyy="1e-05" iyz="0" izz="1e-05"/>
    </inertial>
  </link>
  <!-- Gripper: hand_motor_joint opens the left finger; hand_r_finger_joint mirrors it (driven by the code). -->
  <joint name="hand_motor_joint" type="revolute">
    <parent link="wrist_roll_link"/>
    <child link="hand_l_finger_link"/>
    <origin xyz="0 0.03 0.07" rpy="0 0 0"/>
    <axis xyz="-1 0 0"/>
    <limit lower="-0.3" upper="1.2" effort="20" velocity="2"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="hand_l_finger_link">
    <inertial>
      <origin xyz="0 0 0.055" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="5.10167e-05" ixy="0" ixz="0" iyy="5.41667e-05" iyz="0" izz="4.35e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.055" rpy="0 0 0"/>
      <geometry><box size="0.03 0.012 0.11"/></geometry>
      <material name="finger_black"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.055" rpy="0 0 0"/>
      <geometry><box size="0.03 0.012 0.11"/></geometry>
    </collision>
  </link>
  <joint name="hand_r_finger_joint" type="revolute">
    <parent link="wrist_roll_link"/>
    <child link="hand_r_finger_link"/>
    <origin xyz="0 -0.03 0.07" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.3" upper="1.2" effort="20" velocity="2"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="hand_r_finger_link">
    <inertial>
      <origin xyz="0 0 0.055" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="5.10167e-05" ixy="0" ixz="0" iyy="5.41667e-05" iyz="0" izz="4.35e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.055" rpy="0 0 0"/>
      <geometry><box size="0.03 0.012 0.11"/></geometry>
      <material name="finger_black"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.055" rpy="0 0 0"/>
      <geometry><box size="0.03 0.012 0.11"/></geometry>
    </collision>
  </link>
</robot>
