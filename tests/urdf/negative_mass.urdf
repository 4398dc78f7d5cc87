<?xml version="1.0"?>
<!-- mass -2 kg -->
<robot name="negative_mass">
  <link name="base"/>
  <link name="heavy_link"><inertial><mass value="-2"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="heavy_link"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
</robot>
