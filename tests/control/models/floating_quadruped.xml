<!-- A small floating-base quadruped for the tests: a free trunk, four legs of a hip
     roll, a hip pitch and a knee each, a site on every foot, a ball-jointed tail
     (to have a ball joint on the model), and a keyframe standing. -->
<mujoco model="floating_quadruped">
  <compiler angle="radian"/>
  <default>
    <joint damping="0.1"/>
    <geom type="capsule" size="0.015" rgba="0.6 0.6 0.7 1"/>
    <default class="abduction">
      <joint axis="1 0 0" range="-0.8 0.8"/>
    </default>
    <default class="hip">
      <joint axis="0 1 0" range="-1.5 1.5"/>
    </default>
    <default class="knee">
      <joint axis="0 1 0" range="-2.6 -0.3"/>
    </default>
  </default>
  <worldbody>
    <body name="trunk" pos="0 0 0.3">
      <freejoint name="root"/>
      <geom type="box" size="0.2 0.08 0.04" mass="5"/>
      <site name="imu" pos="0.05 0 0.03"/>
      <body name="tail" pos="-0.2 0 0">
        <joint name="tail_ball" type="ball"/>
        <geom fromto="0 0 0 -0.1 0 0" mass="0.1"/>
      </body>
      <body name="FR_hip" pos="0.18 -0.08 0">
        <joint name="FR_hip_joint" class="abduction"/>
        <geom fromto="0 0 0 0 -0.04 0" mass="0.3"/>
        <body name="FR_thigh" pos="0 -0.04 0">
          <joint name="FR_thigh_joint" class="hip"/>
          <geom fromto="0 0 0 0 0 -0.15" mass="0.5"/>
          <body name="FR_calf" pos="0 0 -0.15">
            <joint name="FR_calf_joint" class="knee"/>
            <geom fromto="0 0 0 0 0 -0.15" mass="0.2"/>
            <site name="FR_foot" pos="0 0 -0.15"/>
          </body>
        </body>
      </body>
      <body name="FL_hip" pos="0.18 0.08 0">
        <joint name="FL_hip_joint" class="abduction"/>
        <geom fromto="0 0 0 0 0.04 0" mass="0.3"/>
        <body name="FL_thigh" pos="0 0.04 0">
          <joint name="FL_thigh_joint" class="hip"/>
          <geom fromto="0 0 0 0 0 -0.15" mass="0.5"/>
          <body name="FL_calf" pos="0 0 -0.15">
            <joint name="FL_calf_joint" class="knee"/>
            <geom fromto="0 0 0 0 0 -0.15" mass="0.2"/>
            <site name="FL_foot" pos="0 0 -0.15"/>
          </body>
        </body>
      </body>
      <body name="RR_hip" pos="-0.18 -0.08 0">
        <joint name="RR_hip_joint" class="abduction"/>
        <geom fromto="0 0 0 0 -0.04 0" mass="0.3"/>
        <body name="RR_thigh" pos="0 -0.04 0">
          <joint name="RR_thigh_joint" class="hip"/>
          <geom fromto="0 0 0 0 0 -0.15" mass="0.5"/>
          <body name="RR_calf" pos="0 0 -0.15">
            <joint name="RR_calf_joint" class="knee"/>
            <geom fromto="0 0 0 0 0 -0.15" mass="0.2"/>
            <site name="RR_foot" pos="0 0 -0.15"/>
          </body>
        </body>
      </body>
      <body name="RL_hip" pos="-0.18 0.08 0">
        <joint name="RL_hip_joint" class="abduction"/>
        <geom fromto="0 0 0 0 0.04 0" mass="0.3"/>
        <body name="RL_thigh" pos="0 0.04 0">
          <joint name="RL_thigh_joint" class="hip"/>
          <geom fromto="0 0 0 0 0 -0.15" mass="0.5"/>
          <body name="RL_calf" pos="0 0 -0.15">
            <joint name="RL_calf_joint" class="knee"/>
            <geom fromto="0 0 0 0 0 -0.15" mass="0.2"/>
            <site name="RL_foot" pos="0 0 -0.15"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <keyframe>
    <key name="stand" qpos="0 0 0.25 1 0 0 0  1 0 0 0  0 0.8 -1.5  0 0.8 -1.5  0 0.8 -1.5  0 0.8 -1.5"/>
  </keyframe>
</mujoco>
