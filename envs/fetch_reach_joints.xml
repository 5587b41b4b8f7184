<!--
  FetchReachJoints for MJX (written for mjx_starts; no public model or mesh reused).

  A Fetch-like arm with the 4 joints the agent controls: shoulder pan (z), shoulder lift (y),
  elbow flex (y), wrist flex (y). The roll joints of the real 7-DoF arm are left out (frozen at
  zero), so the arm moves in a vertical plane that the pan joint turns. Link lengths of the real
  robot: 0.117 m forward and 0.06 m up from pan to lift, 0.352 m lift to elbow (upper arm + roll
  link), 0.3215 m elbow to wrist flex (forearm + roll link), 0.305 m wrist flex to the gripper
  site (wrist roll link + gripper). Joint ranges are the real arm's (radians).

  Physics: 4 hinge DoFs driven by position servos (kp 5000, damping 140, armature 1 kg m^2,
  which dominates the light links' inertia, so each joint behaves like the slide servos of
  fetch_reach.xml: ~80 % of a commanded step within one 40 ms env step). Gravity is off (the
  real Fetch is gravity compensated), constraints are off (no contacts, no joint limits: the
  env clips the servo targets to the joint ranges instead), so the solver never runs.
  Timestep 0.01 s, 4 Euler substeps per env step (0.04 s, as Gym's FetchReach).
-->
<mujoco model="fetch_reach_joints">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.01" integrator="Euler" gravity="0 0 0" iterations="1" ls_iterations="1">
    <flag constraint="disable" contact="disable" gravity="disable"/>
  </option>

  <default>
    <geom contype="0" conaffinity="0" condim="1" density="50"/>
    <joint type="hinge" armature="1" damping="140"/>
    <position kp="5000"/>
  </default>

  <visual>
    <global offwidth="640" offheight="480"/>
  </visual>

  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" diffuse="0.8 0.8 0.8"/>
    <light pos="1.5 1.0 2.0" dir="-0.6 -0.4 -0.7" diffuse="0.4 0.4 0.4"/>
    <geom name="floor" type="plane" size="3 3 0.1" rgba="0.75 0.78 0.8 1"/>
    <camera name="side" pos="1.0 -2.2 1.2" xyaxes="1 0.45 0 -0.12 0.27 0.95"/>

    <!-- table (visual only), base and torso (static) -->
    <geom name="table" type="box" pos="0.65 0 0.2" size="0.35 0.6 0.2" rgba="0.55 0.4 0.3 1"/>
    <geom name="base" type="cylinder" pos="-0.25 0 0.18" size="0.28 0.18" rgba="0.35 0.35 0.38 1"/>
    <geom name="torso" type="box" pos="-0.2 0 0.7" size="0.12 0.17 0.4" rgba="0.85 0.85 0.85 1"/>

    <!-- goal marker, moved by the env through mocap_pos -->
    <body name="target" mocap="true" pos="0.5 0 0.5">
      <geom name="target" type="sphere" size="0.05" rgba="1 0.1 0.1 0.35"/>
      <site name="target" size="0.01" rgba="1 0 0 1"/>
    </body>

    <body name="shoulder_pan" pos="0 0 1.1">
      <joint name="shoulder_pan" axis="0 0 1" range="-1.6056 1.6056"/>
      <geom type="cylinder" fromto="0 0 -0.05 0 0 0.05" size="0.07" rgba="0.2 0.35 0.7 1"/>
      <geom type="capsule" fromto="0 0 0.03 0.117 0 0.06" size="0.05" rgba="0.85 0.85 0.85 1"/>
      <body name="shoulder_lift" pos="0.117 0 0.06">
        <joint name="shoulder_lift" axis="0 1 0" range="-1.221 1.518"/>
        <geom type="capsule" fromto="0 0 0 0.352 0 0" size="0.055" rgba="0.2 0.35 0.7 1"/>
        <body name="elbow_flex" pos="0.352 0 0">
          <joint name="elbow_flex" axis="0 1 0" range="-2.251 2.251"/>
          <geom type="capsule" fromto="0 0 0 0.3215 0 0" size="0.05" rgba="0.85 0.85 0.85 1"/>
          <body name="wrist_flex" pos="0.3215 0 0">
            <joint name="wrist_flex" axis="0 1 0" range="-2.16 2.16"/>
            <geom type="capsule" fromto="0 0 0 0.26 0 0" size="0.045" rgba="0.2 0.35 0.7 1"/>
            <geom name="palm" type="box" pos="0.27 0 0" size="0.015 0.06 0.03" rgba="0.3 0.3 0.3 1"/>
            <geom type="box" pos="0.295 0.03 0" size="0.025 0.007 0.015" rgba="0.5 0.5 0.5 1"/>
            <geom type="box" pos="0.295 -0.03 0" size="0.025 0.007 0.015" rgba="0.5 0.5 0.5 1"/>
            <site name="grip" pos="0.305 0 0" size="0.012" rgba="0 1 0 1"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position name="shoulder_pan" joint="shoulder_pan" ctrlrange="-1.6056 1.6056"/>
    <position name="shoulder_lift" joint="shoulder_lift" ctrlrange="-1.221 1.518"/>
    <position name="elbow_flex" joint="elbow_flex" ctrlrange="-2.251 2.251"/>
    <position name="wrist_flex" joint="wrist_flex" ctrlrange="-2.16 2.16"/>
  </actuator>

  <!-- the fixed initial pose: upper arm 23 deg down, forearm and gripper pointing down over the table -->
  <keyframe>
    <key name="start" qpos="0 0.4 0.8 0.6" ctrl="0 0.4 0.8 0.6"/>
  </keyframe>
</mujoco>
