<?xml version="1.0"?>
<!-- loadcap test fixture: revolute, continuous and prismatic joints in one serial chain,
     off-diagonal inertias, rotated inertial frames and a fixed tool frame. -->
<robot name="rcp3">
  <link name="base_link"/>
  <joint name="shoulder" type="revolute">
    <parent link="base_link"/>
    <child link="upper"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2" upper="2.5" effort="40" velocity="2.5"/>
  </joint>
  <link name="upper">
    <inertial>
      <origin xyz="0.1 0.02 0.2" rpy="0.3 -0.2 0.1"/>
      <mass value="3"/>
      <inertia ixx="0.05" ixy="0.004" ixz="-0.002" iyy="0.04" iyz="0.003" izz="0.03"/>
    </inertial>
  </link>
  <joint name="wrist" type="continuous">
    <parent link="upper"/>
    <child link="fore"/>
    <origin xyz="0.2 0 0.4" rpy="0.5 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="20" velocity="3"/>
  </joint>
  <link name="fore">
    <inertial>
      <origin xyz="0.15 -0.01 0" rpy="0 0.4 0"/>
      <mass value="2"/>
      <inertia ixx="0.02" ixy="-0.001" ixz="0" iyy="0.03" iyz="0.001" izz="0.025"/>
    </inertial>
  </link>
  <joint name="slide" type="prismatic">
    <parent link="fore"/>
    <child link="carriage"/>
    <origin xyz="0.3 0 0" rpy="0 0 0.2"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.1" upper="0.3" effort="100" velocity="0.5"/>
  </joint>
  <link name="carriage">
    <inertial>
      <origin xyz="0.05 0 0.02" rpy="0 0 0"/>
      <mass value="1"/>
      <inertia ixx="0.004" ixy="0" ixz="0" iyy="0.006" iyz="0" izz="0.005"/>
    </inertial>
  </link>
  <joint name="tool_joint" type="fixed">
    <parent link="carriage"/>
    <child link="tool"/>
    <origin xyz="0.1 0.02 -0.03" rpy="0.1 0.2 0.3"/>
  </joint>
  <link name="tool"/>
</robot>
