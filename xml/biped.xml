<!--
  mjx_gait bundled robot: a KHR-2HV-like 10-servo hobby biped (docs/model.md).

  Frame: z up, the robot faces +Y, its right is +X (so Y_d is the paper's
  walking distance and X_d the sideways drift).  Units: m, kg, s, rad.

  Lengths are the Kondo KHR-2HV's public dimensions (Webots model) scaled by
  0.9686 so that the hip-roll axes stand 215.9 mm above the soles (paper Tab. 3):
    hip-roll axes apart   46.0 mm -> 44.56 mm (x = +-22.28 mm)
    hip roll -> hip pitch 45.0 mm -> 43.587 mm
    thigh                 59.0 mm -> 57.147 mm
    shank                 58.3 mm -> 56.469 mm
    ankle pitch -> roll   44.2 mm -> 42.812 mm
    ankle roll -> sole    16.4 mm -> 15.885 mm       (sum 215.900 mm)
    foot             100 x 61 mm -> 96.86 x 59.08 mm, 10 mm thick, centred 8 mm
                                    outboard of the leg axis (an assumption: the
                                    feet would overlap if centred under 46 mm hips)
  Masses (kg, KHR-2HV Webots model, not scaled): torso+head+arms 0.870; per leg
  hip link 0.020 and ankle link 0.020 (assumed, "small links"), thigh 0.096,
  shank 0.170, foot 0.090.  Total 1.662 kg.

  Servos: Kondo KRS-788HV, stall torque 0.98 N m, no-load speed 0.14 s/60 deg
  (7.48 rad/s).  Position actuators: kp = 18.7 N m/rad (stall torque reached at
  3 deg of error, a modelling choice), force limited to +-0.98 N m; joint damping
  0.131 N m s/rad = stall torque / no-load speed (the motor's torque-speed line);
  armature 0.001 kg m^2 (reflected rotor inertia, assumed).

  Contacts: only the feet and the torso touch the floor (contype/conaffinity).
  The floor has priority 1, so its friction, solref and solimp are the contact's.
  Its friction[0] and its damping solref[1] are overwritten by
  mjx_gait.load_model / the evaluator from the requested friction and restitution
  (direct solref: -stiffness, -damping; see mjx_gait/floor.py).
-->
<mujoco model="khr2hv_like_biped">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="Euler" cone="elliptic" solver="Newton"
          iterations="20" ls_iterations="8" tolerance="1e-10">
    <flag eulerdamp="enable"/>
  </option>

  <default>
    <joint damping="0.131" armature="0.001"/>
    <position kp="18.7" forcerange="-0.98 0.98"/>
    <geom contype="0" conaffinity="0" rgba="0.75 0.75 0.8 1"/>
    <default class="link">
      <geom type="capsule" size="0.008"/>
    </default>
    <default class="collide">
      <geom condim="3"/>
    </default>
    <!-- The floor contact: every pair below uses these values; friction[0:2] and the
         damping solref[1] are overwritten from the requested friction and restitution. -->
    <pair condim="3" friction="0.1 0.1 0.005 0.0001 0.0001" solref="-40000 -283"
          solreffriction="-40000 -1500" solimp="0.0001 0.95 0.0003 0.5 2"/>
  </default>

  <worldbody>
    <light pos="0 -0.4 1.2" dir="0 0.3 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" priority="1" condim="3"
          friction="0.1 0.005 0.0001" rgba="0.35 0.4 0.45 1"/>

    <body name="pelvis" pos="0 0 0.2159">
      <freejoint name="root"/>
      <geom name="torso" class="collide" type="box" size="0.05 0.03 0.07" pos="0 0 0.075" mass="0.87"/>

      <!-- right leg: +x -->
      <body name="r_hip" pos="0.02228 0 0">
        <joint name="r_hip_roll" axis="0 1 0"/>
        <geom class="link" fromto="0 0 0 0 0 -0.043587" mass="0.02"/>
        <body name="r_thigh" pos="0 0 -0.043587">
          <joint name="r_hip_pitch" axis="1 0 0"/>
          <geom class="link" fromto="0 0 0 0 0 -0.057147" mass="0.096"/>
          <body name="r_shank" pos="0 0 -0.057147">
            <joint name="r_knee" axis="-1 0 0"/>
            <geom class="link" fromto="0 0 0 0 0 -0.056469" mass="0.17"/>
            <body name="r_ankle" pos="0 0 -0.056469">
              <joint name="r_ankle_pitch" axis="1 0 0"/>
              <geom class="link" fromto="0 0 0 0 0 -0.042812" mass="0.02"/>
              <body name="r_foot" pos="0 0 -0.042812">
                <joint name="r_ankle_roll" axis="0 1 0"/>
                <geom name="r_sole" class="collide" type="box" size="0.02954 0.04843 0.005"
                      pos="0.008 0 -0.010885" mass="0.09"/>
              </body>
            </body>
          </body>
        </body>
      </body>

      <!-- left leg: -x -->
      <body name="l_hip" pos="-0.02228 0 0">
        <joint name="l_hip_roll" axis="0 1 0"/>
        <geom class="link" fromto="0 0 0 0 0 -0.043587" mass="0.02"/>
        <body name="l_thigh" pos="0 0 -0.043587">
          <joint name="l_hip_pitch" axis="1 0 0"/>
          <geom class="link" fromto="0 0 0 0 0 -0.057147" mass="0.096"/>
          <body name="l_shank" pos="0 0 -0.057147">
            <joint name="l_knee" axis="-1 0 0"/>
            <geom class="link" fromto="0 0 0 0 0 -0.056469" mass="0.17"/>
            <body name="l_ankle" pos="0 0 -0.056469">
              <joint name="l_ankle_pitch" axis="1 0 0"/>
              <geom class="link" fromto="0 0 0 0 0 -0.042812" mass="0.02"/>
              <body name="l_foot" pos="0 0 -0.042812">
                <joint name="l_ankle_roll" axis="0 1 0"/>
                <geom name="l_sole" class="collide" type="box" size="0.02954 0.04843 0.005"
                      pos="-0.008 0 -0.010885" mass="0.09"/>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <!-- Only these pairs collide (all geoms have contype = conaffinity = 0). -->
  <contact>
    <pair name="floor_r_sole" geom1="floor" geom2="r_sole"/>
    <pair name="floor_l_sole" geom1="floor" geom2="l_sole"/>
    <pair name="floor_torso" geom1="floor" geom2="torso"/>
  </contact>

  <!-- Actuator order is the package's servo order (mjx_gait.model.ACTUATORS). -->
  <actuator>
    <position name="r_hip_roll" joint="r_hip_roll"/>
    <position name="r_hip_pitch" joint="r_hip_pitch"/>
    <position name="r_knee" joint="r_knee"/>
    <position name="r_ankle_pitch" joint="r_ankle_pitch"/>
    <position name="r_ankle_roll" joint="r_ankle_roll"/>
    <position name="l_hip_roll" joint="l_hip_roll"/>
    <position name="l_hip_pitch" joint="l_hip_pitch"/>
    <position name="l_knee" joint="l_knee"/>
    <position name="l_ankle_pitch" joint="l_ankle_pitch"/>
    <position name="l_ankle_roll" joint="l_ankle_roll"/>
  </actuator>
</mujoco>
