<?xml version="1.0"?>
<!-- A 3-joint arm whose tip is written as example-robot-data writes the Talos arm, Baxter
     and SO-101 tips: the last moving link "wrist" is a point mass (a mass, a zero inertia
     tensor, like Talos's wrist_left_ft_link), the payload frame's link "tool" a 1e-9 kg
     point (like SO-101's gripper_frame_link), and "flange" has no <inertial> at all. -->
<robot name="massless_tip">
  <link name="base"/>
  <link name="upper"><inertial><origin xyz="0.2 0 0"/><mass value="2"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.03"/></inertial></link>
  <link name="fore"><inertial><origin xyz="0.15 0 0"/><mass value="1"/><inertia ixx="0.005" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <link name="wrist"><inertial><origin xyz="0.05 0 0"/><mass value="0.2"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>
  <link name="flange"/>
  <link name="tool"><inertial><mass value="1e-9"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="upper"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="60" velocity="3"/></joint>
  <joint name="j2" type="revolute"><parent link="upper"/><child link="fore"/>
    <origin xyz="0.4 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" effort="40" velocity="3"/></joint>
  <joint name="j3" type="revolute"><parent link="fore"/><child link="wrist"/>
    <origin xyz="0.3 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" effort="20" velocity="4"/></joint>
  <joint name="flange_joint" type="fixed"><parent link="wrist"/><child link="flange"/>
    <origin xyz="0.08 0 0"/></joint>
  <joint name="tool_joint" type="fixed"><parent link="flange"/><child link="tool"/>
    <origin xyz="0.02 0 0"/></joint>
</robot>
