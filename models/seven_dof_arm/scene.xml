<!-- The seven-joint arm in a scene: floor, light, a three-quarter camera framed on the arm's reach. The floor
     meets the links' conaffinity (32): a scene geom every link keeps d from. Link 1 turns 5 cm over it about a
     vertical axis, a distance no motion changes: its pair is excluded. -->
<mujoco model="seven_dof_arm scene">
  <include file="seven_dof_arm.xml"/>

  <statistic center="0.3 0 0.4" extent="1.0"/>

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
    <light pos="0.3 0 3" dir="0 0 -1" directional="true" castshadow="false"/>
    <geom name="floor" type="plane" size="2 2 0.05" material="grid" contype="32" conaffinity="0"/>
    <camera name="perspective" pos="1.6 -1.4 1.2" xyaxes="0.66 0.75 0 -0.3 0.27 0.92" fovy="45"/>
  </worldbody>

  <contact>
    <exclude body1="world" body2="link1"/>
  </contact>
</mujoco>
