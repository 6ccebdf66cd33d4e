<?xml version="1.0"?>
<!--
  UR5e arm for lfdia-drake, written from the published DH table
  (Universal Robots, "DH parameters for calculations of kinematics and
  dynamics"):

      joint   d [m]    a [m]    alpha [rad]
        1     0.1625   0         pi/2
        2     0       -0.425     0
        3     0       -0.3922    0
        4     0.1333   0         pi/2
        5     0.0997   0        -pi/2
        6     0.0996   0         0

  Frame convention: the frame of link i (URDF) is DH frame i-1 rotated by
  theta_i about its z axis, so every joint i rotates about the z axis of
  its parent's joint origin, and joint i+1's origin is the fixed transform
  Tz(d_i) Tx(a_i) Rx(alpha_i). The frame `tool0` (tool flange) is DH frame 6;
  `base_link` is DH frame 0 (the UR controller's base frame, z up, not the
  ROS `base_link` which is turned by pi about z). Hence plant FK of tool0
  equals the DH FK exactly (tested in tests/test_kinematics.py).

  Limits (UR5e datasheet): positions +-2 pi, elbow +-pi (self-collision
  limit); speed 180 deg/s on every joint; rated torque 150 N m (size-3
  joints: base, shoulder, elbow) and 28 N m (size-1 joints: wrists).
  Masses and centres of mass are UR's published dynamic parameters
  (converted from DH frame i into the link frames used here); inertias are
  solid-cylinder estimates. Rotor inertias are estimates; the gear ratio is
  the 101:1 of the harmonic drives. Controller gains feed Drake's
  PD-controlled joint actuators (position control in diagrams/station.py).

  Collision geometry: cylinders for the joint modules, capsules for the two
  tubes, sized like the real links (base d = 149 mm, shoulder/elbow modules
  d ~ 120/100 mm, wrist modules d ~ 90 mm, flange d = 63 mm). The lateral
  offsets of the tubes follow the real arm: upper arm 0.138 m, forearm
  0.007 m from the DH plane along the joint axes.
-->
<robot name="ur5e">
  <material name="ur_grey"><color rgba="0.75 0.77 0.80 1.0"/></material>
  <material name="ur_blue"><color rgba="0.38 0.60 0.80 1.0"/></material>
  <material name="ur_dark"><color rgba="0.20 0.20 0.22 1.0"/></material>

  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.045"/>
      <mass value="4.0"/>
      <inertia ixx="0.0083" ixy="0" ixz="0" iyy="0.0083" iyz="0" izz="0.0113"/>
    </inertial>
    <visual name="base_link_visual">
      <origin xyz="0 0 0.045"/>
      <geometry><cylinder radius="0.0745" length="0.09"/></geometry>
      <material name="ur_grey"/>
    </visual>
    <collision name="base_link_collision">
      <origin xyz="0 0 0.045"/>
      <geometry><cylinder radius="0.0745" length="0.09"/></geometry>
    </collision>
  </link>

  <link name="shoulder_link">
    <inertial>
      <origin xyz="0 -0.00193 0.13689"/>
      <mass value="3.761"/>
      <inertia ixx="0.0087" ixy="0" ixz="0" iyy="0.0087" iyz="0" izz="0.0068"/>
    </inertial>
    <!-- joint-1 module (vertical) -->
    <visual name="shoulder_j1_visual">
      <origin xyz="0 0 0.15625"/>
      <geometry><cylinder radius="0.06" length="0.1325"/></geometry>
      <material name="ur_blue"/>
    </visual>
    <collision name="shoulder_j1_collision">
      <origin xyz="0 0 0.15625"/>
      <geometry><cylinder radius="0.06" length="0.1325"/></geometry>
    </collision>
    <!-- joint-2 module: axis along -y of this frame, through z = d1 -->
    <visual name="shoulder_j2_visual">
      <origin xyz="0 -0.065 0.1625" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.06" length="0.13"/></geometry>
      <material name="ur_grey"/>
    </visual>
    <collision name="shoulder_j2_collision">
      <origin xyz="0 -0.065 0.1625" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.06" length="0.13"/></geometry>
    </collision>
  </link>

  <link name="upper_arm_link">
    <inertial>
      <origin xyz="-0.2125 0 0.11336"/>
      <mass value="8.058"/>
      <inertia ixx="0.0101" ixy="0" ixz="0" iyy="0.1264" iyz="0" izz="0.1264"/>
    </inertial>
    <!-- tube, 0.138 m out of the DH plane along the joint axis (z) -->
    <visual name="upper_arm_tube_visual">
      <origin xyz="-0.2125 0 0.138" rpy="0 1.5707963267948966 0"/>
      <geometry><capsule radius="0.045" length="0.285"/></geometry>
      <material name="ur_grey"/>
    </visual>
    <collision name="upper_arm_tube_collision">
      <origin xyz="-0.2125 0 0.138" rpy="0 1.5707963267948966 0"/>
      <geometry><capsule radius="0.045" length="0.285"/></geometry>
    </collision>
    <!-- joint-3 (elbow) module -->
    <visual name="upper_arm_j3_visual">
      <origin xyz="-0.425 0 0.095"/>
      <geometry><cylinder radius="0.05" length="0.15"/></geometry>
      <material name="ur_blue"/>
    </visual>
    <collision name="upper_arm_j3_collision">
      <origin xyz="-0.425 0 0.095"/>
      <geometry><cylinder radius="0.05" length="0.15"/></geometry>
    </collision>
  </link>

  <link name="forearm_link">
    <inertial>
      <origin xyz="-0.2422 0 0.0265"/>
      <mass value="2.846"/>
      <inertia ixx="0.0023" ixy="0" ixz="0" iyy="0.0376" iyz="0" izz="0.0376"/>
    </inertial>
    <visual name="forearm_tube_visual">
      <origin xyz="-0.19 0 0.007" rpy="0 1.5707963267948966 0"/>
      <geometry><capsule radius="0.038" length="0.27"/></geometry>
      <material name="ur_grey"/>
    </visual>
    <collision name="forearm_tube_collision">
      <origin xyz="-0.19 0 0.007" rpy="0 1.5707963267948966 0"/>
      <geometry><capsule radius="0.038" length="0.27"/></geometry>
    </collision>
    <!-- joint-4 (wrist 1) module -->
    <visual name="forearm_j4_visual">
      <origin xyz="-0.3922 0 0.025"/>
      <geometry><cylinder radius="0.045" length="0.11"/></geometry>
      <material name="ur_blue"/>
    </visual>
    <collision name="forearm_j4_collision">
      <origin xyz="-0.3922 0 0.025"/>
      <geometry><cylinder radius="0.045" length="0.11"/></geometry>
    </collision>
  </link>

  <link name="wrist_1_link">
    <inertial>
      <origin xyz="0 -0.01634 0.1315"/>
      <mass value="1.37"/>
      <inertia ixx="0.0022" ixy="0" ixz="0" iyy="0.0022" iyz="0" izz="0.0014"/>
    </inertial>
    <!-- stem from the joint-4 output to the joint-5 module -->
    <visual name="wrist_1_stem_visual">
      <origin xyz="0 0 0.0975"/>
      <geometry><cylinder radius="0.04" length="0.045"/></geometry>
      <material name="ur_grey"/>
    </visual>
    <collision name="wrist_1_stem_collision">
      <origin xyz="0 0 0.0975"/>
      <geometry><cylinder radius="0.04" length="0.045"/></geometry>
    </collision>
    <!-- joint-5 module: axis along -y of this frame, through z = d4 -->
    <visual name="wrist_1_j5_visual">
      <origin xyz="0 -0.0075 0.1333" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.045" length="0.105"/></geometry>
      <material name="ur_blue"/>
    </visual>
    <collision name="wrist_1_j5_collision">
      <origin xyz="0 -0.0075 0.1333" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.045" length="0.105"/></geometry>
    </collision>
  </link>

  <link name="wrist_2_link">
    <inertial>
      <origin xyz="0 0.01634 0.0979"/>
      <mass value="1.3"/>
      <inertia ixx="0.0021" ixy="0" ixz="0" iyy="0.0021" iyz="0" izz="0.0013"/>
    </inertial>
    <visual name="wrist_2_stem_visual">
      <origin xyz="0 0 0.0525"/>
      <geometry><cylinder radius="0.04" length="0.015"/></geometry>
      <material name="ur_grey"/>
    </visual>
    <collision name="wrist_2_stem_collision">
      <origin xyz="0 0 0.0525"/>
      <geometry><cylinder radius="0.04" length="0.015"/></geometry>
    </collision>
    <!-- joint-6 module: axis along +y of this frame, through z = d5 -->
    <visual name="wrist_2_j6_visual">
      <origin xyz="0 0.0075 0.0997" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.045" length="0.105"/></geometry>
      <material name="ur_blue"/>
    </visual>
    <collision name="wrist_2_j6_collision">
      <origin xyz="0 0.0075 0.0997" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.045" length="0.105"/></geometry>
    </collision>
  </link>

  <link name="wrist_3_link">
    <inertial>
      <origin xyz="0 0 0.09844"/>
      <mass value="0.365"/>
      <inertia ixx="0.0002" ixy="0" ixz="0" iyy="0.0002" iyz="0" izz="0.0002"/>
    </inertial>
    <!-- tool flange, d = 63 mm, ending at tool0 (z = d6) -->
    <visual name="wrist_3_flange_visual">
      <origin xyz="0 0 0.0811"/>
      <geometry><cylinder radius="0.0315" length="0.037"/></geometry>
      <material name="ur_dark"/>
    </visual>
    <collision name="wrist_3_flange_collision">
      <origin xyz="0 0 0.0811"/>
      <geometry><cylinder radius="0.0315" length="0.037"/></geometry>
    </collision>
  </link>

  <!-- DH frame 6: the tool flange. A frame, not a link, so the gripper
       welded to it is adjacent to wrist_3_link for collision filtering. -->
  <frame name="tool0" link="wrist_3_link" xyz="0 0 0.0996" rpy="0 0 0"/>

  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150" velocity="3.141592653589793"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/>
    <child link="upper_arm_link"/>
    <origin xyz="0 0 0.1625" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150" velocity="3.141592653589793"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <origin xyz="-0.425 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="150" velocity="3.141592653589793"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist_1_link"/>
    <origin xyz="-0.3922 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="3.141592653589793"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/>
    <child link="wrist_2_link"/>
    <origin xyz="0 0 0.1333" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="3.141592653589793"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/>
    <child link="wrist_3_link"/>
    <origin xyz="0 0 0.0997" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="3.141592653589793"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>

  <!-- One actuator per joint. gear_ratio 101 (harmonic drive); rotor
       inertias are estimates (reflected inertia = rotor * ratio^2). -->
  <transmission name="shoulder_pan_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="shoulder_pan_joint"><hardwareInterface>PositionJointInterface</hardwareInterface></joint>
    <actuator name="shoulder_pan_motor">
      <drake:rotor_inertia value="2.0e-5"/>
      <drake:gear_ratio value="101.0"/>
      <drake:controller_gains p="8000.0" d="400.0"/>
    </actuator>
  </transmission>
  <transmission name="shoulder_lift_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="shoulder_lift_joint"><hardwareInterface>PositionJointInterface</hardwareInterface></joint>
    <actuator name="shoulder_lift_motor">
      <drake:rotor_inertia value="2.0e-5"/>
      <drake:gear_ratio value="101.0"/>
      <drake:controller_gains p="8000.0" d="400.0"/>
    </actuator>
  </transmission>
  <transmission name="elbow_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="elbow_joint"><hardwareInterface>PositionJointInterface</hardwareInterface></joint>
    <actuator name="elbow_motor">
      <drake:rotor_inertia value="2.0e-5"/>
      <drake:gear_ratio value="101.0"/>
      <drake:controller_gains p="8000.0" d="400.0"/>
    </actuator>
  </transmission>
  <transmission name="wrist_1_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="wrist_1_joint"><hardwareInterface>PositionJointInterface</hardwareInterface></joint>
    <actuator name="wrist_1_motor">
      <drake:rotor_inertia value="5.0e-6"/>
      <drake:gear_ratio value="101.0"/>
      <drake:controller_gains p="1500.0" d="60.0"/>
    </actuator>
  </transmission>
  <transmission name="wrist_2_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="wrist_2_joint"><hardwareInterface>PositionJointInterface</hardwareInterface></joint>
    <actuator name="wrist_2_motor">
      <drake:rotor_inertia value="5.0e-6"/>
      <drake:gear_ratio value="101.0"/>
      <drake:controller_gains p="1500.0" d="60.0"/>
    </actuator>
  </transmission>
  <transmission name="wrist_3_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="wrist_3_joint"><hardwareInterface>PositionJointInterface</hardwareInterface></joint>
    <actuator name="wrist_3_motor">
      <drake:rotor_inertia value="5.0e-6"/>
      <drake:gear_ratio value="101.0"/>
      <drake:controller_gains p="1500.0" d="60.0"/>
    </actuator>
  </transmission>

  <!-- Bodies whose geometry touches or nearly touches in every pose. -->
  <drake:collision_filter_group name="shoulder">
    <drake:member link="base_link"/>
    <drake:member link="shoulder_link"/>
    <drake:member link="upper_arm_link"/>
    <drake:ignored_collision_filter_group name="shoulder"/>
  </drake:collision_filter_group>
  <!-- The joint-4 module (forearm) stays 10-14 mm from wrist 2 in every
       pose; forearm and wrist 3 are still checked against each other. -->
  <drake:collision_filter_group name="forearm_wrist_2">
    <drake:member link="forearm_link"/>
    <drake:member link="wrist_2_link"/>
    <drake:ignored_collision_filter_group name="forearm_wrist_2"/>
  </drake:collision_filter_group>
  <drake:collision_filter_group name="wrist">
    <drake:member link="wrist_1_link"/>
    <drake:member link="wrist_2_link"/>
    <drake:member link="wrist_3_link"/>
    <drake:ignored_collision_filter_group name="wrist"/>
  </drake:collision_filter_group>
</robot>
