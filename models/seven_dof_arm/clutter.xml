<!-- The seven-joint arm's scene (scene.xml) in a cluttered room: 40 static geoms (boxes, spheres, capsules,
     cylinders) 1.3 to 2 m from the base, every one colliding with the links (contype 32), so 280 more scene pairs
     that never come near the arm. The bench runs mixed-obstacles here: what far geoms cost the 1 kHz loop.
     Written for this project (positions drawn with numpy's default_rng(0)). -->
<mujoco model="seven_dof_arm in clutter">
  <include file="scene.xml"/>

  <worldbody>
    <geom name="clutter0" type="box" size="0.05 0.06 0.07" pos="-0.971 -1.129 0.097" contype="32" conaffinity="0" rgba="0.6 0.6 0.55 1"/>
    <geom name="clutter1" type="sphere" size="0.06" pos="1.859 0.194 1.100" contype="32" conaffinity="0" rgba="0.6 0.6 0.55 1"/>
    <geom name="clutter2" type="capsule" size="0.04 0.08" pos="-1.419 -1.124 0.675" contype="32" conaffinity="0" rgba="0.6 0.6 0.55 1"/>
    <geom name="clutter3" type="cylinder" size="0.05 0.05" pos="1.718 -0.742 0.053" contype="32" conaffinity="0" rgba="0.6 0.6 0.55 1"/>
    <geom name="clutter4" type="box" size="0.05 0.06 0.07" pos="0.827 -1.033 0.889" contype="32" conaffinity="0" rgba="0.6 0.6 0.55 1"/>
    <geom name="clutter5" type="sphere" size="0.06" pos="0.858 1.700 0.673" contype="32" conaffinity="0" rgba="0.6 0.6 0.55 1"/>
    <geom name="clutter6" type="capsule" size="0.04 0.08" pos="-0.490 1.519 0.083" contype="32" conaffinity="0" rgba="0.6 0.6 0.55 1"/>
    <geom name="clutter7" type="cylinder" size="0.05 0.05" pos="1.257 1.246 0.794" contype="32" conaffinity="0" rgba="0.6 0.6 0.55 1"/>
    <geom name="clutter8" type="box" size="0.05 0.06 0.07" pos="-1.174 -1.040 1.197" contype="32" conaffinity="0" rgba="0.6 0.6 0.55 1"/>
    <geom name="clutter9" type="sphere" size="0.06" pos="1.767 -0.214 0.798" contype="32" conaffinity="0" rgba="0.6 0.6 0.55 1"/>
    <geom name="clutter10" type="capsule" size="0.04 0.08" pos="-0.593 -1.456 0.205" contype="32" conaffinity="0" rgba="0.6 0.6 0.55 1"/>
    <geom name="clutter11" type="cylinder" size="0.05 0.05" pos="-0.297 -1.641 0.407" contype="32" conaffinity="0" rgba="0.6 0.6 0.55 1"/>
    <geom name="clutter12" type="box" size="0.05 0.06 0.07" pos="-1.915 0.171 1.124" contype="32" conaffinity="0" rgba="0.6 0.6 0.55 1"/>
    <geom name="clutter13" type="sphere" size="0.06" pos="-1.065 1.325 0.420" contype="32" conaffinity="0" rgba="0.6 0.6 0.55 1"/>
    <geom name="clutter14" type="capsule" size="0.04 0.08" pos="-1.275 -0.858 0.500" contype="32" conaffinity="0" rgba="0.6 0.6 0.55 1"/>
    <geom name="clutter15" type="cylinder" size="0.05 0.05" pos="1.126 -0.928 0.767" contype="32" conaffinity="0" rgba="0.6 0.6 0.55 1"/>
    <geom name="clutter16" type="box" size="0.05 0.06 0.07" pos="1.627 0.948 0.955" contype="32" conaffinity="0" rgba="0.6 0.6 0.55 1"/>
    <geom name="clutter17" type="sphere" size="0.06" pos="0.128 1.909 0.117" contype="32" conaffinity="0" rgba="0.6 0.6 0.55 1"/>
    <geom name="clutter18" type="capsule" size="0.04 0.08" pos="-0.724 1.204 0.568" contype="32" conaffinity="0" rgba="0.6 0.6 0.55 1"/>
    <geom name="clutter19" type="cylinder" size="0.05 0.05" pos="0.419 -1.400 0.110" contype="32" conaffinity="0" rgba="0.6 0.6 0.55 1"/>
    <geom name="clutter20" type="box" size="0.05 0.06 0.07" pos="-1.188 0.812 0.154" contype="32" conaffinity="0" rgba="0.6 0.6 0.55 1"/>
    <geom name="clutter21" type="sphere" size="0.06" pos="-1.321 -0.730 0.823" contype="32" conaffinity="0" rgba="0.6 0.6 0.55 1"/>
    <geom name="clutter22" type="capsule" size="0.04 0.08" pos="0.611 1.862 0.470" contype="32" conaffinity="0" rgba="0.6 0.6 0.55 1"/>
    <geom name="clutter23" type="cylinder" size="0.05 0.05" pos="1.372 1.071 1.116" contype="32" conaffinity="0" rgba="0.6 0.6 0.55 1"/>
    <geom name="clutter24" type="box" size="0.05 0.06 0.07" pos="-1.832 0.720 0.625" contype="32" conaffinity="0" rgba="0.6 0.6 0.55 1"/>
    <geom name="clutter25" type="sphere" size="0.06" pos="-1.546 0.785 1.194" contype="32" conaffinity="0" rgba="0.6 0.6 0.55 1"/>
    <geom name="clutter26" type="capsule" size="0.04 0.08" pos="1.539 -0.511 0.921" contype="32" conaffinity="0" rgba="0.6 0.6 0.55 1"/>
    <geom name="clutter27" type="cylinder" size="0.05 0.05" pos="-1.670 0.027 0.954" contype="32" conaffinity="0" rgba="0.6 0.6 0.55 1"/>
    <geom name="clutter28" type="box" size="0.05 0.06 0.07" pos="-1.560 0.927 0.868" contype="32" conaffinity="0" rgba="0.6 0.6 0.55 1"/>
    <geom name="clutter29" type="sphere" size="0.06" pos="1.257 -0.572 0.888" contype="32" conaffinity="0" rgba="0.6 0.6 0.55 1"/>
    <geom name="clutter30" type="capsule" size="0.04 0.08" pos="1.775 -0.871 0.067" contype="32" conaffinity="0" rgba="0.6 0.6 0.55 1"/>
    <geom name="clutter31" type="cylinder" size="0.05 0.05" pos="1.301 -1.502 1.151" contype="32" conaffinity="0" rgba="0.6 0.6 0.55 1"/>
    <geom name="clutter32" type="box" size="0.05 0.06 0.07" pos="1.177 1.593 1.073" contype="32" conaffinity="0" rgba="0.6 0.6 0.55 1"/>
    <geom name="clutter33" type="sphere" size="0.06" pos="0.719 -1.470 0.317" contype="32" conaffinity="0" rgba="0.6 0.6 0.55 1"/>
    <geom name="clutter34" type="capsule" size="0.04 0.08" pos="0.623 -1.844 0.356" contype="32" conaffinity="0" rgba="0.6 0.6 0.55 1"/>
    <geom name="clutter35" type="cylinder" size="0.05 0.05" pos="-1.562 -0.390 1.121" contype="32" conaffinity="0" rgba="0.6 0.6 0.55 1"/>
    <geom name="clutter36" type="box" size="0.05 0.06 0.07" pos="1.754 0.456 0.757" contype="32" conaffinity="0" rgba="0.6 0.6 0.55 1"/>
    <geom name="clutter37" type="sphere" size="0.06" pos="1.775 0.320 0.068" contype="32" conaffinity="0" rgba="0.6 0.6 0.55 1"/>
    <geom name="clutter38" type="capsule" size="0.04 0.08" pos="0.083 -1.657 1.118" contype="32" conaffinity="0" rgba="0.6 0.6 0.55 1"/>
    <geom name="clutter39" type="cylinder" size="0.05 0.05" pos="1.728 0.762 0.127" contype="32" conaffinity="0" rgba="0.6 0.6 0.55 1"/>
  </worldbody>
</mujoco>
