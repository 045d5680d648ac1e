<!-- A small floating robot for chester_qp's tests: a free base, a ball shoulder, an
     unnamed knee (MuJoCo joint id 2, while another joint is named "joint2"), a body with
     two joints, named and unnamed sites, a site named like a body, a mesh found through
     meshdir, defaults and keyframes. -->
<mujoco model="tester">
  <compiler angle="radian" meshdir="assets" autolimits="true"/>
  <asset>
    <mesh name="pebble" file="pebble.stl"/>
  </asset>
  <default>
    <joint damping="0.1"/>
    <geom type="capsule" size="0.02" rgba="0.6 0.6 0.6 1"/>
    <default class="knee">
      <joint axis="0 1 0" range="-2 0.5"/>
    </default>
  </default>
  <worldbody>
    <body name="base" pos="0 0 0.5" euler="0 0 0.3">
      <freejoint name="root"/>
      <geom type="box" size="0.1 0.05 0.02" mass="1"/>
      <site name="imu" pos="0.01 0.02 0.03" euler="0.1 0.2 0.3"/>
      <body name="upper" pos="0.1 0 0" euler="0 0.3 0">
        <joint name="shoulder" type="ball"/>
        <geom fromto="0 0 0 0 0 -0.2" mass="0.2"/>
        <body name="lower" pos="0 0 -0.2">
          <joint class="knee" pos="0 0 0.01"/>
          <geom fromto="0 0 0 0 0 -0.2" mass="0.1"/>
          <site name="foot" pos="0 0 -0.2"/>
          <site pos="0.01 0 -0.1" quat="0 1 0 0"/>
        </body>
      </body>
      <body name="slider" pos="-0.1 0 0">
        <joint name="lift" type="slide" axis="0 0 1" range="0.01 0.1"/>
        <joint name="joint2" axis="1 0 0"/>
        <geom type="mesh" mesh="pebble" mass="0.1"/>
        <site name="slider" pos="0 0 0.05"/>
      </body>
    </body>
  </worldbody>
  <keyframe>
    <key name="home" qpos="0.1 0.2 0.5  0.6 0 0.8 0  0 0.6 0 0.8  -0.5  0.05 0.2"/>
    <key qpos="0 0 0.3  1 0 0 0  1 0 0 0  0  0.02 0"/>
  </keyframe>
</mujoco>
