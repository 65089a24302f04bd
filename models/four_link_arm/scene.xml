<!-- The arm in a scene: floor, light, a top-down camera over the workspace. Obstacles (mocap spheres) are added
     at load time from the scenario (sim/model.py). -->
<mujoco model="four_link_arm scene">
  <include file="four_link_arm.xml"/>

  <statistic center="0.3 0.2 0.1" extent="1.2"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global offwidth="1280" offheight="960"/>
    <quality shadowsize="0"/>
  </visual>

  <asset>
    <texture type="2d" name="grid" builtin="checker" mark="edge" rgb1="0.92 0.92 0.92" rgb2="0.86 0.86 0.86"
             markrgb="0.7 0.7 0.7" width="300" height="300"/>
    <material name="grid" texture="grid" texrepeat="10 10" texuniform="true" reflectance="0"/>
  </asset>

  <worldbody>
    <light pos="0.3 0.2 3" dir="0 0 -1" directional="true" castshadow="false"/>
    <geom name="floor" type="plane" size="2 2 0.05" material="grid" contype="0" conaffinity="0"/>
    <camera name="top" pos="0.3 0.25 1.6" xyaxes="1 0 0 0 1 0" fovy="45"/>
  </worldbody>
</mujoco>
