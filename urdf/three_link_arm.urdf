<?xml version="1.0"?>
<!--
  The three-link flexible-joint arm of Yoo, Park and Choi, "Output Feedback Dynamic Surface
  Control of Flexible-Joint Robots", Table 1 and Appendix II. Rigid-body part only: the motor
  inertia J, motor damping B and joint stiffness Km live in fjrobots, not here.
  See README.md beside this file for how every number was derived.
-->
<robot name="three_link_arm">
  <link name="base_link"/>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.14159265" upper="3.14159265" effort="1000" velocity="20"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0 0.25 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="43.33e-3" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="43.33e-3"/>
    </inertial>
    <visual>
      <origin xyz="0 0.25 0" rpy="1.5707963268 0 0"/>
      <geometry><cylinder radius="0.02" length="0.5"/></geometry>
      <material name="link1_blue"><color rgba="0.20 0.40 0.80 1"/></material>
    </visual>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0.5 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.14159265" upper="3.14159265" effort="1000" velocity="20"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0 0.2 0" rpy="0 0 0"/>
      <mass value="0.7"/>
      <inertia ixx="25.08e-3" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="25.08e-3"/>
    </inertial>
    <visual>
      <origin xyz="0 0.2 0" rpy="1.5707963268 0 0"/>
      <geometry><cylinder radius="0.018" length="0.4"/></geometry>
      <material name="link2_orange"><color rgba="0.90 0.50 0.15 1"/></material>
    </visual>
  </link>

  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0 0.4 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.14159265" upper="3.14159265" effort="1000" velocity="20"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="0 0.15 0" rpy="0 0 0"/>
      <mass value="1.4"/>
      <inertia ixx="32.67e-3" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="32.67e-3"/>
    </inertial>
    <visual>
      <origin xyz="0 0.15 0" rpy="1.5707963268 0 0"/>
      <geometry><cylinder radius="0.016" length="0.3"/></geometry>
      <material name="link3_green"><color rgba="0.20 0.70 0.30 1"/></material>
    </visual>
  </link>

  <joint name="tool_joint" type="fixed">
    <parent link="link3"/>
    <child link="tool"/>
    <origin xyz="0 0.3 0" rpy="0 0 0"/>
  </joint>
  <link name="tool"/>
</robot>
