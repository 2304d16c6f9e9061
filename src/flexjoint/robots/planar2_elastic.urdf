<?xml version="1.0"?>
<!-- Rigid part of flexjoint's planar two-link elastic arm (planar2_elastic.toml adds the
     rotors, the joint stiffnesses and the payload). Two uniform aluminium-like links in
     the vertical x-y plane, joint axes along z; illustrative numbers, SI units.
     link1: 0.5 m, 3 kg, com at 0.25 m; link2: 0.4 m, 2 kg, com at 0.2 m; a tool flange
     (0.2 kg) fixed to the tip of link2 by a fixed joint, merged into link2 when read. -->
<robot name="planar2_elastic">
  <link name="base"/>
  <link name="link1">
    <inertial>
      <origin xyz="0.25 0 0" rpy="0 0 0"/>
      <mass value="3.0"/>
      <inertia ixx="0.0015" ixy="0" ixz="0" iyy="0.0633" iyz="0" izz="0.0633"/>
    </inertial>
  </link>
  <link name="link2">
    <inertial>
      <origin xyz="0.2 0 0" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.0008" ixy="0" ixz="0" iyy="0.0271" iyz="0" izz="0.0271"/>
    </inertial>
  </link>
  <link name="flange">
    <inertial>
      <origin xyz="0.01 0 0" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.00006" iyz="0" izz="0.00006"/>
    </inertial>
  </link>
  <joint name="shoulder" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.1" upper="3.1" effort="100" velocity="3"/>
    <dynamics damping="0.05"/>
  </joint>
  <joint name="elbow" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.1" upper="3.1" effort="60" velocity="3"/>
    <dynamics damping="0.05"/>
  </joint>
  <joint name="tool" type="fixed">
    <parent link="link2"/>
    <child link="flange"/>
    <origin xyz="0.4 0 0" rpy="0 0 0"/>
  </joint>
</robot>
