<!--
  FetchReach for MJX (written for mjx_starts; no public model or mesh reused).

  Physics: the gripper is a 3-DoF Cartesian body (slide joints x, y, z) driven by position
  servos (kp 3500, damping 154: fitted to Gym's mocap-driven FetchReach-v4, see envs/fetch_reach.py);
  its fingers are rigid, as Gym's FetchReach blocks them. The Fetch arm itself (shoulder,
  upper arm, elbow, forearm, wrist; link lengths of the real robot: 0.117 m shoulder offset,
  0.352 m upper arm, 0.321 m forearm, 0.166 m wrist-to-gripper) is drawn as a static,
  non-colliding silhouette for rendering; it has no joints, so MJX integrates 5 DoFs only.
  Gravity is off (the real Fetch is gravity compensated), constraints are off (no contacts,
  no joint limits: the servo targets are clipped to the workspace instead), so the solver
  never runs. Timestep 0.01 s, 4 substeps per env step (0.04 s, as Gym's FetchReach). Everything but
  the floor and the lights sits in one frame that puts the gripper at Gym's initial gripper position
  (1.3418, 0.7491, 0.5347), so observations are in Gym's world coordinates.
-->
<mujoco model="fetch_reach">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.01" integrator="Euler" gravity="0 0 0" iterations="1" ls_iterations="1">
    <flag constraint="disable" contact="disable" gravity="disable"/>
  </option>

  <default>
    <geom contype="0" conaffinity="0" condim="1"/>
    <joint armature="0.01"/>
  </default>

  <visual>
    <global offwidth="640" offheight="480"/>
  </visual>

  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" diffuse="0.8 0.8 0.8"/>
    <light pos="1.5 1.0 2.0" dir="-0.6 -0.4 -0.7" diffuse="0.4 0.4 0.4"/>
    <geom name="floor" type="plane" size="3 3 0.1" rgba="0.75 0.78 0.8 1"/>
    <frame pos="1.3418 0.7491 0.0347">
    <camera name="side" pos="1.9 0.0 1.35" xyaxes="0 1 0 -0.45 0 0.89"/>

    <!-- table the gripper hovers above (visual only) -->
    <geom name="table" type="box" pos="0.15 0 0.2" size="0.35 0.45 0.2" rgba="0.55 0.4 0.3 1"/>

    <!-- static Fetch-like silhouette: base, torso, shoulder, upper arm, forearm, wrist -->
    <geom name="base" type="cylinder" pos="-0.75 0 0.18" size="0.28 0.18" rgba="0.35 0.35 0.38 1"/>
    <geom name="torso" type="box" pos="-0.8 0 0.7" size="0.12 0.17 0.35" rgba="0.85 0.85 0.85 1"/>
    <geom name="shoulder" type="capsule" fromto="-0.7 0 1.0 -0.583 0 1.0" size="0.07" rgba="0.2 0.35 0.7 1"/>
    <geom name="upper_arm" type="capsule" fromto="-0.583 0 1.0 -0.33 0 0.76" size="0.06" rgba="0.85 0.85 0.85 1"/>
    <geom name="forearm" type="capsule" fromto="-0.33 0 0.76 -0.166 0 0.5" size="0.055" rgba="0.2 0.35 0.7 1"/>

    <!-- goal marker, moved by the env through mocap_pos -->
    <body name="target" mocap="true" pos="0 0 0.5">
      <geom name="target" type="sphere" size="0.05" rgba="1 0.1 0.1 0.35"/>
      <site name="target" size="0.01" rgba="1 0 0 1"/>
    </body>

    <!-- the gripper: Cartesian slides, position servos (kp 3500, damping 154: overdamped, as Gym's mocap weld) -->
    <body name="gripper" pos="0 0 0.5">
      <joint name="grip_x" type="slide" axis="1 0 0" damping="154"/>
      <joint name="grip_y" type="slide" axis="0 1 0" damping="154"/>
      <joint name="grip_z" type="slide" axis="0 0 1" damping="154"/>
      <inertial pos="0 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>
      <geom name="wrist" type="capsule" fromto="-0.166 0 0 -0.05 0 0" size="0.045" rgba="0.85 0.85 0.85 1"/>
      <geom name="palm" type="box" pos="-0.03 0 0" size="0.02 0.06 0.03" rgba="0.3 0.3 0.3 1"/>
      <site name="grip" pos="0 0 0" size="0.012" rgba="0 1 0 1"/>
      <!-- fingers: rigid (Gym's FetchReach blocks its gripper) -->
      <geom name="finger_l" type="box" pos="0.02 0.03 0" size="0.03 0.007 0.015" rgba="0.5 0.5 0.5 1"/>
      <geom name="finger_r" type="box" pos="0.02 -0.03 0" size="0.03 0.007 0.015" rgba="0.5 0.5 0.5 1"/>
    </body>
    </frame>
  </worldbody>

  <actuator>
    <position name="grip_x" joint="grip_x" kp="3500" ctrlrange="-0.25 0.25"/>
    <position name="grip_y" joint="grip_y" kp="3500" ctrlrange="-0.25 0.25"/>
    <position name="grip_z" joint="grip_z" kp="3500" ctrlrange="-0.25 0.25"/>
  </actuator>
</mujoco>
