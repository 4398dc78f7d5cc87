<?xml version="1.0"?>
<!-- positive definite but Ixx + Iyy < Izz: no rigid body has it -->
<robot name="triangle">
  <link name="base"/>
  <link name="flat_link"><inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.03"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="flat_link"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
</robot>
