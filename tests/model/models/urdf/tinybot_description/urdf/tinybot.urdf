<?xml version="1.0"?>
<!-- A small URDF robot as users have them, for chester_qp's tests: joints listed
     before the links and out of tree order, a continuous joint, a joint on a negative
     axis, links on fixed joints (tool0, foot), a link without inertial, package://
     meshes from its own package and from another one (found through package_dirs), a
     relative mesh path, and a COLLADA visual MuJoCo cannot read. -->
<robot name="tinybot">
  <joint name="finger" type="prismatic">
    <parent link="hand"/>
    <child link="finger_link"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="0.04" effort="1" velocity="1"/>
  </joint>
  <joint name="wrist" type="revolute">
    <parent link="forearm"/>
    <child link="hand"/>
    <origin xyz="0 0.02 0.2" rpy="0.1 0 0.2"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.5" upper="1.5" effort="1" velocity="1"/>
  </joint>
  <joint name="tool_fixed" type="fixed">
    <parent link="hand"/>
    <child link="tool0"/>
    <origin xyz="0 0 0.1" rpy="0 0 1.5707963"/>
  </joint>
  <joint name="leg" type="revolute">
    <parent link="base_link"/>
    <child link="thigh"/>
    <origin xyz="0 -0.05 -0.05" rpy="0 0.4 0"/>
    <axis xyz="-1 0 0"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/>
  </joint>
  <joint name="spin" type="continuous">
    <parent link="base_link"/>
    <child link="forearm"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
  </joint>
  <joint name="foot_fixed" type="fixed">
    <parent link="thigh"/>
    <child link="foot"/>
    <origin xyz="0 0 -0.15" rpy="0.3 0 0"/>
  </joint>
  <link name="base_link">
    <inertial>
      <mass value="1"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
    <visual>
      <geometry><mesh filename="package://tinybot_description/meshes/shell.dae"/></geometry>
    </visual>
    <collision>
      <geometry><box size="0.1 0.1 0.05"/></geometry>
    </collision>
  </link>
  <link name="forearm">
    <inertial>
      <origin xyz="0 0 0.1"/>
      <mass value="0.5"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.001"/>
    </inertial>
    <visual>
      <geometry><mesh filename="package://tinybot_description/meshes/link.stl"/></geometry>
    </visual>
    <collision>
      <geometry><mesh filename="package://tinybot_description/meshes/link.stl"/></geometry>
    </collision>
  </link>
  <link name="hand">
    <inertial>
      <mass value="0.2"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
    <visual>
      <geometry><mesh filename="package://gripper_parts/meshes/finger.stl"/></geometry>
    </visual>
  </link>
  <link name="finger_link">
    <visual>
      <geometry><box size="0.01 0.01 0.03"/></geometry>
    </visual>
  </link>
  <link name="tool0"/>
  <link name="thigh">
    <inertial>
      <mass value="0.3"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
    <visual>
      <geometry><cylinder radius="0.01" length="0.15"/></geometry>
    </visual>
    <collision>
      <geometry><mesh filename="../meshes/link.stl"/></geometry>
    </collision>
  </link>
  <link name="foot">
    <collision>
      <geometry><sphere radius="0.015"/></geometry>
    </collision>
  </link>
</robot>
