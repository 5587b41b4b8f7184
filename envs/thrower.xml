<!--
  Thrower for MJX (written for mjx_starts after the layout of the old Gym Thrower; no public
  model text reused). A 7-DoF arm (shoulder pan/lift/roll, elbow flex, forearm roll, wrist
  flex/roll; 0.1 m shoulder offset, 0.4 m upper arm, 0.321 m forearm, as the PR2-like Gym arm)
  carries a cup; the ball and the goal are mocap bodies whose positions the env writes (the ball's
  flight and its hits on the table and goal are computed in closed form in thrower.py).
  Physics in MJX is the arm only: 7 hinge DoFs, 7 joint limits, no contacts, Euler, 10 ms
  timestep, 2 substeps per 20 ms env step. Links are light (as in Gym) so the rotor armature and
  joint damping dominate the dynamics, which keeps the 10 ms Euler step stable.
-->
<mujoco model="thrower">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.01" integrator="Euler" iterations="2" ls_iterations="4" tolerance="1e-6">
    <flag contact="disable" warmstart="disable"/>
  </option>

  <default>
    <geom contype="0" conaffinity="0" condim="1" density="50"/>
    <joint type="hinge" armature="0.1" damping="0.5" limited="true"/>
    <motor ctrlrange="-1 1"/>
  </default>

  <visual>
    <global offwidth="640" offheight="480"/>
  </visual>

  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" diffuse="0.8 0.8 0.8"/>
    <light pos="2 -2 2" dir="-0.5 0.5 -0.5" diffuse="0.3 0.3 0.3"/>
    <camera name="side" pos="2.3 -1.9 1.2" xyaxes="0.64 0.77 0 -0.3 0.25 0.92"/>
    <geom name="table" type="plane" pos="0.3 0 -0.325" size="1.2 1.2 0.1" rgba="0.55 0.45 0.35 1"/>

    <body name="shoulder_pan" pos="0 -0.6 0">
      <joint name="shoulder_pan" axis="0 0 1" range="-0.5 1.5"/>
      <geom type="capsule" fromto="0 0 -0.4 0 0 0.15" size="0.08" rgba="0.5 0.5 0.55 1"/>
      <body name="shoulder_lift" pos="0.1 0 0">
        <joint name="shoulder_lift" axis="0 1 0" range="-0.8 0.8"/>
        <geom type="capsule" fromto="0 -0.07 0 0 0.07 0" size="0.07" rgba="0.3 0.3 0.35 1"/>
        <body name="upper_arm" pos="0 0 0">
          <joint name="upper_arm_roll" axis="1 0 0" range="-1.5 1.5"/>
          <geom type="capsule" fromto="0 0 0 0.4 0 0" size="0.05" rgba="0.75 0.75 0.8 1"/>
          <body name="forearm" pos="0.4 0 0">
            <joint name="elbow_flex" axis="0 1 0" range="-2.2 0.6"/>
            <geom type="capsule" fromto="0 -0.04 0 0 0.04 0" size="0.055" rgba="0.3 0.3 0.35 1"/>
            <body name="forearm_roll" pos="0 0 0">
              <joint name="forearm_roll" axis="1 0 0" range="-1.5 1.5"/>
              <geom type="capsule" fromto="0 0 0 0.321 0 0" size="0.04" rgba="0.75 0.75 0.8 1"/>
              <body name="wrist" pos="0.321 0 0">
                <joint name="wrist_flex" axis="0 1 0" range="-1.5 1.5"/>
                <geom type="capsule" fromto="0 -0.025 0 0 0.025 0" size="0.03" rgba="0.3 0.3 0.35 1"/>
                <body name="cup" pos="0 0 0">
                  <joint name="wrist_roll" axis="1 0 0" range="-2.5 2.5"/>
                  <geom type="capsule" fromto="0 0 0 0.05 0 0" size="0.015" rgba="0.3 0.3 0.35 1"/>
                  <!-- the cup: a bowl under the ball's seat; opening along the site's z axis -->
                  <geom type="cylinder" pos="0.09 0 -0.035" size="0.045 0.004" rgba="0.2 0.6 0.9 1"/>
                  <geom type="capsule" fromto="0.135 0 -0.035 0.15 0 0.0" size="0.004" rgba="0.2 0.6 0.9 1"/>
                  <geom type="capsule" fromto="0.045 0 -0.035 0.03 0 0.0" size="0.004" rgba="0.2 0.6 0.9 1"/>
                  <geom type="capsule" fromto="0.09 0.045 -0.035 0.09 0.06 0.0" size="0.004" rgba="0.2 0.6 0.9 1"/>
                  <geom type="capsule" fromto="0.09 -0.045 -0.035 0.09 -0.06 0.0" size="0.004" rgba="0.2 0.6 0.9 1"/>
                  <site name="cup" pos="0.09 0 0" size="0.01" rgba="0 1 0 1"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>

    <!-- goal region on the table: a 0.15 m square tray; moved by the env via mocap_pos -->
    <body name="goal" mocap="true" pos="0.45 -0.05 -0.325">
      <geom type="box" pos="0 0 0.001" size="0.075 0.075 0.001" rgba="0.1 0.8 0.2 1"/>
      <geom type="box" pos="0 0.075 0.03" size="0.075 0.002 0.03" rgba="0.9 0.9 0.9 1"/>
      <geom type="box" pos="0 -0.075 0.03" size="0.075 0.002 0.03" rgba="0.9 0.9 0.9 1"/>
      <geom type="box" pos="0.075 0 0.03" size="0.002 0.075 0.03" rgba="0.9 0.9 0.9 1"/>
      <geom type="box" pos="-0.075 0 0.03" size="0.002 0.075 0.03" rgba="0.9 0.9 0.9 1"/>
    </body>

    <!-- the ball (radius 0.03); its position is the env's -->
    <body name="ball" mocap="true" pos="0.911 -0.6 0">
      <geom type="sphere" size="0.03" rgba="1 0.5 0.1 1"/>
    </body>
  </worldbody>

  <actuator>
    <motor name="shoulder_pan" joint="shoulder_pan" gear="3"/>
    <motor name="shoulder_lift" joint="shoulder_lift" gear="3"/>
    <motor name="upper_arm_roll" joint="upper_arm_roll" gear="2"/>
    <motor name="elbow_flex" joint="elbow_flex" gear="3"/>
    <motor name="forearm_roll" joint="forearm_roll" gear="2"/>
    <motor name="wrist_flex" joint="wrist_flex" gear="2"/>
    <motor name="wrist_roll" joint="wrist_roll" gear="2"/>
  </actuator>
</mujoco>
