<!--
  ROBOTIS OP3 for gesture-robot (torso fixed to the world, standing on its legs).

  Every joint's origin, axis and name is ROBOTIS's (ROBOTIS-GIT/ROBOTIS-OP3-Common,
  robotis_op3_description/_urdf/robotis_op3.structure.*.xacro); frames are the URDF's: X forward,
  Y to the robot's left, Z up, the zero pose arms straight out sideways. Geometry is simple shapes
  sized to those origins (no meshes). Joint ranges: robots/limits/op3.toml (the URDF's +-0.6 pi);
  every number's source: sim/README.md.
-->
<mujoco model="robotis_op3">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast"/>

  <visual>
    <quality shadowsize="1024" offsamples="0"/>
    <global offwidth="640" offheight="480" azimuth="160" elevation="-15"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.45 0.45 0.45" specular="0.05 0.05 0.05"/>
    <rgba haze="0.85 0.88 0.92 1"/>
  </visual>

  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.93 0.95 0.98" rgb2="0.62 0.70 0.80" width="256" height="256"/>
    <texture name="floor" type="2d" builtin="checker" rgb1="0.80 0.82 0.85" rgb2="0.70 0.72 0.76" width="256" height="256" mark="edge" markrgb="0.6 0.62 0.66"/>
    <material name="floor" texture="floor" texrepeat="8 8"/>
    <material name="shell" rgba="0.22 0.23 0.25 1" specular="0.4" shininess="0.5"/>
    <material name="accent" rgba="0.85 0.86 0.88 1" specular="0.3" shininess="0.4"/>
    <material name="joint_grey" rgba="0.45 0.47 0.50 1" specular="0.2"/>
    <material name="eye" rgba="0.20 0.65 1.00 1" emission="0.6"/>
  </asset>

  <default>
    <default class="op3">
      <!-- MuJoCo Menagerie robotis_op3/op3.xml default class: joint and position-servo figures. -->
      <joint damping="1.084" armature="0.045" frictionloss="0.03" range="-1.885 1.885"/>
      <position kp="21.1" forcerange="-5 5" ctrlrange="-1.885 1.885"/>
      <geom contype="0" conaffinity="0" material="shell" mass="0.05"/>
      <site size="0.006" rgba="1 0 0 0" group="4"/>
      <default class="accent"><geom material="accent"/></default>
      <default class="servo"><geom material="joint_grey"/></default>
    </default>
  </default>

  <worldbody>
    <light name="key" pos="1.2 -0.8 1.8" dir="-0.55 0.35 -0.75" diffuse="0.65 0.65 0.62" specular="0.2 0.2 0.2" castshadow="false"/>
    <light name="fill" pos="0.8 1.0 1.2" dir="-0.5 -0.6 -0.5" diffuse="0.25 0.26 0.30" specular="0 0 0" castshadow="false"/>
    <geom name="floor" type="plane" size="2 2 0.05" material="floor" contype="0" conaffinity="0"/>
    <camera name="front" pos="1.05 0 0.34" xyaxes="0 1 0 -0.12 0 0.993" fovy="42"/>
    <camera name="three_quarter" pos="0.80 0.68 0.42" xyaxes="-0.652 0.758 0 -0.141 -0.121 0.983" fovy="42"/>

    <!-- Body: 0.275 m above the floor with straight legs (hip 28.5 + thigh 110.15 + shin 110 + foot 26.5 mm). -->
    <body name="body_link" pos="0 0 0.275" childclass="op3">
      <!-- Mass and centre of mass: Menagerie op3.xml body_link inertial (1.34928 kg at -0.015, 0, 0.066). -->
      <inertial pos="-0.01501 0.00013 0.06582" mass="1.34928" diaginertia="0.00341 0.00317 0.00297"/>
      <geom name="chest" type="box" size="0.045 0.06 0.065" pos="-0.015 0 0.07"/>
      <geom name="chest_plate" class="accent" type="box" size="0.004 0.04 0.04" pos="0.031 0 0.08"/>
      <geom name="hips" class="servo" type="box" size="0.035 0.055 0.012" pos="-0.01 0 0.0"/>

      <!-- Head (robotis_op3.structure.head.xacro): pan at (-0.001, 0, 0.1365), tilt at (0.010, 0.019, 0.0285). -->
      <body name="head_pan_link" pos="-0.001 0 0.1365">
        <joint name="head_pan" axis="0 0 1"/>
        <geom class="servo" type="cylinder" fromto="0 0 -0.004 0 0 0.016" size="0.015"/>
        <body name="head_tilt_link" pos="0.010 0.019 0.0285">
          <joint name="head_tilt" axis="0 -1 0"/>
          <geom name="skull" type="box" size="0.038 0.046 0.036" pos="0.0 -0.019 0.03"/>
          <geom name="visor" class="accent" type="box" size="0.006 0.036 0.014" pos="0.036 -0.019 0.04"/>
          <!-- Camera: the URDF's cam joint at (0.01425, -0.019, 0.04975). -->
          <geom name="cam" type="sphere" size="0.008" pos="0.042 -0.019 0.05" material="eye"/>
        </body>
      </body>

      <!-- Left arm (robotis_op3.structure.larm.xacro): shoulder pitch at (-0.001, +0.060, 0.111). -->
      <body name="l_sho_pitch_link" pos="-0.001 0.06 0.111">
        <joint name="l_sho_pitch" axis="0 1 0"/>
        <geom class="servo" type="cylinder" fromto="0 0 0 0 0.02 0" size="0.016"/>
        <body name="l_sho_roll_link" pos="0.019 0.0285 -0.010">
          <joint name="l_sho_roll" axis="-1 0 0"/>
          <site name="left_arm_shoulder" pos="0 0 0"/>
          <!-- Upper arm 90.4 mm along the arm (l_el origin 0, 0.0904, -0.0001): straight out sideways at zero. -->
          <geom type="capsule" fromto="-0.019 0.012 0 -0.019 0.075 0" size="0.02"/>
          <body name="l_el_link" pos="0 0.0904 -0.0001">
            <joint name="l_el" axis="1 0 0"/>
            <site name="left_arm_elbow" pos="0 0 0"/>
            <geom class="servo" type="cylinder" fromto="-0.034 0 0 -0.004 0 0" size="0.016"/>
            <!-- Forearm: parallel to the upper arm (straight at l_el = 0) on the line of both links' centres of
                 mass, x -0.019, z 0.0038 (Menagerie op3.xml inertials: l_sho_roll_link -0.01844, l_el_link -0.019,
                 0.07033, 0.0038), from the elbow's axis to twice the centre of mass's distance (an estimate of
                 the hand's end: ROBOTIS publishes no hand length). -->
            <geom type="capsule" fromto="-0.019 0.012 0.0038 -0.019 0.13 0.0038" size="0.017"/>
            <site name="left_arm_forearm" pos="-0.019 0 0.0038"/>
            <site name="left_arm_wrist" pos="-0.019 0.1407 0.0038"/>
          </body>
        </body>
      </body>

      <!-- Right arm (robotis_op3.structure.rarm.xacro): shoulder pitch at (-0.001, -0.060, 0.111). -->
      <body name="r_sho_pitch_link" pos="-0.001 -0.06 0.111">
        <joint name="r_sho_pitch" axis="0 -1 0"/>
        <geom class="servo" type="cylinder" fromto="0 0 0 0 -0.02 0" size="0.016"/>
        <body name="r_sho_roll_link" pos="0.019 -0.0285 -0.010">
          <joint name="r_sho_roll" axis="-1 0 0"/>
          <site name="right_arm_shoulder" pos="0 0 0"/>
          <!-- Upper arm 90.4 mm along the arm (l_el origin 0, 0.0904, -0.0001): straight out sideways at zero. -->
          <geom type="capsule" fromto="-0.019 -0.012 0 -0.019 -0.075 0" size="0.02"/>
          <body name="r_el_link" pos="0 -0.0904 -0.0001">
            <joint name="r_el" axis="1 0 0"/>
            <site name="right_arm_elbow" pos="0 0 0"/>
            <geom class="servo" type="cylinder" fromto="-0.034 0 0 -0.004 0 0" size="0.016"/>
            <!-- Forearm: parallel to the upper arm (straight at l_el = 0) on the line of both links' centres of
                 mass, x -0.019, z 0.0038 (Menagerie op3.xml inertials: l_sho_roll_link -0.01844, l_el_link -0.019,
                 0.07033, 0.0038), from the elbow's axis to twice the centre of mass's distance (an estimate of
                 the hand's end: ROBOTIS publishes no hand length). -->
            <geom type="capsule" fromto="-0.019 -0.012 0.0038 -0.019 -0.13 0.0038" size="0.017"/>
            <site name="right_arm_forearm" pos="-0.019 0 0.0038"/>
            <site name="right_arm_wrist" pos="-0.019 -0.1407 0.0038"/>
          </body>
        </body>
      </body>

      <!-- Left leg (robotis_op3.structure.lleg.xacro): hip yaw at (0, +0.035, 0) of the body. -->
      <body name="l_hip_yaw_link" pos="0 0.035 0">
        <joint name="l_hip_yaw" axis="0 0 -1"/>
        <geom class="servo" type="box" size="0.016 0.012 0.012" pos="0 0 -0.012"/>
        <body name="l_hip_roll_link" pos="-0.024 0 -0.0285">
          <joint name="l_hip_roll" axis="-1 0 0"/>
          <geom class="servo" type="box" size="0.024 0.018 0.014" pos="0.024 0 0"/>
          <body name="l_hip_pitch_link" pos="0.0241 0.019 0">
            <joint name="l_hip_pitch" axis="0 1 0"/>
            <!-- Thigh 110.15 mm (l_knee origin). -->
            <geom type="capsule" fromto="0 -0.019 -0.015 0 -0.019 -0.095" size="0.022"/>
            <body name="l_knee_link" pos="0 0 -0.11015">
              <joint name="l_knee" axis="0 1 0"/>
              <!-- Shin 110 mm (l_ank_pitch origin). -->
              <geom type="capsule" fromto="0 -0.019 -0.01 0 -0.019 -0.095" size="0.02"/>
              <body name="l_ank_pitch_link" pos="0 0 -0.11">
                <joint name="l_ank_pitch" axis="0 -1 0"/>
                <geom class="servo" type="box" size="0.024 0.018 0.014" pos="-0.012 -0.019 0"/>
                <body name="l_ank_roll_link" pos="-0.0241 -0.019 0">
                  <joint name="l_ank_roll" axis="1 0 0"/>
                  <!-- Foot plate: MuJoCo Menagerie op3.xml foot box (0.0635 x 0.028 x 0.004 half sizes at 0.024, 0.013, -0.0265). -->
                  <geom class="accent" type="box" size="0.0635 0.035 0.004" pos="0.024 0.013 -0.0265"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>

      <!-- Right leg (robotis_op3.structure.rleg.xacro): hip yaw at (0, -0.035, 0) of the body. -->
      <body name="r_hip_yaw_link" pos="0 -0.035 0">
        <joint name="r_hip_yaw" axis="0 0 -1"/>
        <geom class="servo" type="box" size="0.016 0.012 0.012" pos="0 0 -0.012"/>
        <body name="r_hip_roll_link" pos="-0.024 0 -0.0285">
          <joint name="r_hip_roll" axis="-1 0 0"/>
          <geom class="servo" type="box" size="0.024 0.018 0.014" pos="0.024 0 0"/>
          <body name="r_hip_pitch_link" pos="0.0241 -0.019 0">
            <joint name="r_hip_pitch" axis="0 -1 0"/>
            <!-- Thigh 110.15 mm (l_knee origin). -->
            <geom type="capsule" fromto="0 0.019 -0.015 0 0.019 -0.095" size="0.022"/>
            <body name="r_knee_link" pos="0 0 -0.11015">
              <joint name="r_knee" axis="0 -1 0"/>
              <!-- Shin 110 mm (l_ank_pitch origin). -->
              <geom type="capsule" fromto="0 0.019 -0.01 0 0.019 -0.095" size="0.02"/>
              <body name="r_ank_pitch_link" pos="0 0 -0.11">
                <joint name="r_ank_pitch" axis="0 1 0"/>
                <geom class="servo" type="box" size="0.024 0.018 0.014" pos="-0.012 0.019 0"/>
                <body name="r_ank_roll_link" pos="-0.0241 0.019 0">
                  <joint name="r_ank_roll" axis="1 0 0"/>
                  <!-- Foot plate: MuJoCo Menagerie op3.xml foot box (0.0635 x 0.028 x 0.004 half sizes at 0.024, 0.013, -0.0265). -->
                  <geom class="accent" type="box" size="0.0635 0.035 0.004" pos="0.024 -0.013 -0.0265"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position class="op3" name="head_pan" joint="head_pan"/>
    <position class="op3" name="head_tilt" joint="head_tilt"/>
    <position class="op3" name="l_sho_pitch" joint="l_sho_pitch"/>
    <position class="op3" name="l_sho_roll" joint="l_sho_roll"/>
    <position class="op3" name="l_el" joint="l_el"/>
    <position class="op3" name="r_sho_pitch" joint="r_sho_pitch"/>
    <position class="op3" name="r_sho_roll" joint="r_sho_roll"/>
    <position class="op3" name="r_el" joint="r_el"/>
    <position class="op3" name="l_hip_yaw" joint="l_hip_yaw"/>
    <position class="op3" name="l_hip_roll" joint="l_hip_roll"/>
    <position class="op3" name="l_hip_pitch" joint="l_hip_pitch"/>
    <position class="op3" name="l_knee" joint="l_knee"/>
    <position class="op3" name="l_ank_pitch" joint="l_ank_pitch"/>
    <position class="op3" name="l_ank_roll" joint="l_ank_roll"/>
    <position class="op3" name="r_hip_yaw" joint="r_hip_yaw"/>
    <position class="op3" name="r_hip_roll" joint="r_hip_roll"/>
    <position class="op3" name="r_hip_pitch" joint="r_hip_pitch"/>
    <position class="op3" name="r_knee" joint="r_knee"/>
    <position class="op3" name="r_ank_pitch" joint="r_ank_pitch"/>
    <position class="op3" name="r_ank_roll" joint="r_ank_roll"/>
  </actuator>
</mujoco>
