<?xml version="1.0"?>
<!--
  OnRobot RG6 two-finger gripper, simplified for lfdia-drake.

  Frame rg6_base_link is the mounting face on the UR tool flange (welded to
  ur5e::tool0, z along the tool axis). The real RG6 moves its fingertips on
  parallel-linkage arcs; here each finger is a prismatic joint along the
  flange x axis, so the commanded quantity is the opening w = q_left +
  q_right in [0, 0.16] m (the RG6 stroke), each finger at w / 2. Fingers
  open along x, as Table B.5's gripper superquadric (a = 0.106 m along x,
  b = 0.021 m) implies.

  Sizes (m, along the tool axis z from the flange): quick changer 0..0.025,
  housing 0.025..0.16 (0.10 x 0.07 cross-section), fingers 0.16..0.25.
  Mass 1.25 kg (datasheet). Frames:
    tcp        between the finger pads, 0.23 m from the flange;
  The grasped workpiece of thesis Section 6.2 (~0.27 m from the flange) is a
  scenario parameter (Scenario.workpiece_offset), not part of this file.
  Finger force limit 60 N each (RG6 grip force up to 120 N); PD gains feed
  Drake's PD-controlled actuators.
-->
<robot name="rg6">
  <material name="rg_grey"><color rgba="0.55 0.56 0.58 1.0"/></material>
  <material name="rg_black"><color rgba="0.12 0.12 0.13 1.0"/></material>

  <link name="rg6_base_link">
    <inertial>
      <origin xyz="0 0 0.08"/>
      <mass value="1.1"/>
      <inertia ixx="0.0025" ixy="0" ixz="0" iyy="0.0022" iyz="0" izz="0.0014"/>
    </inertial>
    <visual name="rg6_changer_visual">
      <origin xyz="0 0 0.0125"/>
      <geometry><cylinder radius="0.04" length="0.025"/></geometry>
      <material name="rg_black"/>
    </visual>
    <collision name="rg6_changer_collision">
      <origin xyz="0 0 0.0125"/>
      <geometry><cylinder radius="0.04" length="0.025"/></geometry>
    </collision>
    <visual name="rg6_housing_visual">
      <origin xyz="0 0 0.0925"/>
      <geometry><box size="0.10 0.07 0.135"/></geometry>
      <material name="rg_grey"/>
    </visual>
    <collision name="rg6_housing_collision">
      <origin xyz="0 0 0.0925"/>
      <geometry><box size="0.10 0.07 0.135"/></geometry>
    </collision>
  </link>

  <!-- Finger frames sit on the inner pad face; the pad extends outwards. -->
  <link name="rg6_left_finger">
    <inertial>
      <origin xyz="0.0075 0 0.045"/>
      <mass value="0.075"/>
      <inertia ixx="5.6e-5" ixy="0" ixz="0" iyy="5.2e-5" iyz="0" izz="7.0e-6"/>
    </inertial>
    <visual name="rg6_left_finger_visual">
      <origin xyz="0.0075 0 0.045"/>
      <geometry><box size="0.015 0.03 0.09"/></geometry>
      <material name="rg_black"/>
    </visual>
    <collision name="rg6_left_finger_collision">
      <origin xyz="0.0075 0 0.045"/>
      <geometry><box size="0.015 0.03 0.09"/></geometry>
    </collision>
  </link>
  <link name="rg6_right_finger">
    <inertial>
      <origin xyz="0.0075 0 0.045"/>
      <mass value="0.075"/>
      <inertia ixx="5.6e-5" ixy="0" ixz="0" iyy="5.2e-5" iyz="0" izz="7.0e-6"/>
    </inertial>
    <visual name="rg6_right_finger_visual">
      <origin xyz="0.0075 0 0.045"/>
      <geometry><box size="0.015 0.03 0.09"/></geometry>
      <material name="rg_black"/>
    </visual>
    <collision name="rg6_right_finger_collision">
      <origin xyz="0.0075 0 0.045"/>
      <geometry><box size="0.015 0.03 0.09"/></geometry>
    </collision>
  </link>

  <joint name="rg6_left_finger_joint" type="prismatic">
    <parent link="rg6_base_link"/>
    <child link="rg6_left_finger"/>
    <origin xyz="0 0 0.16" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0.0" upper="0.08" effort="60" velocity="0.2"/>
    <dynamics damping="0.0"/>
  </joint>
  <!-- turned by pi about z: its +x points along the flange's -x -->
  <joint name="rg6_right_finger_joint" type="prismatic">
    <parent link="rg6_base_link"/>
    <child link="rg6_right_finger"/>
    <origin xyz="0 0 0.16" rpy="0 0 3.141592653589793"/>
    <axis xyz="1 0 0"/>
    <limit lower="0.0" upper="0.08" effort="60" velocity="0.2"/>
    <dynamics damping="0.0"/>
  </joint>

  <frame name="tcp" link="rg6_base_link" xyz="0 0 0.23" rpy="0 0 0"/>

  <transmission name="rg6_left_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="rg6_left_finger_joint"><hardwareInterface>PositionJointInterface</hardwareInterface></joint>
    <actuator name="rg6_left_motor">
      <drake:controller_gains p="2000.0" d="40.0"/>
    </actuator>
  </transmission>
  <transmission name="rg6_right_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="rg6_right_finger_joint"><hardwareInterface>PositionJointInterface</hardwareInterface></joint>
    <actuator name="rg6_right_motor">
      <drake:controller_gains p="2000.0" d="40.0"/>
    </actuator>
  </transmission>

  <!-- The fingers slide on the housing; they never collide with it or
       with each other in a way that matters for planning. -->
  <drake:collision_filter_group name="gripper">
    <drake:member link="rg6_base_link"/>
    <drake:member link="rg6_left_finger"/>
    <drake:member link="rg6_right_finger"/>
    <drake:ignored_collision_filter_group name="gripper"/>
  </drake:collision_filter_group>
</robot>
