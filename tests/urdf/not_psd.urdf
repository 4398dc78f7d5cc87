<?xml version="1.0"?>
<!-- principal moments 0.01, -0.005, 0.01: not positive semidefinite -->
<robot name="not_psd">
  <link name="base"/>
  <link name="odd_link"><inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="-0.005" iyz="0" izz="0.01"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="odd_link"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
</robot>
