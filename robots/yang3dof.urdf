<?xml version="1.0"?>
<!--
  The 3-DOF spatial arm of the seed paper:
    Yang Yuwei, Zhao Xinhua, Niu Xinhua, Xu Yichun, "Study of dynamic modeling and
    trajectory optimization of manipulators for maximum load", Tianjin University of
    Technology (received 2012-10-11); data as tabulated in shared/seed/README.md.

  Standard Denavit-Hartenberg, frame i at the distal end of link i:
    A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)
    joint  alpha   a (m)  d (m)   range (deg)
      1    -pi/2   0      -0.75   -180 .. 180
      2     0      0.5     0         0 .. 180
      3     0      0.35    0       -90 .. 90
  Each URDF link frame link_i is the DH frame i-1 turned by theta_i about z_{i-1}, so joint
  i turns about z of its parent frame with angle theta_i, exactly as in the DH table; the
  constant part Tz(d_i) Tx(a_i) Rx(alpha_i) is the origin of joint i+1 (and of the fixed
  joint to the frame `tool`, which is DH frame 3, where the point payload sits).
  Centres of mass and inertias are given in DH frame i in the table; here they are the
  same quantities expressed through the inertial origin (xyz = Tz(d_i) Tx(a_i) Rx(alpha_i)
  applied to the tabulated centre of mass, rpy = (alpha_i, 0, 0) so that the inertia axes
  are the frame-i axes).
  Gravity 9.81 m/s^2 along -z of base_link; d1 = -0.75 puts the shoulder below the base:
  the arm is ceiling-mounted.
  effort = stall torque (N m), velocity = no-load speed (rad/s) of the seed task's motors
  (loadcap's choice, the paper prints none: stall torque 500/1000/400 N m, no-load speed
  3/3/4 rad/s).
-->
<robot name="yang3dof">
  <link name="base_link"/>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="500" velocity="3"/>
  </joint>
  <link name="link1">
    <!-- c1 = (0, -0.65, 0) in frame 1; frame 1 = Tz(-0.75) Rx(-pi/2) in this link frame -->
    <inertial>
      <origin xyz="0 0 -0.1" rpy="-1.5707963267948966 0 0"/>
      <mass value="90"/>
      <inertia ixx="33.7" ixy="0" ixz="0" iyy="2.9" iyz="0" izz="33"/>
    </inertial>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 -0.75" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="3.141592653589793" effort="1000" velocity="3"/>
  </joint>
  <link name="link2">
    <!-- c2 = (-0.65, 0, 0) in frame 2; frame 2 = Tx(0.5) in this link frame -->
    <inertial>
      <origin xyz="-0.15 0 0" rpy="0 0 0"/>
      <mass value="120"/>
      <inertia ixx="1.9" ixy="0" ixz="0" iyy="13.5" iyz="0" izz="13"/>
    </inertial>
  </link>

  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.5707963267948966" upper="1.5707963267948966" effort="400" velocity="4"/>
  </joint>
  <link name="link3">
    <!-- c3 = (-0.3, 0, 0) in frame 3; frame 3 = Tx(0.35) in this link frame -->
    <inertial>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <mass value="15"/>
      <inertia ixx="0.16" ixy="0" ixz="0" iyy="0.33" iyz="0" izz="0.24"/>
    </inertial>
  </link>

  <joint name="tool_joint" type="fixed">
    <parent link="link3"/>
    <child link="tool"/>
    <origin xyz="0.35 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tool"/>
</robot>
