<?xml version="1.0"?>
<package format="2">
  <name>lfdia_drake_models</name>
  <version>0.1.0</version>
  <description>UR5e, RG6 gripper and workcell models for lfdia-drake.</description>
  <maintainer email="dev@lfdia-drake.invalid">lfdia-drake developers</maintainer>
  <license>MIT</license>
</package>
