<!--
  safefall's exoskeleton humanoid (thesis Table 4.1, shared/notes/reference-facts.md).

  Geometry: MuJoCo's humanoid with ankles (21 hinges; Apache-2.0, DeepMind), re-rooted at the
  pelvis so the free joint sits where the exoskeleton's trunk is. The left arm uses the mirrored
  axes of the classic humanoid, so shoulder ranges read -85..60 (right) and -60..85 (left).

  Joint roles (what safefall/model.py groups them by):
    actuated (8 motors, gear = peak torque, ctrl in [-1, 1]):
      hip_x (ab/adduction, 100 Nm), hip_y (flexion/extension, 70 Nm), knee (70 Nm),
      ankle_y (flexion/extension, 100 Nm), both legs.
    co-contracted (abdomen x/y/z, shoulder1/2, elbow): 75 Nm/rad, 2.5 Nms/rad; the spring
      reference (qpos_spring) is set to the initial pose at every reset by the environment.
    passive: hip_z (10 Nm/rad, 5 Nms/rad), ankle_x (1 Nm/rad).

  Contacts: the floor has condim 3 (friction), body geoms condim 1, so a floor contact has
  friction and a self contact does not. Each shin carries a 0.07 m sphere at the knee joint
  (Table 2's "knee"); the torso carries the upper-waist capsule "uwaist".

  Joint range ends are stiff (solreflimit .005 1, solimplimit .95 .99 .001): a motor at full torque
  holds a joint within 1 deg of its range end. The head carries an accelerometer at its centre
  (HIC15, peak head acceleration).

  Timestep, solver settings, contact and joint-limit softness in this file are defaults; safefall.model.load_model
  overrides them from the configuration (conf/env/fall.yaml).
-->
<mujoco model="safefall_exo_humanoid">
  <compiler angle="degree" inertiafromgeom="true"/>
  <option timestep="0.005" iterations="50" solver="Newton" cone="pyramidal" integrator="Euler"/>

  <visual>
    <map force="0.1" zfar="30"/>
    <rgba haze="0.15 0.25 0.35 1"/>
    <global offwidth="1280" offheight="720" elevation="-15" azimuth="120"/>
  </visual>

  <statistic center="0 0 0.7" extent="2"/>

  <asset>
    <texture type="skybox" builtin="gradient" rgb1=".4 .6 .8" rgb2="0 0 0" width="32" height="512"/>
    <texture name="grid" type="2d" builtin="checker" width="512" height="512" rgb1=".1 .2 .3" rgb2=".2 .3 .4"/>
    <material name="grid" texture="grid" texrepeat="2 2" texuniform="true" reflectance=".2"/>
    <material name="body" rgba="0.8 0.6 0.4 1"/>
    <material name="exo" rgba="0.25 0.3 0.35 1"/>
    <material name="knee" rgba="0.9 0.4 0.2 1"/>
  </asset>

  <default>
    <motor ctrlrange="-1 1" ctrllimited="true"/>
    <site size="0.015" rgba="0.2 0.9 0.2 1" group="4"/>
    <default class="body">
      <geom type="capsule" condim="1" material="body" contype="1" conaffinity="1"/>
      <default class="exo">
        <geom material="exo"/>
      </default>
      <joint type="hinge" damping="1" stiffness="1" armature=".01" limited="true" solreflimit=".005 1" solimplimit=".95 .99 .001"/>
      <default class="cocontracted">
        <joint stiffness="75" damping="2.5"/>
      </default>
      <default class="hip">
        <joint damping="5" stiffness="10"/>
      </default>
    </default>
  </default>

  <worldbody>
    <geom name="floor" size="0 0 .05" type="plane" material="grid" condim="3"/>
    <light name="spotlight" mode="targetbodycom" target="pelvis" diffuse=".8 .8 .8" specular="0.3 0.3 0.3" pos="0 -6 4" cutoff="30"/>
    <camera name="side" pos="0 -3.2 1.0" xyaxes="1 0 0 0 0.3 1" mode="trackcom"/>
    <camera name="front" pos="3.2 0 1.0" xyaxes="0 1 0 -0.3 0 1" mode="trackcom"/>

    <body name="pelvis" pos="0 0 0.87" childclass="body">
      <freejoint name="root"/>
      <light name="top" pos="0 0 2" mode="trackcom"/>
      <geom name="butt" class="exo" fromto="-.02 -.07 0 -.02 .07 0" size=".09"/>
      <site name="imu_pelvis" pos="-.11 0 .04"/>

      <body name="waist_lower" pos="0 0 .165">
        <joint name="abdomen_x" class="cocontracted" pos="0 0 -.065" axis="1 0 0" range="-35 35"/>
        <geom name="waist_lower" fromto="0 -.06 0 0 .06 0" size=".06"/>

        <body name="torso" pos=".01 0 .26">
          <joint name="abdomen_y" class="cocontracted" pos="-.01 0 -.195" axis="0 1 0" range="-30 75"/>
          <joint name="abdomen_z" class="cocontracted" pos="-.01 0 -.195" axis="0 0 1" range="-45 45"/>
          <geom name="torso" fromto="0 -.07 0 0 .07 0" size=".07"/>
          <geom name="uwaist" fromto="-.01 -.06 -.12 -.01 .06 -.12" size=".06"/>
          <site name="imu_torso" pos="-.07 0 0"/>
          <body name="head" pos="0 0 .19">
            <geom name="head" type="sphere" size=".09"/>
            <site name="head_centre" pos="0 0 0"/>
          </body>

          <body name="upper_arm_right" pos="0 -.17 .06">
            <joint name="shoulder1_right" class="cocontracted" axis="2 1 1" range="-85 60"/>
            <joint name="shoulder2_right" class="cocontracted" axis="0 -1 1" range="-85 60"/>
            <geom name="upper_arm_right" fromto="0 0 0 .16 -.16 -.16" size=".04"/>
            <body name="lower_arm_right" pos=".18 -.18 -.18">
              <joint name="elbow_right" class="cocontracted" axis="0 -1 1" range="-90 50"/>
              <geom name="lower_arm_right" fromto=".01 .01 .01 .17 .17 .17" size=".031"/>
              <site name="imu_lower_arm_right" pos=".15 .15 .15"/>
              <body name="hand_right" pos=".18 .18 .18">
                <geom name="hand_right" type="sphere" size=".04"/>
              </body>
            </body>
          </body>

          <body name="upper_arm_left" pos="0 .17 .06">
            <joint name="shoulder1_left" class="cocontracted" axis="2 -1 1" range="-60 85"/>
            <joint name="shoulder2_left" class="cocontracted" axis="0 1 1" range="-60 85"/>
            <geom name="upper_arm_left" fromto="0 0 0 .16 .16 -.16" size=".04"/>
            <body name="lower_arm_left" pos=".18 .18 -.18">
              <joint name="elbow_left" class="cocontracted" axis="0 -1 -1" range="-90 50"/>
              <geom name="lower_arm_left" fromto=".01 -.01 .01 .17 -.17 .17" size=".031"/>
              <site name="imu_lower_arm_left" pos=".15 -.15 .15"/>
              <body name="hand_left" pos=".18 -.18 .18">
                <geom name="hand_left" type="sphere" size=".04"/>
              </body>
            </body>
          </body>
        </body>
      </body>

      <body name="thigh_right" pos="0 -.1 -.04">
        <joint name="hip_x_right" class="hip" axis="1 0 0" range="-25 5"/>
        <joint name="hip_z_right" class="hip" axis="0 0 1" range="-60 35"/>
        <joint name="hip_y_right" class="hip" axis="0 1 0" range="-120 20" stiffness="20"/>
        <geom name="thigh_right" class="exo" fromto="0 0 0 0 .01 -.34" size=".06"/>
        <body name="shin_right" pos="0 .01 -.4">
          <joint name="knee_right" pos="0 0 .02" axis="0 -1 0" range="-160 -2"/>
          <geom name="knee_right" class="exo" type="sphere" pos="0 0 .02" size=".07" material="knee"/>
          <geom name="shin_right" class="exo" fromto="0 0 0 0 0 -.3" size=".049"/>
          <site name="imu_shin_right" pos=".05 0 -.15"/>
          <body name="foot_right" pos="0 0 -.39">
            <joint name="ankle_y_right" pos="0 0 .08" axis="0 1 0" range="-50 50" stiffness="4"/>
            <joint name="ankle_x_right" pos="0 0 .04" axis="1 0 .5" range="-50 50" stiffness="1"/>
            <geom name="foot1_right" class="exo" fromto="-.07 -.01 0 .14 -.03 0" size=".027"/>
            <geom name="foot2_right" class="exo" fromto="-.07 .01 0 .14 .03 0" size=".027"/>
          </body>
        </body>
      </body>

      <body name="thigh_left" pos="0 .1 -.04">
        <joint name="hip_x_left" class="hip" axis="-1 0 0" range="-25 5"/>
        <joint name="hip_z_left" class="hip" axis="0 0 -1" range="-60 35"/>
        <joint name="hip_y_left" class="hip" axis="0 1 0" range="-120 20" stiffness="20"/>
        <geom name="thigh_left" class="exo" fromto="0 0 0 0 -.01 -.34" size=".06"/>
        <body name="shin_left" pos="0 -.01 -.4">
          <joint name="knee_left" pos="0 0 .02" axis="0 -1 0" range="-160 -2"/>
          <geom name="knee_left" class="exo" type="sphere" pos="0 0 .02" size=".07" material="knee"/>
          <geom name="shin_left" class="exo" fromto="0 0 0 0 0 -.3" size=".049"/>
          <site name="imu_shin_left" pos=".05 0 -.15"/>
          <body name="foot_left" pos="0 0 -.39">
            <joint name="ankle_y_left" pos="0 0 .08" axis="0 1 0" range="-50 50" stiffness="4"/>
            <joint name="ankle_x_left" pos="0 0 .04" axis="-1 0 -.5" range="-50 50" stiffness="1"/>
            <geom name="foot1_left" class="exo" fromto="-.07 .01 0 .14 .03 0" size=".027"/>
            <geom name="foot2_left" class="exo" fromto="-.07 -.01 0 .14 -.03 0" size=".027"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <exclude body1="waist_lower" body2="thigh_right"/>
    <exclude body1="waist_lower" body2="thigh_left"/>
    <exclude body1="thigh_right" body2="thigh_left"/>
  </contact>

  <actuator>
    <motor name="hip_x_right"   joint="hip_x_right"   gear="100"/>
    <motor name="hip_y_right"   joint="hip_y_right"   gear="70"/>
    <motor name="knee_right"    joint="knee_right"    gear="70"/>
    <motor name="ankle_y_right" joint="ankle_y_right" gear="100"/>
    <motor name="hip_x_left"    joint="hip_x_left"    gear="100"/>
    <motor name="hip_y_left"    joint="hip_y_left"    gear="70"/>
    <motor name="knee_left"     joint="knee_left"     gear="70"/>
    <motor name="ankle_y_left"  joint="ankle_y_left"  gear="100"/>
  </actuator>

  <sensor>
    <accelerometer name="accel_head" site="head_centre"/>
    <accelerometer name="accel_pelvis" site="imu_pelvis"/>
    <accelerometer name="accel_torso" site="imu_torso"/>
    <accelerometer name="accel_shin_right" site="imu_shin_right"/>
    <accelerometer name="accel_shin_left" site="imu_shin_left"/>
    <accelerometer name="accel_lower_arm_right" site="imu_lower_arm_right"/>
    <accelerometer name="accel_lower_arm_left" site="imu_lower_arm_left"/>
    <gyro name="gyro_pelvis" site="imu_pelvis"/>
    <gyro name="gyro_torso" site="imu_torso"/>
    <gyro name="gyro_shin_right" site="imu_shin_right"/>
    <gyro name="gyro_shin_left" site="imu_shin_left"/>
    <gyro name="gyro_lower_arm_right" site="imu_lower_arm_right"/>
    <gyro name="gyro_lower_arm_left" site="imu_lower_arm_left"/>
    <velocimeter name="vel_pelvis" site="imu_pelvis"/>
    <velocimeter name="vel_torso" site="imu_torso"/>
    <velocimeter name="vel_shin_right" site="imu_shin_right"/>
    <velocimeter name="vel_shin_left" site="imu_shin_left"/>
    <velocimeter name="vel_lower_arm_right" site="imu_lower_arm_right"/>
    <velocimeter name="vel_lower_arm_left" site="imu_lower_arm_left"/>
  </sensor>
</mujoco>
