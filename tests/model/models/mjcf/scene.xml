<!-- tester.xml in a scene of its own: a floor, a light, a headlight, a mocap target,
     and the texture, material and light names chester_qp once gave its own additions. -->
<mujoco model="tester scene">
  <include file="tester.xml"/>
  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1=".2 .3 .4" rgb2=".1 .2 .3"
      width="64" height="64"/>
    <material name="floor" texture="grid" texrepeat="2 2"/>
  </asset>
  <worldbody>
    <light name="sun" pos="0 0 2" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="2 2 0.05" material="floor"/>
    <body name="target" mocap="true" pos="0.3 0 0.4">
      <site name="target_site" size="0.01"/>
    </body>
  </worldbody>
</mujoco>
