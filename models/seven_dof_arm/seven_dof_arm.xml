<!-- A seven-joint research arm with the published kinematics of the Franka Emika Panda (Franka's documentation,
     modified Denavit-Hartenberg parameters after Craig), written here from those parameters: links are capsules.
     Body i is joint i's frame: from its parent, translate a_(i-1) along x, turn alpha_(i-1) about x, translate
     d_i along the new z; the hinge turns about that frame's z.
       joint  a_(i-1) [m]  d_i [m]  alpha_(i-1) [rad]
       1      0            0.333    0
       2      0            0        -pi/2
       3      0            0.316    pi/2
       4      0.0825       0        pi/2
       5      -0.0825      0.384    -pi/2
       6      0            0        pi/2
       7      0.088        0        pi/2
       flange 0            0.107    0
     Joint ranges, velocity and torque limits are Franka's published ones. Masses follow the identified values of
     Gaz et al. (IEEE RA-L 2019), rounded; inertias come from the capsules. Units: m, kg, s, rad. See README.md. -->
<mujoco model="seven_dof_arm">
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.001" integrator="implicitfast"/>

  <default>
    <default class="arm">
      <joint type="hinge" axis="0 0 1" damping="1" armature="0.1"/>
      <!-- Links collide only with obstacles (conaffinity 32 meets the obstacles' contype 32), never with each other. -->
      <geom type="capsule" contype="0" conaffinity="32" group="3" rgba="0.92 0.92 0.95 1"/>
      <default class="wrist">
        <joint damping="0.2" armature="0.02"/>
      </default>
    </default>
    <!-- One class per servo kind and joint size: the actuator shortcuts of one class share one actuator default,
         so a <velocity> beside a <position> would overwrite its gain. Torque limits are Franka's: 87 N m for joints
         1 to 4, 12 N m for 5 to 7. Each actuator's gain is its own, set from its joint's inertia (README.md). -->
    <default class="shoulder_position">
      <position forcerange="-87 87"/>
    </default>
    <default class="shoulder_velocity">
      <velocity forcerange="-87 87"/>
    </default>
    <default class="wrist_position">
      <position forcerange="-12 12"/>
    </default>
    <default class="wrist_velocity">
      <velocity forcerange="-12 12"/>
    </default>
  </default>

  <worldbody>
    <body name="base" pos="0 0 0">
      <geom name="base" type="cylinder" size="0.07 0.05" pos="0 0 0.05" contype="0" conaffinity="0"
            rgba="0.3 0.3 0.3 1"/>
      <body name="link1" pos="0 0 0.333" childclass="arm" gravcomp="1">
        <joint name="joint1" range="-2.8973 2.8973"/>
        <geom name="link1" fromto="0 0 -0.223 0 0 0" size="0.06" mass="4.97"/>
        <body name="link2" euler="-1.5707963 0 0" gravcomp="1">
          <joint name="joint2" range="-1.7628 1.7628"/>
          <geom name="link2" fromto="0 0 0 0 -0.16 0" size="0.06" mass="0.65"/>
          <body name="link3" pos="0 -0.316 0" euler="1.5707963 0 0" gravcomp="1">
            <joint name="joint3" range="-2.8973 2.8973"/>
            <geom name="link3" fromto="0 0 -0.156 0.0825 0 0" size="0.06" mass="3.23"/>
            <body name="link4" pos="0.0825 0 0" euler="1.5707963 0 0" gravcomp="1">
              <joint name="joint4" range="-3.0718 -0.0698"/>
              <geom name="link4" fromto="0 0 0 -0.0825 0.2 0" size="0.055" mass="3.59"/>
              <body name="link5" pos="-0.0825 0.384 0" euler="-1.5707963 0 0" gravcomp="1">
                <joint name="joint5" class="wrist" range="-2.8973 2.8973"/>
                <geom name="link5" fromto="0 0 -0.184 0 0 0" size="0.055" mass="1.23"/>
                <body name="link6" euler="1.5707963 0 0" gravcomp="1">
                  <joint name="joint6" class="wrist" range="-0.0175 3.7525"/>
                  <geom name="link6" fromto="0 0 0 0.088 0 0" size="0.05" mass="1.67"/>
                  <body name="link7" pos="0.088 0 0" euler="1.5707963 0 0" gravcomp="1">
                    <joint name="joint7" class="wrist" range="-2.8973 2.8973"/>
                    <geom name="link7" fromto="0 0 0 0 0 0.107" size="0.045" mass="0.74"/>
                    <site name="ee" pos="0 0 0.107" size="0.01" rgba="0.9 0.2 0.2 1" group="2"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position name="joint1_position" class="shoulder_position" joint="joint1" kp="20000" ctrlrange="-2.8973 2.8973"/>
    <position name="joint2_position" class="shoulder_position" joint="joint2" kp="20000" ctrlrange="-1.7628 1.7628"/>
    <position name="joint3_position" class="shoulder_position" joint="joint3" kp="8000" ctrlrange="-2.8973 2.8973"/>
    <position name="joint4_position" class="shoulder_position" joint="joint4" kp="6000" ctrlrange="-3.0718 -0.0698"/>
    <position name="joint5_position" class="wrist_position" joint="joint5" kp="500" ctrlrange="-2.8973 2.8973"/>
    <position name="joint6_position" class="wrist_position" joint="joint6" kp="500" ctrlrange="-0.0175 3.7525"/>
    <position name="joint7_position" class="wrist_position" joint="joint7" kp="500" ctrlrange="-2.8973 2.8973"/>
    <velocity name="joint1_velocity" class="shoulder_velocity" joint="joint1" kv="300" ctrlrange="-2.175 2.175"/>
    <velocity name="joint2_velocity" class="shoulder_velocity" joint="joint2" kv="300" ctrlrange="-2.175 2.175"/>
    <velocity name="joint3_velocity" class="shoulder_velocity" joint="joint3" kv="150" ctrlrange="-2.175 2.175"/>
    <velocity name="joint4_velocity" class="shoulder_velocity" joint="joint4" kv="140" ctrlrange="-2.175 2.175"/>
    <velocity name="joint5_velocity" class="wrist_velocity" joint="joint5" kv="15" ctrlrange="-2.61 2.61"/>
    <velocity name="joint6_velocity" class="wrist_velocity" joint="joint6" kv="15" ctrlrange="-2.61 2.61"/>
    <velocity name="joint7_velocity" class="wrist_velocity" joint="joint7" kv="15" ctrlrange="-2.61 2.61"/>
  </actuator>

  <keyframe>
    <!-- The usual ready pose: elbow up, flange pointing down. Position servos hold it, velocity servos ask for rest. -->
    <key name="home" qpos="0 -0.7853982 0 -2.3561945 0 1.5707963 0.7853982"
         ctrl="0 -0.7853982 0 -2.3561945 0 1.5707963 0.7853982 0 0 0 0 0 0 0"/>
  </keyframe>
</mujoco>
