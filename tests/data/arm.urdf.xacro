<?xml version="1.0"?>
<!-- The paper's three-link arm (urdf/three_link_arm.urdf) written with a xacro macro kept in
     the package "fjrobots_test_arm" (the tests give its folder, tests/data, as a package dir). -->
<robot name="three_link_arm" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:include filename="$(find fjrobots_test_arm)/arm_macros.xacro"/>
  <link name="base_link"/>
  <xacro:arm_link i="1" parent="base_link" y="0" mass="1.0" com="0.25" ixx="43.33e-3"
                  radius="0.02" length="0.5"/>
  <xacro:arm_link i="2" parent="link1" y="0.5" mass="0.7" com="0.2" ixx="25.08e-3"
                  radius="0.018" length="0.4"/>
  <xacro:arm_link i="3" parent="link2" y="0.4" mass="1.4" com="0.15" ixx="32.67e-3"
                  radius="0.016" length="0.3"/>
  <joint name="tool_joint" type="fixed">
    <parent link="link3"/>
    <child link="tool"/>
    <origin xyz="0 0.3 0" rpy="0 0 0"/>
  </joint>
  <link name="tool"/>
</robot>
