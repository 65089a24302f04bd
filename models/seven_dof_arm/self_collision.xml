<!-- The seven-joint arm's scene (scene.xml) with the arm's own body as a barrier: pairs of link capsules three or
     more joints apart, named one by one (a <pair> counts whatever the capsules' own collision bits), so the
     controller keeps each such pair d apart. Nearer links turn about the joint between them and cannot meet. -->
<mujoco model="seven_dof_arm with self-collision">
  <include file="scene.xml"/>

  <contact>
    <pair geom1="link1" geom2="link4"/>
    <pair geom1="link1" geom2="link5"/>
    <pair geom1="link1" geom2="link6"/>
    <pair geom1="link1" geom2="link7"/>
    <pair geom1="link2" geom2="link5"/>
    <pair geom1="link2" geom2="link6"/>
    <pair geom1="link2" geom2="link7"/>
    <pair geom1="link3" geom2="link6"/>
    <pair geom1="link3" geom2="link7"/>
    <pair geom1="link4" geom2="link7"/>
  </contact>
</mujoco>
