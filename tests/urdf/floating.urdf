<?xml version="1.0"?>
<!-- a floating base: not a fixed-base arm -->
<robot name="floating">
  <link name="world"/>
  <link name="trunk"><inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <link name="arm"><inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="free" type="floating"><parent link="world"/><child link="trunk"/></joint>
  <joint name="j1" type="revolute"><parent link="trunk"/><child link="arm"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
</robot>
