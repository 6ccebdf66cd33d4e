# UR5e with the RG6 gripper on its tool flange.
#
# World frame W = the scene frame of thesis Table B.5 (z up, z = 0 on the
# bench top). The arm's base stands at W's origin. Its ROS-style base_link
# (x axis towards the arm's reach at shoulder_pan = 0) points along W's -y;
# our base_link is UR's DH frame 0, which is ROS base_link turned by pi
# about z, hence the +90 deg yaw below. The placement is inferred from
# Table B.5: its voxel bounds (x 0.65..0.85, y -0.35..0.35 m, robot frame)
# fall inside its workspace box (centre [0, -0.58, 0.213], half-extents
# 0.4, 0.4, 0.2) only with this placement, and the wall then stands 0.35 m
# in front of the arm as in Fig. 3.3a. Scenarios may weld the base
# elsewhere with their own copy of this file.
directives:
- add_model:
    name: ur5e
    file: package://lfdia_drake_models/ur5e/ur5e.urdf
    default_joint_positions:
      shoulder_pan_joint: [0.0]
      shoulder_lift_joint: [-1.5707963267948966]
      elbow_joint: [1.5707963267948966]
      wrist_1_joint: [-1.5707963267948966]
      wrist_2_joint: [-1.5707963267948966]
      wrist_3_joint: [0.0]
- add_weld:
    parent: world
    child: ur5e::base_link
    X_PC:
      rotation: !Rpy { deg: [0.0, 0.0, 90.0] }
- add_model:
    name: rg6
    file: package://lfdia_drake_models/rg6/rg6.urdf
    default_joint_positions:
      rg6_left_finger_joint: [0.04]
      rg6_right_finger_joint: [0.04]
- add_weld:
    parent: ur5e::tool0
    child: rg6::rg6_base_link
# The RG6's quick changer stays 0.0396 m from the wrist-2 module and about
# 0.05 m from the wrist-1 module in every pose: filter those pairs so that
# clearance constraints above 4 cm remain feasible.
- add_collision_filter_group:
    name: tool_mount
    members: [ur5e::wrist_1_link, ur5e::wrist_2_link, rg6::rg6_base_link]
    ignored_collision_filter_groups: [tool_mount]
