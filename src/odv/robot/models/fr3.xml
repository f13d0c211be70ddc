<!--
  odv: the Franka Research 3 (FR3) with its Franka Hand, torque-controlled, holding an object at
  the hand's tool centre point through a 6-axis F/T sensor at E. Light MJCF (capsules for looks,
  no meshes, no contacts); every link has an explicit <inertial>.

  Source of every number: franky-sim 1.0.4's fr3.xml (Apache-2.0; itself from MuJoCo Menagerie's
  franka_fr3, whose inertials come from Franka's franka_description): link placements, joint
  axes and ranges, torque limits, inertials, armature, damping and frictionloss, the hand's
  placement and inertial. odv's changes: the hand's two fingers are welded half open (4 cm,
  franky-sim's default grip) into one body "fingers" (their two masses, the inertia about the
  pair's centre); the position actuators are replaced by motors (gear 1, ctrlrange = the torque
  limit); the body "object" is welded at the tool centre point.

  Frames: world O at the robot base, Z_O up. The flange is link7 + 0.107 m along Z_7; the hand
  is turned -45 deg about Z there; E is libfranka's end-effector frame EE with the hand's
  nominal NE_T_EE: 0.1034 m along the hand's Z, the hand's axes (F_T_EE of the Franka Hand).
  docs/franka.md maps E to libfranka's frames.
-->
<mujoco model="odv_fr3">
  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.81"/>

  <default>
    <joint type="hinge" axis="0 0 1" limited="true" damping="0.21" armature="0.195"
           frictionloss="1.137"/>
    <geom contype="0" conaffinity="0" group="1" rgba="0.92 0.92 0.92 1"/>
    <motor ctrllimited="true" gear="1"/>
  </default>

  <visual>
    <global offwidth="800" offheight="800"/>
  </visual>

  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="2 2 0.05" rgba="0.85 0.85 0.85 1"/>
    <geom name="link0_geom" type="cylinder" fromto="0 0 0 0 0 0.14" size="0.07"
          rgba="0.3 0.3 0.3 1"/>
    <body name="fr3_link1" pos="0 0 0.333">
      <inertial pos="4.128e-07 -0.0181251 -0.0386036" quat="0.998098 -0.0605364 0.00380499 0.0110109"
                mass="2.92747" diaginertia="0.0239286 0.0227246 0.00610634"/>
      <joint name="fr3_joint1" range="-2.7437 2.7437" actuatorfrcrange="-87 87"/>
      <geom type="capsule" fromto="0 0 -0.19 0 0 -0.03" size="0.06"/>
      <body name="fr3_link2" quat="1 -1 0 0">
        <inertial pos="0.00318289 -0.0743222 0.00881461" quat="0.502599 0.584437 -0.465998 0.434366"
                  mass="2.93554" diaginertia="0.0629567 0.0411924 0.0246371"/>
        <joint name="fr3_joint2" range="-1.7837 1.7837" actuatorfrcrange="-87 87"/>
        <geom type="capsule" fromto="0 0 0 0 -0.2 0" size="0.06"/>
        <body name="fr3_link3" pos="0 -0.316 0" quat="1 1 0 0">
          <inertial pos="0.0407016 -0.00482006 -0.0289731" quat="0.921025 -0.244161 0.155272 0.260745"
                    mass="2.2449" diaginertia="0.0267409 0.0189869 0.0171587"/>
          <joint name="fr3_joint3" range="-2.9007 2.9007" actuatorfrcrange="-87 87"/>
          <geom type="capsule" fromto="0 0 -0.12 0 0 0" size="0.055"/>
          <geom type="capsule" fromto="0 0 0 0.0825 0 0" size="0.055"/>
          <body name="fr3_link4" pos="0.0825 0 0" quat="1 1 0 0">
            <inertial pos="-0.0459101 0.0630493 -0.00851879" quat="0.438018 0.803311 0.00937812 0.403414"
                      mass="2.6156" diaginertia="0.05139 0.0372717 0.0160047"/>
            <joint name="fr3_joint4" range="-3.0421 -0.1518" actuatorfrcrange="-87 87"/>
            <geom type="capsule" fromto="0 0 0 -0.0825 0.2 0" size="0.05"/>
            <body name="fr3_link5" pos="-0.0825 0.384 0" quat="1 -1 0 0">
              <inertial pos="-0.00160396 0.0292536 -0.0972966" quat="0.919031 0.125604 0.0751531 -0.366003"
                        mass="2.32712" diaginertia="0.0579335 0.0449144 0.0130634"/>
              <joint name="fr3_joint5" range="-2.8065 2.8065" actuatorfrcrange="-12 12"
                     armature="0.074" frictionloss="0.763"/>
              <geom type="capsule" fromto="0 0 -0.2 0 0 -0.02" size="0.045"/>
              <body name="fr3_link6" quat="1 1 0 0">
                <inertial pos="0.0597131 -0.0410295 -0.0101693" quat="0.621301 0.552665 0.510011 0.220081"
                          mass="1.81704" diaginertia="0.0175039 0.0161123 0.00193529"/>
                <joint name="fr3_joint6" range="0.5445 4.5169" actuatorfrcrange="-12 12"
                       armature="0.074" frictionloss="0.44"/>
                <geom type="capsule" fromto="0 0 0 0.088 0 0" size="0.04"/>
                <body name="fr3_link7" pos="0.088 0 0" quat="1 1 0 0">
                  <inertial pos="0.00452258 0.00862619 -0.0161633" quat="0.727579 0.0978688 -0.24906 0.63168"
                            mass="0.627143" diaginertia="0.000223836 0.000223642 5.64132e-07"/>
                  <joint name="fr3_joint7" range="-3.0159 3.0159" actuatorfrcrange="-12 12"
                         armature="0.074" frictionloss="0.248"/>
                  <geom type="cylinder" fromto="0 0 -0.03 0 0 0.1" size="0.04"/>
                  <!-- the Franka Hand at the flange (0.107 m along Z_7, -45 deg about Z) -->
                  <body name="hand" pos="0 0 0.107" quat="0.9238795 0 0 -0.3826834">
                    <inertial mass="0.73" pos="-0.01 0 0.03" diaginertia="0.001 0.0025 0.0017"/>
                    <geom type="box" pos="0 0 0.03" size="0.03 0.1 0.03" rgba="0.3 0.3 0.3 1"/>
                    <!-- both fingers welded 2 cm either side of the hand's Z (2 x 0.015 kg) -->
                    <body name="fingers" pos="0 0 0.0584">
                      <inertial mass="0.03" pos="0 0 0" diaginertia="1.675e-5 4.75e-6 1.35e-5"/>
                    </body>
                    <!-- the tool centre point = sensor frame E. The inertial is a placeholder
                         the simulator overwrites with the held object's. -->
                    <body name="object" pos="0 0 0.1034">
                      <inertial pos="0 0 0" mass="0.001" diaginertia="1e-6 1e-6 1e-6"/>
                      <site name="E" pos="0 0 0" size="0.012" rgba="1 0 0 1"/>
                      <site name="B" pos="0 0 0" size="0.01" rgba="0 0 1 1"/>
                      <site name="G" pos="0 0 0" size="0.01" rgba="0 0.7 0 1"/>
                      <site name="H" pos="0 0 0" size="0.01" rgba="1 0 1 1"/>
                    </body>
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
    <motor name="motor1" joint="fr3_joint1" ctrlrange="-87 87"/>
    <motor name="motor2" joint="fr3_joint2" ctrlrange="-87 87"/>
    <motor name="motor3" joint="fr3_joint3" ctrlrange="-87 87"/>
    <motor name="motor4" joint="fr3_joint4" ctrlrange="-87 87"/>
    <motor name="motor5" joint="fr3_joint5" ctrlrange="-12 12"/>
    <motor name="motor6" joint="fr3_joint6" ctrlrange="-12 12"/>
    <motor name="motor7" joint="fr3_joint7" ctrlrange="-12 12"/>
  </actuator>

  <sensor>
    <force name="ft_force" site="E"/>
    <torque name="ft_torque" site="E"/>
  </sensor>

  <custom>
    <!-- the supervisor's safe stop (odv.safety): every joint decelerates within the FR3's joint
         acceleration and jerk limits, Franka's FCI documentation, "Robot and interface
         specifications", section "Limits for Franka Research 3" (rad/s^2, rad/s^3) -->
    <numeric name="odv_stop_joint_accel" data="10 10 10 10 10 10 10"/>
    <numeric name="odv_stop_joint_jerk" data="5000 5000 5000 5000 5000 5000 5000"/>
    <!-- the supervisor's joint speed limits: the FR3's, the same section (rad/s) -->
    <numeric name="odv_joint_speed_max" data="2.62 2.62 2.62 2.62 5.26 4.18 5.26"/>
  </custom>

  <keyframe>
    <!-- Franka's "ready" pose -->
    <key name="home" qpos="0 -0.7853982 0 -2.3561945 0 1.5707963 0.7853982"/>
  </keyframe>
</mujoco>
