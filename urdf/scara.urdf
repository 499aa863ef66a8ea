<?xml version="1.0"?>
<robot name="scara">
  <link name="base"><inertial><mass value="8"/><origin xyz="0 0 0.1"/><inertia ixx="0.05" iyy="0.05" izz="0.04" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="arm1"><inertial><mass value="3.5"/><origin xyz="0.125 0 0"/><inertia ixx="0.004" iyy="0.02" izz="0.02" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="arm2"><inertial><mass value="2.0"/><origin xyz="0.1 0 0"/><inertia ixx="0.002" iyy="0.008" izz="0.008" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="quill"><inertial><mass value="0.6"/><origin xyz="0 0 -0.1"/><inertia ixx="0.002" iyy="0.002" izz="0.0001" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="tool"><inertial><mass value="0.3"/><origin xyz="0 0 -0.02"/><inertia ixx="0.0002" iyy="0.0002" izz="0.0001" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="arm1"/><origin xyz="0 0 0.4"/><axis xyz="0 0 1"/><limit lower="-2.6" upper="2.6" effort="60" velocity="4"/><dynamics damping="0.5"/></joint>
  <joint name="j2" type="revolute"><parent link="arm1"/><child link="arm2"/><origin xyz="0.25 0 0"/><axis xyz="0 0 1"/><limit lower="-2.5" upper="2.5" effort="30" velocity="6"/><dynamics damping="0.2"/></joint>
  <joint name="j3" type="prismatic"><parent link="arm2"/><child link="quill"/><origin xyz="0.2 0 0"/><axis xyz="0 0 1"/><limit lower="-0.15" upper="0.0" effort="200" velocity="1"/><dynamics damping="5"/></joint>
  <joint name="j4" type="revolute"><parent link="quill"/><child link="tool"/><origin xyz="0 0 -0.2"/><axis xyz="0 0 1"/><limit lower="-6.2" upper="6.2" effort="5" velocity="20"/><dynamics damping="0.05"/></joint>
</robot>
