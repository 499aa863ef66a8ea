<?xml version="1.0"?>
<!-- A link of the paper's arm and the revolute joint that moves it (tests: xacro loading). -->
<robot xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:property name="pi" value="3.14159265"/>
  <xacro:macro name="arm_link" params="i parent y mass com ixx radius length">
    <joint name="joint${i}" type="revolute">
      <parent link="${parent}"/>
      <child link="link${i}"/>
      <origin xyz="0 ${y} 0" rpy="0 0 0"/>
      <axis xyz="1 0 0"/>
      <limit lower="${-pi}" upper="${pi}" effort="1000" velocity="20"/>
      <dynamics damping="0" friction="0"/>
    </joint>
    <link name="link${i}">
      <inertial>
        <origin xyz="0 ${com} 0" rpy="0 0 0"/>
        <mass value="${mass}"/>
        <inertia ixx="${ixx}" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="${ixx}"/>
      </inertial>
      <visual>
        <origin xyz="0 ${length / 2} 0" rpy="${pi / 2} 0 0"/>
        <geometry><cylinder radius="${radius}" length="${length}"/></geometry>
      </visual>
    </link>
  </xacro:macro>
</robot>
