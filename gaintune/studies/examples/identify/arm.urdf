<?xml version="1.0"?>
<!-- A planar two-link arm (shoulder, elbow) for the worked example: 2 kg and 1 kg links,
     0.5 m upper arm, a tool frame 0.4 m past the elbow. Dynamics only: no meshes. -->
<robot name="two_link">
  <link name="base"/>
  <link name="upper">
    <inertial>
      <origin xyz="0.25 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.01" iyy="0.02" izz="0.03" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>
  <link name="fore">
    <inertial>
      <origin xyz="0.2 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.005" iyy="0.006" izz="0.007" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>
  <link name="tool0"/>
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="upper"/><axis xyz="0 1 0"/>
    <limit effort="40.0" velocity="3.0"
           lower="-3.0" upper="3.0"/>
    <dynamics damping="0.5" friction="1.2"/>
  </joint>
  <joint name="elbow" type="revolute">
    <parent link="upper"/><child link="fore"/>
    <origin xyz="0.5 0 0"/><axis xyz="0 1 0"/>
    <limit effort="20.0" velocity="4.0"
           lower="-2.5" upper="2.5"/>
  </joint>
  <joint name="tool" type="fixed">
    <parent link="fore"/><child link="tool0"/><origin xyz="0.4 0 0"/>
  </joint>
</robot>
