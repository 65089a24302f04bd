<!-- The seven-joint arm's scene (scene.xml) reaching in between two shelf boards, one under the hand and one over
     the forearm at its home pose: world boxes that collide with the links (contype 32), scene geoms every link
     keeps d from. -->
<mujoco model="seven_dof_arm between shelves">
  <include file="scene.xml"/>

  <worldbody>
    <geom name="lower_shelf" type="box" size="0.2 0.4 0.015" pos="0.42 0 0.455" contype="32" conaffinity="0"
          rgba="0.55 0.42 0.3 1"/>
    <geom name="upper_shelf" type="box" size="0.2 0.4 0.015" pos="0.42 0 0.905" contype="32" conaffinity="0"
          rgba="0.55 0.42 0.3 1"/>
  </worldbody>
</mujoco>
