<?xml version="1.0"?>
<robot name="if1">
  <material name="yellow"><color rgba="0.95 0.7 0.1 1"/></material>
  <material name="grey"><color rgba="0.3 0.3 0.3 1"/></material>
  <material name="orange"><color rgba="0.9 0.4 0.1 1"/></material>
  <link name="base_link">
    <inertial><origin xyz="-0.1 0.0 0.45" rpy="0 0 0"/><mass value="1060.0"/><inertia ixx="176.88750000000002" ixy="0" ixz="0" iyy="275.8208333333334" iyz="0" izz="353.3333333333333"/></inertial>
    <visual><origin xyz="0.0 0.0 0.5" rpy="0.0 0.0 0.0"/><geometry><box size="1.6 0.7 0.5"/></geometry><material name="yellow"/></visual>
    <collision><origin xyz="0.0 0.0 0.5" rpy="0.0 0.0 0.0"/><geometry><box size="1.6 0.7 0.5"/></geometry></collision>
    <visual><origin xyz="0.0 0.475 0.225" rpy="0.0 0.0 0.0"/><geometry><box size="1.35 0.25 0.45"/></geometry><material name="grey"/></visual>
    <collision><origin xyz="0.0 0.475 0.225" rpy="0.0 0.0 0.0"/><geometry><box size="1.35 0.25 0.45"/></geometry></collision>
    <visual><origin xyz="0.0 -0.475 0.225" rpy="0.0 0.0 0.0"/><geometry><box size="1.35 0.25 0.45"/></geometry><material name="grey"/></visual>
    <collision><origin xyz="0.0 -0.475 0.225" rpy="0.0 0.0 0.0"/><geometry><box size="1.35 0.25 0.45"/></geometry></collision>
  </link>
  <link name="arm_base_link">
    <inertial><origin xyz="0.0 0.0 0.2475" rpy="0 0 0"/><mass value="40.0"/><inertia ixx="3.559416666666667" ixy="0" ixz="0" iyy="3.559416666666667" iyz="0" izz="1.2906666666666666"/></inertial>
    <visual><origin xyz="0.0 0.0 0.2475" rpy="0.0 0.0 0.0"/><geometry><cylinder radius="0.22" length="0.495"/></geometry><material name="grey"/></visual>
    <collision><origin xyz="0.0 0.0 0.2475" rpy="0.0 0.0 0.0"/><geometry><cylinder radius="0.22" length="0.495"/></geometry></collision>
  </link>
  <link name="link_1">
    <inertial><origin xyz="0.0875 0.0 0.0" rpy="0 0 0"/><mass value="120.0"/><inertia ixx="2.592" ixy="0" ixz="0" iyy="4.158249999999999" iyz="0" izz="4.158249999999999"/></inertial>
    <visual><origin xyz="0.0875 0.0 0.0" rpy="0.0 1.5707963267948966 0.0"/><geometry><cylinder radius="0.18" length="0.175"/></geometry><material name="orange"/></visual>
    <collision><origin xyz="0.0875 0.0 0.0" rpy="0.0 1.5707963267948966 0.0"/><geometry><cylinder radius="0.18" length="0.175"/></geometry></collision>
  </link>
  <link name="link_2">
    <inertial><origin xyz="0.0 0.0 0.5475" rpy="0 0 0"/><mass value="90.0"/><inertia ixx="15.270187499999999" ixy="0" ixz="0" iyy="15.270187499999999" iyz="0" izz="1.3499999999999999"/></inertial>
    <visual><origin xyz="0.0 0.0 0.5475" rpy="0.0 0.0 0.0"/><geometry><cylinder radius="0.15" length="1.095"/></geometry><material name="orange"/></visual>
    <collision><origin xyz="0.0 0.0 0.5475" rpy="0.0 0.0 0.0"/><geometry><cylinder radius="0.15" length="1.095"/></geometry></collision>
  </link>
  <link name="link_3">
    <inertial><origin xyz="0.0 0.0 0.0875" rpy="0 0 0"/><mass value="60.0"/><inertia ixx="1.149125" ixy="0" ixz="0" iyy="1.149125" iyz="0" izz="0.576"/></inertial>
    <visual><origin xyz="0.0 0.0 0.0875" rpy="0.0 0.0 0.0"/><geometry><cylinder radius="0.12" length="0.175"/></geometry><material name="orange"/></visual>
    <collision><origin xyz="0.0 0.0 0.0875" rpy="0.0 0.0 0.0"/><geometry><cylinder radius="0.12" length="0.175"/></geometry></collision>
  </link>
  <link name="link_4">
    <inertial><origin xyz="0.635 0.0 0.0" rpy="0 0 0"/><mass value="80.0"/><inertia ixx="0.5333333333333334" ixy="0" ixz="0" iyy="14.672666666666666" iyz="0" izz="14.672666666666666"/></inertial>
    <visual><origin xyz="0.635 0.0 0.0" rpy="0.0 1.5707963267948966 0.0"/><geometry><cylinder radius="0.1" length="1.27"/></geometry><material name="orange"/></visual>
    <collision><origin xyz="0.635 0.0 0.0" rpy="0.0 1.5707963267948966 0.0"/><geometry><cylinder radius="0.1" length="1.27"/></geometry></collision>
  </link>
  <link name="link_5">
    <inertial><origin xyz="0.0675 0.0 0.0" rpy="0 0 0"/><mass value="40.0"/><inertia ixx="0.17066666666666666" ixy="0" ixz="0" iyy="0.37541666666666673" iyz="0" izz="0.37541666666666673"/></inertial>
    <visual><origin xyz="0.0675 0.0 0.0" rpy="0.0 1.5707963267948966 0.0"/><geometry><cylinder radius="0.08" length="0.135"/></geometry><material name="orange"/></visual>
    <collision><origin xyz="0.0675 0.0 0.0" rpy="0.0 1.5707963267948966 0.0"/><geometry><cylinder radius="0.08" length="0.135"/></geometry></collision>
  </link>
  <link name="link_6">
    <inertial><origin xyz="0.0 0.0 0.0" rpy="0 0 0"/><mass value="10.0"/><inertia ixx="0.023999999999999997" ixy="0" ixz="0" iyy="0.023999999999999997" iyz="0" izz="0.023999999999999997"/></inertial>
    <visual><origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0"/><geometry><sphere radius="0.06"/></geometry><material name="orange"/></visual>
    <collision><origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0"/><geometry><sphere radius="0.06"/></geometry></collision>
  </link>
  <link name="tool0">
    <inertial><origin xyz="0.0 0.0 0.0" rpy="0 0 0"/><mass value="0.01"/><inertia ixx="1e-05" ixy="0" ixz="0" iyy="1e-05" iyz="0" izz="1e-05"/></inertial>
    <visual><origin xyz="0.0 0.0 0.01" rpy="0.0 0.0 0.0"/><geometry><box size="0.02 0.02 0.02"/></geometry><material name="grey"/></visual>
    <collision><origin xyz="0.0 0.0 0.01" rpy="0.0 0.0 0.0"/><geometry><box size="0.02 0.02 0.02"/></geometry></collision>
  </link>
  <joint name="arm_mount" type="fixed"><parent link="base_link"/><child link="arm_base_link"/><origin xyz="0.25 0.0 0.75" rpy="0.0 0.0 0.0"/></joint>
  <joint name="joint_1" type="revolute"><parent link="arm_base_link"/><child link="link_1"/><origin xyz="0.0 0.0 0.495" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-3.141592653589793" upper="3.141592653589793" effort="10000" velocity="3.0543261909900767"/><dynamics damping="0.0" friction="0.0"/></joint>
  <joint name="joint_2" type="revolute"><parent link="link_1"/><child link="link_2"/><origin xyz="0.175 0.0 0.0" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-1.5707963267948966" upper="2.6179938779914944" effort="10000" velocity="3.0543261909900767"/><dynamics damping="0.0" friction="0.0"/></joint>
  <joint name="joint_3" type="revolute"><parent link="link_2"/><child link="link_3"/><origin xyz="0.0 0.0 1.095" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-3.141592653589793" upper="1.3089969389957472" effort="10000" velocity="3.0543261909900767"/><dynamics damping="0.0" friction="0.0"/></joint>
  <joint name="joint_4" type="revolute"><parent link="link_3"/><child link="link_4"/><origin xyz="0.0 0.0 0.175" rpy="0 0 0"/><axis xyz="1 0 0"/><limit lower="-6.981317007977318" upper="6.981317007977318" effort="10000" velocity="4.363323129985824"/><dynamics damping="0.0" friction="0.0"/></joint>
  <joint name="joint_5" type="revolute"><parent link="link_4"/><child link="link_5"/><origin xyz="1.27 0.0 0.0" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-2.181661564992912" upper="2.0943951023931953" effort="10000" velocity="4.363323129985824"/><dynamics damping="0.0" friction="0.0"/></joint>
  <joint name="joint_6" type="revolute"><parent link="link_5"/><child link="link_6"/><origin xyz="0.135 0.0 0.0" rpy="0 0 0"/><axis xyz="1 0 0"/><limit lower="-6.981317007977318" upper="6.981317007977318" effort="10000" velocity="6.283185307179586"/><dynamics damping="0.0" friction="0.0"/></joint>
  <joint name="joint_6-tool0" type="fixed"><parent link="link_6"/><child link="tool0"/><origin xyz="0 0 0" rpy="0.0 1.5707963267948966 0.0"/></joint>
</robot>
