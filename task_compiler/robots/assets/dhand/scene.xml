<mujoco model="dhand scene">
  <!-- A table scene to look at the hand: python -m mujoco.viewer --mjcf=scene.xml -->
  <include file="dhand.xml"/>
  <statistic center="0 -0.3 0.2" extent="0.8"/>
  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.32 0.34 0.36" rgb2="0.26 0.28 0.30" width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="8 8"/>
  </asset>
  <worldbody>
    <light pos="0.6 -0.8 2.0" dir="-0.3 0.4 -1"/>
    <geom name="floor" type="plane" size="3 3 0.1" pos="0 0 -1" material="grid"/>
    <geom name="table_top" type="box" size="0.45 0.45 0.025" pos="0 0 -0.025" rgba="0.62 0.55 0.47 1"/>
  </worldbody>
</mujoco>
