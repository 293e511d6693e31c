<mujoco model="wire_platform_scene">
  <!-- Scene around the platform: floor, light and a view camera. -->
  <include file="platform.xml"/>
  <visual>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.6 0.6 0.6"/>
    <global offwidth="960" offheight="720"/>
  </visual>
  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.78 0.84 0.9"
             rgb2="0.36 0.42 0.5" width="256" height="1536"/>
    <texture name="grid" type="2d" builtin="checker" width="256" height="256"
             rgb1="0.82 0.84 0.86" rgb2="0.72 0.74 0.76"/>
    <material name="floor_material" texture="grid" texrepeat="6 6"/>
  </asset>
  <worldbody>
    <light name="key_light" pos="0.5 -1.5 2.5" dir="-0.2 0.6 -1"/>
    <geom name="floor" type="plane" size="2 2 0.01" pos="0 0 -0.2" material="floor_material"/>
    <camera name="overview" pos="1.3 -1.3 1.1" xyaxes="0.79 0.61 0 -0.209 0.271 0.935"/>
  </worldbody>
</mujoco>
