<!--
  PointMaze for MJX (written for mjx_starts after Gymnasium-Robotics' point.xml; no file reused).

  The ball's physics are the real env's: the mass of a sphere of radius 0.1 and density 1000 (4.18879 kg)
  on two slide joints (damping 1), force actuated with gear 100 (|force| <= 100 N per axis), no gravity,
  Euler with implicit damping, 10 ms per step, the default Newton solver (20 iterations), frictionless
  contacts (condim 1). The real ball has radius 0.1 and every geom a margin of 0.002; a pair's margin is
  the larger of its two geoms' in mujoco 3.3.7, with which Gymnasium-Robotics 1.4.2 runs (3.17 sums
  them), so a wall contact forms once the ball is within 0.002 of it. MJX's sphere-box collision ignores
  margins (it reports a contact only once the shapes overlap), so here the ball has radius 0.102 and no
  margin: the contact forms at the same distance and its constraint row (distance minus margin) is the
  real one, under either rule (benchmarks/anchors/point_maze_real.py measures both side by side).
  envs/maze.py adds one 1 x 1 x 0.4 box per wall cell of the maze, as Gymnasium-Robotics does, and the
  camera. The floor is drawn, not collided: the ball's slides move it in x and y only, so a floor
  contact (normal z) can exert no force on them.
  `max_geom_pairs` makes MJX collide the ball with its 4 nearest walls only (no more than 3 wall cells
  can ever be within reach of it); native MuJoCo ignores it and collides with all of them.
-->
<mujoco model="point_maze">
  <compiler inertiafromgeom="true" angle="radian" autolimits="true"/>
  <option timestep="0.01" gravity="0 0 0" iterations="20" integrator="Euler"/>

  <custom>
    <numeric name="max_geom_pairs" data="4"/>
  </custom>

  <default>
    <joint damping="1" limited="false"/>
    <geom friction="0.5 0.1 0.1" density="1000" margin="0" condim="1" contype="1" conaffinity="1"/>
  </default>

  <visual>
    <global offwidth="640" offheight="480"/>
    <headlight ambient="0.4 0.4 0.4" diffuse="0.8 0.8 0.8" specular="0.1 0.1 0.1"/>
  </visual>

  <asset>
    <texture type="2d" name="checker" builtin="checker" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3" width="100" height="100"/>
    <material name="floor" texture="checker" texrepeat="20 20"/>
  </asset>

  <worldbody>
    <geom name="floor" type="plane" size="40 40 0.25" pos="0 0 -0.1" material="floor" contype="0" conaffinity="0"/>
    <body name="ball">
      <joint name="ball_x" type="slide" axis="1 0 0"/>
      <joint name="ball_y" type="slide" axis="0 1 0"/>
      <geom name="ball" type="sphere" size="0.102" mass="4.18879020478639" rgba="0.3 0.6 0.3 1"/>
    </body>
    <!-- goal marker, moved by the env through mocap_pos; its radius is the goal radius 0.45 -->
    <body name="target" mocap="true" pos="0 0 0.2">
      <geom name="target" type="sphere" size="0.45" rgba="1 0 0 0.25" contype="0" conaffinity="0"/>
    </body>
  </worldbody>

  <actuator>
    <motor name="motor_x" joint="ball_x" gear="100" ctrlrange="-1 1"/>
    <motor name="motor_y" joint="ball_y" gear="100" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
