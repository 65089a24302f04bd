<!-- Four-link planar arm of Zhang et al. (Table 1): link lengths 0.296, 0.296, 0.296, 0.212 m, hinges about z.
     The arm moves in the horizontal plane (z = 0.1 m), so gravity exerts no joint torque.
     Frames: world x, y in the plane of motion, z up; link i's frame sits on joint i, its x axis along the link.
     Units: m, kg, s, rad. See README.md in this folder for the gains. -->
<mujoco model="four_link_arm">
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.001" integrator="implicitfast"/>

  <default>
    <default class="arm">
      <joint type="hinge" axis="0 0 1" range="-2 2" damping="0.05" armature="0.01"/>
      <site size="0.012" rgba="0.9 0.9 0.9 1" group="4"/>
      <!-- One class per servo kind: the actuator shortcuts of one default class share one actuator default, so a
           <velocity> there would overwrite the <position>'s gain and ranges. -->
      <default class="position_servo">
        <position kp="10000" ctrlrange="-2.5 2.5" forcerange="-40 40"/>
      </default>
      <default class="velocity_servo">
        <velocity kv="200" ctrlrange="-3 3" forcerange="-40 40"/>
      </default>
      <default class="visual">
        <geom type="capsule" contype="0" conaffinity="0" group="2" rgba="0.25 0.45 0.8 1"/>
      </default>
      <default class="collision">
        <!-- Links collide only with obstacles (conaffinity 32 meets the obstacles' contype 32), never with each
             other (contype 0). -->
        <geom type="capsule" size="0.025" contype="0" conaffinity="32" group="3" rgba="0.25 0.45 0.8 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="base" pos="0 0 0.1">
      <geom name="base" type="cylinder" size="0.045 0.05" pos="0 0 -0.05" contype="0" conaffinity="0"
            rgba="0.3 0.3 0.3 1"/>
      <body name="link1" childclass="arm">
        <joint name="joint1"/>
        <site name="joint1_site"/>
        <inertial pos="0.148 0 0" mass="1.0" diaginertia="0.0002 0.0075 0.0075"/>
        <geom name="link1" class="collision" fromto="0 0 0 0.296 0 0"/>
        <body name="link2" pos="0.296 0 0">
          <joint name="joint2"/>
          <site name="joint2_site"/>
          <inertial pos="0.148 0 0" mass="1.0" diaginertia="0.0002 0.0075 0.0075"/>
          <geom name="link2" class="collision" fromto="0 0 0 0.296 0 0" rgba="0.3 0.55 0.85 1"/>
          <body name="link3" pos="0.296 0 0">
            <joint name="joint3"/>
            <site name="joint3_site"/>
            <inertial pos="0.148 0 0" mass="1.0" diaginertia="0.0002 0.0075 0.0075"/>
            <geom name="link3" class="collision" fromto="0 0 0 0.296 0 0"/>
            <body name="link4" pos="0.296 0 0">
              <joint name="joint4"/>
              <site name="joint4_site"/>
              <inertial pos="0.106 0 0" mass="0.7" diaginertia="0.00014 0.0027 0.0027"/>
              <geom name="link4" class="collision" fromto="0 0 0 0.212 0 0" rgba="0.3 0.55 0.85 1"/>
              <site name="ee" pos="0.212 0 0" rgba="0.9 0.2 0.2 1" group="2"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position name="joint1_position" class="position_servo" joint="joint1"/>
    <position name="joint2_position" class="position_servo" joint="joint2"/>
    <position name="joint3_position" class="position_servo" joint="joint3"/>
    <position name="joint4_position" class="position_servo" joint="joint4"/>
    <velocity name="joint1_velocity" class="velocity_servo" joint="joint1"/>
    <velocity name="joint2_velocity" class="velocity_servo" joint="joint2"/>
    <velocity name="joint3_velocity" class="velocity_servo" joint="joint3"/>
    <velocity name="joint4_velocity" class="velocity_servo" joint="joint4"/>
  </actuator>

  <sensor>
    <jointpos name="joint1_pos" joint="joint1"/>
    <jointpos name="joint2_pos" joint="joint2"/>
    <jointpos name="joint3_pos" joint="joint3"/>
    <jointpos name="joint4_pos" joint="joint4"/>
    <jointvel name="joint1_vel" joint="joint1"/>
    <jointvel name="joint2_vel" joint="joint2"/>
    <jointvel name="joint3_vel" joint="joint3"/>
    <jointvel name="joint4_vel" joint="joint4"/>
  </sensor>

  <keyframe>
    <!-- circle-static's q(0); the position actuators hold it, the velocity actuators ask for rest. -->
    <key name="home" qpos="1.5707963 -1.0471976 -0.7853982 0"
         ctrl="1.5707963 -1.0471976 -0.7853982 0 0 0 0 0"/>
  </keyframe>
</mujoco>
