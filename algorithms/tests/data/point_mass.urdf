<?xml version="1.0"?>
<!-- A point mass (2 kg) on two prismatic joints, x then z, with force limits of 30 N, under
     gravity and with no contact: the system of the reachability tests, whose discrete-time
     reachable set is known exactly (algorithms/tests/reachability_point_mass.rs). The slider
     between the joints is massless, so M = diag(2, 2) and b = [0, 2 g]. The position and
     velocity limits are far outside what 0.2 s can reach. -->
<robot name="point_mass">
  <link name="base"/>
  <link name="slider"/>
  <link name="mass">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="1e-3" ixy="0" ixz="0" iyy="1e-3" iyz="0" izz="1e-3"/>
    </inertial>
  </link>
  <joint name="x" type="prismatic">
    <parent link="base"/>
    <child link="slider"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-10" upper="10" effort="30" velocity="100"/>
  </joint>
  <joint name="z" type="prismatic">
    <parent link="slider"/>
    <child link="mass"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-10" upper="10" effort="30" velocity="100"/>
  </joint>
</robot>
