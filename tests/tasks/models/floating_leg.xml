<!-- A floating base (free joint) carrying a leg (ball hip, hinge knee, slide shin) and an
     arm (hinge shoulder), with sites placed and turned in their bodies: every MuJoCo
     joint type on one chain, for the frame kinematics and task tests. Masses are
     uneven so that the centre of mass moves with every dof. -->
<mujoco model="floating_leg">
  <compiler angle="radian"/>
  <worldbody>
    <body name="base" pos="0.1 -0.2 0.6" quat="0.95 0.1 -0.2 0.15">
      <freejoint name="root"/>
      <geom type="box" size="0.15 0.1 0.05" mass="4"/>
      <site name="imu" pos="0.05 0.02 0.03" quat="0.9 0.1 -0.3 0.2"/>
      <body name="thigh" pos="0.15 0.05 -0.05" quat="0.98 0 0.17 0.1">
        <joint name="hip" type="ball" pos="0.01 0.02 0.03"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.2" size="0.02" mass="0.8"/>
        <body name="calf" pos="0 0 -0.2">
          <joint name="knee" type="hinge" axis="0.1 1 0.2" pos="0 0 0.01" range="-2 2"/>
          <geom type="capsule" fromto="0 0 0 0.05 0 -0.2" size="0.02" mass="0.5"/>
          <body name="shin" pos="0.05 0 -0.2" quat="0.97 0.2 0 -0.1">
            <joint name="extend" type="slide" axis="0.1 0 -1" range="-0.05 0.05"/>
            <geom type="sphere" size="0.03" mass="0.2"/>
            <site name="toe" pos="0.01 0.02 -0.03" quat="0.7 0.7 0.1 0"/>
          </body>
        </body>
      </body>
      <body name="arm" pos="-0.15 0 0.05">
        <joint name="shoulder" type="hinge" axis="1 0 0.3" range="-1.5 1.5"/>
        <geom type="capsule" fromto="0 0 0 0 0.2 0" size="0.02" mass="0.6"/>
        <site name="hand" pos="0 0.2 0" quat="0.5 0.5 0.5 0.5"/>
      </body>
    </body>
  </worldbody>
</mujoco>
