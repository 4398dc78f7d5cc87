<?xml version="1.0"?>
<!-- A horizontal 1-DOF arm for the bang-bang closed form: the joint turns about the
     vertical z axis, so gravity (-z) exerts no torque. The link is a 1 kg point-like body
     at 0.5 m with izz = 0.01 kg m^2, so J_arm = 0.01 + 1 * 0.5^2 = 0.26 kg m^2; the payload
     frame `tool` is at L = 1 m. Effort 10 N m; the speed limit is far from binding. -->
<robot name="horizontal1dof">
  <link name="base"/>
  <joint name="turn" type="revolute">
    <parent link="base"/>
    <child link="arm"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.2" upper="3.2" effort="10" velocity="100"/>
  </joint>
  <link name="arm">
    <inertial>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <mass value="1"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
  </link>
  <joint name="tool_joint" type="fixed">
    <parent link="arm"/>
    <child link="tool"/>
    <origin xyz="1 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tool"/>
</robot>
