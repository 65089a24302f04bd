<!-- The seven-joint arm's scene (scene.xml) with a table top 14 cm under the hand at its home pose: a world box
     that collides with the links (contype 32), so a scene geom every link keeps d from. -->
<mujoco model="seven_dof_arm over a table">
  <include file="scene.xml"/>

  <worldbody>
    <geom name="table" type="box" size="0.22 0.35 0.02" pos="0.47 0 0.43" contype="32" conaffinity="0"
          rgba="0.55 0.42 0.3 1"/>
  </worldbody>
</mujoco>
