<?xml version="1.0"?>
<!-- Chester: a SpotMicro quadruped on a snowboard, with the virtual world and base
     joints that carry it along its path. Geometry is made of primitives only. -->
<robot name="chester">
  <mujoco>
    <compiler discardvisual="false" fusestatic="false" balanceinertia="true"/>
  </mujoco>
  <material name="body"><color rgba="0.95 0.75 0.15 1"/></material>
  <material name="body_dark"><color rgba="0.25 0.25 0.28 1"/></material>
  <material name="limb"><color rgba="0.15 0.15 0.17 1"/></material>
  <material name="joint"><color rgba="0.6 0.6 0.65 1"/></material>
  <material name="toe"><color rgba="0.85 0.1 0.1 1"/></material>
  <material name="board"><color rgba="0.1 0.45 0.85 1"/></material>
  <material name="binding"><color rgba="0.9 0.9 0.95 1"/></material>
  <link name="world">
  </link>
  <joint name="world_horiz" type="prismatic">
    <parent link="world"/>
    <child link="world_horiz_d"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-10" upper="10" effort="10" velocity="0.5"/>
  </joint>
  <link name="world_horiz_d">
    <inertial><origin xyz="0 0 0"/><mass value="1e-6"/><inertia ixx="1e-9" ixy="0" ixz="0" iyy="1e-9" iyz="0" izz="1e-9"/></inertial>
  </link>
  <joint name="world_vert" type="prismatic">
    <parent link="world_horiz_d"/>
    <child link="world_vert_d"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-10" upper="10" effort="10" velocity="0.5"/>
  </joint>
  <link name="world_vert_d">
    <inertial><origin xyz="0 0 0"/><mass value="1e-6"/><inertia ixx="1e-9" ixy="0" ixz="0" iyy="1e-9" iyz="0" izz="1e-9"/></inertial>
  </link>
  <joint name="world_y" type="prismatic">
    <parent link="world_vert_d"/>
    <child link="world_y_d"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-10" upper="10" effort="10" velocity="0.5"/>
  </joint>
  <link name="world_y_d">
    <inertial><origin xyz="0 0 0"/><mass value="1e-6"/><inertia ixx="1e-9" ixy="0" ixz="0" iyy="1e-9" iyz="0" izz="1e-9"/></inertial>
  </link>
  <joint name="world_yaw" type="revolute">
    <parent link="world_y_d"/>
    <child link="world_yaw_d"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-4" upper="4" effort="10" velocity="0.5"/>
  </joint>
  <link name="world_yaw_d">
    <inertial><origin xyz="0 0 0"/><mass value="1e-6"/><inertia ixx="1e-9" ixy="0" ixz="0" iyy="1e-9" iyz="0" izz="1e-9"/></inertial>
  </link>
  <joint name="base_vert" type="prismatic">
    <parent link="world_yaw_d"/>
    <child link="base_roll_d"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.5" upper="0.5" effort="10" velocity="0.5"/>
  </joint>
  <link name="base_roll_d">
    <inertial><origin xyz="0 0 0"/><mass value="1e-6"/><inertia ixx="1e-9" ixy="0" ixz="0" iyy="1e-9" iyz="0" izz="1e-9"/></inertial>
  </link>
  <joint name="base_roll" type="revolute">
    <parent link="base_roll_d"/>
    <child link="base_pitch_d"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.6" upper="1.6" effort="10" velocity="0.5"/>
  </joint>
  <link name="base_pitch_d">
    <inertial><origin xyz="0 0 0"/><mass value="1e-6"/><inertia ixx="1e-9" ixy="0" ixz="0" iyy="1e-9" iyz="0" izz="1e-9"/></inertial>
  </link>
  <joint name="base_pitch" type="revolute">
    <parent link="base_pitch_d"/>
    <child link="base_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1.6" upper="1.6" effort="10" velocity="0.5"/>
  </joint>
  <link name="base_link">
    <inertial><origin xyz="0 0 0"/><mass value="2.8"/><inertia ixx="0.00396667" ixy="0" ixz="0" iyy="0.00571667" iyz="0" izz="0.00739667"/></inertial>
    <collision><origin xyz="0 0 0"/><geometry><box size="0.14 0.11 0.07"/></geometry></collision>
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="0.14 0.11 0.07"/></geometry><material name="body"/></visual>
  </link>
  <joint name="base_rear_fix" type="fixed">
    <parent link="base_link"/>
    <child link="base_rear_link"/>
    <origin xyz="-0.135 0 0" rpy="0 0 0"/>
  </joint>
  <link name="base_rear_link">
    <inertial><origin xyz="0 0 0"/><mass value="0.2"/><inertia ixx="0.000283333" ixy="0" ixz="0" iyy="0.000108333" iyz="0" izz="0.000228333"/></inertial>
    <collision><origin xyz="0 0 0"/><geometry><box size="0.04 0.11 0.07"/></geometry></collision>
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="0.04 0.11 0.07"/></geometry><material name="body_dark"/></visual>
  </link>
  <joint name="base_front_fix" type="fixed">
    <parent link="base_link"/>
    <child link="base_front_link"/>
    <origin xyz="0.135 0 0" rpy="0 0 0"/>
  </joint>
  <link name="base_front_link">
    <inertial><origin xyz="0 0 0"/><mass value="0.2"/><inertia ixx="0.000283333" ixy="0" ixz="0" iyy="0.000137733" iyz="0" izz="0.000257733"/></inertial>
    <collision><origin xyz="0 0 0"/><geometry><box size="0.058 0.11 0.07"/></geometry></collision>
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="0.058 0.11 0.07"/></geometry><material name="body_dark"/></visual>
  </link>
  <joint name="front_left_shoulder" type="revolute">
    <parent link="base_link"/>
    <child link="front_left_shoulder_link"/>
    <origin xyz="0.093 0.0395 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.548" upper="0.548" effort="10" velocity="0.7"/>
  </joint>
  <link name="front_left_shoulder_link">
    <inertial><origin xyz="0 0 0"/><mass value="0.1"/><inertia ixx="5.28667e-05" ixy="0" ixz="0" iyy="5.69667e-05" iyz="0" izz="2.81667e-05"/></inertial>
    <collision><origin xyz="0 0 0"/><geometry><box size="0.044 0.038 0.07"/></geometry></collision>
    <visual><origin xyz="0 0 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.022" length="0.038"/></geometry><material name="joint"/></visual>
  </link>
  <joint name="front_left_leg" type="revolute">
    <parent link="front_left_shoulder_link"/>
    <child link="front_left_leg_link"/>
    <origin xyz="0 0.055 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.666" upper="1.548" effort="10" velocity="0.5"/>
  </joint>
  <link name="front_left_leg_link">
    <inertial><origin xyz="0 0 -0.050"/><mass value="0.15"/><inertia ixx="0.000164712" ixy="0" ixz="0" iyy="0.000158312" iyz="0" izz="2.6e-05"/></inertial>
    <collision><origin xyz="0 0 -0.050"/><geometry><box size="0.028 0.036 0.109"/></geometry></collision>
    <visual><origin xyz="0 0 -0.050" rpy="0 0 0"/><geometry><box size="0.028 0.036 0.109"/></geometry><material name="limb"/></visual>
    <visual><origin xyz="0 0 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.016" length="0.04"/></geometry><material name="joint"/></visual>
  </link>
  <joint name="front_left_foot" type="revolute">
    <parent link="front_left_leg_link"/>
    <child link="front_left_foot_link"/>
    <origin xyz="0.014 0 -0.109" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.59" upper="0.1" effort="10" velocity="0.5"/>
  </joint>
  <link name="front_left_foot_link">
    <inertial><origin xyz="0 0 -0.050"/><mass value="0.1"/><inertia ixx="0.000144167" ixy="0" ixz="0" iyy="0.000146467" iyz="0" izz="8.96667e-06"/></inertial>
    <collision><origin xyz="0 0 -0.050"/><geometry><box size="0.026 0.02 0.13"/></geometry></collision>
    <visual><origin xyz="0 0 -0.065" rpy="0 0 0"/><geometry><cylinder radius="0.010" length="0.13"/></geometry><material name="limb"/></visual>
    <visual><origin xyz="0 0 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.014" length="0.03"/></geometry><material name="joint"/></visual>
  </link>
  <joint name="front_left_toe" type="fixed">
    <parent link="front_left_foot_link"/>
    <child link="front_left_toe_link"/>
    <origin xyz="0 0 -0.13" rpy="0 0 0"/>
  </joint>
  <link name="front_left_toe_link">
    <inertial><origin xyz="0 0 0"/><mass value="0.05"/><inertia ixx="1.33333e-05" ixy="0" ixz="0" iyy="1.33333e-05" iyz="0" izz="1.33333e-05"/></inertial>
    <collision><origin xyz="0 0 0"/><geometry><sphere radius="0.02"/></geometry></collision>
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.02"/></geometry><material name="toe"/></visual>
  </link>
  <joint name="attach-board" type="revolute">
    <parent link="front_left_toe_link"/>
    <child link="board"/>
    <origin xyz="0 -0.01 0.015" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.0" upper="3.0" effort="10" velocity="0.5"/>
  </joint>
  <link name="board">
    <inertial><origin xyz="-0.093 0.01 -0.045"/><mass value="0.3"/><inertia ixx="0.00101" ixy="0" ixz="0" iyy="0.0050725" iyz="0" izz="0.0060625"/></inertial>
    <collision><origin xyz="-0.093 0.01 -0.045"/><geometry><box size="0.45 0.2 0.02"/></geometry></collision>
    <visual><origin xyz="-0.093 0.01 -0.045" rpy="0 0 0"/><geometry><box size="0.45 0.20 0.02"/></geometry><material name="board"/></visual>
    <visual><origin xyz="0 0.01 -0.031" rpy="0 0 0"/><geometry><box size="0.05 0.16 0.012"/></geometry><material name="binding"/></visual>
    <visual><origin xyz="-0.186 0.01 -0.031" rpy="0 0 0"/><geometry><box size="0.05 0.16 0.012"/></geometry><material name="binding"/></visual>
  </link>
  <joint name="front_right_shoulder" type="revolute">
    <parent link="base_link"/>
    <child link="front_right_shoulder_link"/>
    <origin xyz="0.093 -0.0395 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.548" upper="0.548" effort="10" velocity="0.7"/>
  </joint>
  <link name="front_right_shoulder_link">
    <inertial><origin xyz="0 0 0"/><mass value="0.1"/><inertia ixx="5.28667e-05" ixy="0" ixz="0" iyy="5.69667e-05" iyz="0" izz="2.81667e-05"/></inertial>
    <collision><origin xyz="0 0 0"/><geometry><box size="0.044 0.038 0.07"/></geometry></collision>
    <visual><origin xyz="0 0 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.022" length="0.038"/></geometry><material name="joint"/></visual>
  </link>
  <joint name="front_right_leg" type="revolute">
    <parent link="front_right_shoulder_link"/>
    <child link="front_right_leg_link"/>
    <origin xyz="0 -0.055 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.666" upper="1.548" effort="10" velocity="0.5"/>
  </joint>
  <link name="front_right_leg_link">
    <inertial><origin xyz="0 0 -0.050"/><mass value="0.15"/><inertia ixx="0.000164712" ixy="0" ixz="0" iyy="0.000158312" iyz="0" izz="2.6e-05"/></inertial>
    <collision><origin xyz="0 0 -0.050"/><geometry><box size="0.028 0.036 0.109"/></geometry></collision>
    <visual><origin xyz="0 0 -0.050" rpy="0 0 0"/><geometry><box size="0.028 0.036 0.109"/></geometry><material name="limb"/></visual>
    <visual><origin xyz="0 0 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.016" length="0.04"/></geometry><material name="joint"/></visual>
  </link>
  <joint name="front_right_foot" type="revolute">
    <parent link="front_right_leg_link"/>
    <child link="front_right_foot_link"/>
    <origin xyz="0.014 0 -0.109" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.59" upper="2.0" effort="10" velocity="0.5"/>
  </joint>
  <link name="front_right_foot_link">
    <inertial><origin xyz="0 0 -0.050"/><mass value="0.1"/><inertia ixx="0.000144167" ixy="0" ixz="0" iyy="0.000146467" iyz="0" izz="8.96667e-06"/></inertial>
    <collision><origin xyz="0 0 -0.050"/><geometry><box size="0.026 0.02 0.13"/></geometry></collision>
    <visual><origin xyz="0 0 -0.065" rpy="0 0 0"/><geometry><cylinder radius="0.010" length="0.13"/></geometry><material name="limb"/></visual>
    <visual><origin xyz="0 0 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.014" length="0.03"/></geometry><material name="joint"/></visual>
  </link>
  <joint name="front_right_toe" type="fixed">
    <parent link="front_right_foot_link"/>
    <child link="front_right_toe_link"/>
    <origin xyz="0 0 -0.13" rpy="0 0 0"/>
  </joint>
  <link name="front_right_toe_link">
    <inertial><origin xyz="0 0 0"/><mass value="0.05"/><inertia ixx="1.33333e-05" ixy="0" ixz="0" iyy="1.33333e-05" iyz="0" izz="1.33333e-05"/></inertial>
    <collision><origin xyz="0 0 0"/><geometry><sphere radius="0.02"/></geometry></collision>
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.02"/></geometry><material name="toe"/></visual>
  </link>
  <joint name="rear_left_shoulder" type="revolute">
    <parent link="base_link"/>
    <child link="rear_left_shoulder_link"/>
    <origin xyz="-0.093 0.0395 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.548" upper="0.548" effort="10" velocity="0.7"/>
  </joint>
  <link name="rear_left_shoulder_link">
    <inertial><origin xyz="0 0 0"/><mass value="0.1"/><inertia ixx="5.28667e-05" ixy="0" ixz="0" iyy="5.69667e-05" iyz="0" izz="2.81667e-05"/></inertial>
    <collision><origin xyz="0 0 0"/><geometry><box size="0.044 0.038 0.07"/></geometry></collision>
    <visual><origin xyz="0 0 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.022" length="0.038"/></geometry><material name="joint"/></visual>
  </link>
  <joint name="rear_left_leg" type="revolute">
    <parent link="rear_left_shoulder_link"/>
    <child link="rear_left_leg_link"/>
    <origin xyz="0 0.055 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.666" upper="1.548" effort="10" velocity="0.5"/>
  </joint>
  <link name="rear_left_leg_link">
    <inertial><origin xyz="0 0 -0.050"/><mass value="0.15"/><inertia ixx="0.000164712" ixy="0" ixz="0" iyy="0.000158312" iyz="0" izz="2.6e-05"/></inertial>
    <collision><origin xyz="0 0 -0.050"/><geometry><box size="0.028 0.036 0.109"/></geometry></collision>
    <visual><origin xyz="0 0 -0.050" rpy="0 0 0"/><geometry><box size="0.028 0.036 0.109"/></geometry><material name="limb"/></visual>
    <visual><origin xyz="0 0 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.016" length="0.04"/></geometry><material name="joint"/></visual>
  </link>
  <joint name="rear_left_foot" type="revolute">
    <parent link="rear_left_leg_link"/>
    <child link="rear_left_foot_link"/>
    <origin xyz="0.014 0 -0.109" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.59" upper="0.1" effort="10" velocity="0.5"/>
  </joint>
  <link name="rear_left_foot_link">
    <inertial><origin xyz="0 0 -0.050"/><mass value="0.1"/><inertia ixx="0.000144167" ixy="0" ixz="0" iyy="0.000146467" iyz="0" izz="8.96667e-06"/></inertial>
    <collision><origin xyz="0 0 -0.050"/><geometry><box size="0.026 0.02 0.13"/></geometry></collision>
    <visual><origin xyz="0 0 -0.065" rpy="0 0 0"/><geometry><cylinder radius="0.010" length="0.13"/></geometry><material name="limb"/></visual>
    <visual><origin xyz="0 0 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.014" length="0.03"/></geometry><material name="joint"/></visual>
  </link>
  <joint name="rear_left_toe" type="fixed">
    <parent link="rear_left_foot_link"/>
    <child link="rear_left_toe_link"/>
    <origin xyz="0 0 -0.13" rpy="0 0 0"/>
  </joint>
  <link name="rear_left_toe_link">
    <inertial><origin xyz="0 0 0"/><mass value="0.05"/><inertia ixx="1.33333e-05" ixy="0" ixz="0" iyy="1.33333e-05" iyz="0" izz="1.33333e-05"/></inertial>
    <collision><origin xyz="0 0 0"/><geometry><sphere radius="0.02"/></geometry></collision>
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.02"/></geometry><material name="toe"/></visual>
  </link>
  <joint name="rear_right_shoulder" type="revolute">
    <parent link="base_link"/>
    <child link="rear_right_shoulder_link"/>
    <origin xyz="-0.093 -0.0395 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.548" upper="0.548" effort="10" velocity="0.7"/>
  </joint>
  <link name="rear_right_shoulder_link">
    <inertial><origin xyz="0 0 0"/><mass value="0.1"/><inertia ixx="5.28667e-05" ixy="0" ixz="0" iyy="5.69667e-05" iyz="0" izz="2.81667e-05"/></inertial>
    <collision><origin xyz="0 0 0"/><geometry><box size="0.044 0.038 0.07"/></geometry></collision>
    <visual><origin xyz="0 0 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.022" length="0.038"/></geometry><material name="joint"/></visual>
  </link>
  <joint name="rear_right_leg" type="revolute">
    <parent link="rear_right_shoulder_link"/>
    <child link="rear_right_leg_link"/>
    <origin xyz="0 -0.055 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.666" upper="1.548" effort="10" velocity="0.5"/>
  </joint>
  <link name="rear_right_leg_link">
    <inertial><origin xyz="0 0 -0.050"/><mass value="0.15"/><inertia ixx="0.000164712" ixy="0" ixz="0" iyy="0.000158312" iyz="0" izz="2.6e-05"/></inertial>
    <collision><origin xyz="0 0 -0.050"/><geometry><box size="0.028 0.036 0.109"/></geometry></collision>
    <visual><origin xyz="0 0 -0.050" rpy="0 0 0"/><geometry><box size="0.028 0.036 0.109"/></geometry><material name="limb"/></visual>
    <visual><origin xyz="0 0 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.016" length="0.04"/></geometry><material name="joint"/></visual>
  </link>
  <joint name="rear_right_foot" type="revolute">
    <parent link="rear_right_leg_link"/>
    <child link="rear_right_foot_link"/>
    <origin xyz="0.014 0 -0.109" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.59" upper="2.0" effort="10" velocity="0.5"/>
  </joint>
  <link name="rear_right_foot_link">
    <inertial><origin xyz="0 0 -0.050"/><mass value="0.1"/><inertia ixx="0.000144167" ixy="0" ixz="0" iyy="0.000146467" iyz="0" izz="8.96667e-06"/></inertial>
    <collision><origin xyz="0 0 -0.050"/><geometry><box size="0.026 0.02 0.13"/></geometry></collision>
    <visual><origin xyz="0 0 -0.065" rpy="0 0 0"/><geometry><cylinder radius="0.010" length="0.13"/></geometry><material name="limb"/></visual>
    <visual><origin xyz="0 0 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.014" length="0.03"/></geometry><material name="joint"/></visual>
  </link>
  <joint name="rear_right_toe" type="fixed">
    <parent link="rear_right_foot_link"/>
    <child link="rear_right_toe_link"/>
    <origin xyz="0 0 -0.13" rpy="0 0 0"/>
  </joint>
  <link name="rear_right_toe_link">
    <inertial><origin xyz="0 0 0"/><mass value="0.05"/><inertia ixx="1.33333e-05" ixy="0" ixz="0" iyy="1.33333e-05" iyz="0" izz="1.33333e-05"/></inertial>
    <collision><origin xyz="0 0 0"/><geometry><sphere radius="0.02"/></geometry></collision>
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.02"/></geometry><material name="toe"/></visual>
  </link>
</robot>
