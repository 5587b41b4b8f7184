"""Thrower (paper 5.1.2) as a lean MJX environment.

A 7-DoF arm holds a ball in a cup and must throw it into a goal region (a 0.15 m square) placed at
random on a table. Reward 1 on the step the ball hits the goal region, minus a small torque penalty
``ctrl_cost * |a|^2`` on the action as given (Gym's Thrower charges the raw action while MuJoCo
clamps ``ctrl`` to [-1, 1]; an agent that clips first, PPO's ``gaussian``, pays on the clamp); the
episode terminates (``done`` = 1) when the ball hits the goal or the table; the 100-step time limit
is ``episode_length``, enforced by the restarts wrapper, not here.

Physics choices (measured for speed, see ``benchmarks/README.md``):

* MJX simulates the arm only (``thrower.xml``): 7 hinge DoFs with limits, torque motors with
  ``ctrl`` = action in [−1, 1] (gears 3 N·m for pan, lift and elbow, 2 N·m for the rest; armature
  0.1, damping 0.5, light links, gravity on), no contacts, Euler with a 10 ms timestep, 2 substeps per 20 ms env
  step (as Gym's Thrower), 2 solver iterations (the only constraints are the 7 joint limits).
* The ball sits in a deep cup at the wrist (site ``cup``, opening along the site's z axis). While
  held it moves with the cup (position and velocity of the cup site; its 3 g mass is neglected).
  It leaves the cup when the cup stops pushing it inward: when the specific force the cup applies
  to the ball, ``f = a_cup − g`` (``a_cup`` the cup's acceleration over the env step), has no
  component into the cup along its opening axis ``u`` (``f·u < cos(release_angle) |f|``, default
  90°: a deep cup whose walls hold the ball sideways). At rest this means the cup is tilted past
  90°; in a swing it means the cup decelerates along its axis — a throw. Once released the ball
  never returns to the cup.
* A free ball flies ballistically (gravity only, no drag) in closed form, so its flight is exact
  and costs nothing in MJX; it does not collide with the arm. It hits the table when its centre
  crosses the table plane raised by its radius (the plane is unbounded, like Gym's floor plane);
  the crossing point is solved exactly within the step. A hit with the crossing point inside the
  goal square is a goal hit (reward 1, ``success`` 1), otherwise a table hit (no reward). After a
  hit the ball stays at the hit point and ``done`` stays 1.
* The ball and goal are mocap bodies: their positions live in ``mjx.Data.mocap_pos`` (which the
  snapshot module stores) so renderings show them; the ball velocity, held flag and landed flag
  live in ``state.info`` (``ball_vel [3]``, ``held []``, ``landed []``) with ``goal [3]``.

Original starts: arm at the zero pose (straight ahead, cup open upward at (0.91, −0.6, 0)) with
joint noise U(−0.02, 0.02) rad and velocity noise U(−0.005, 0.005); goal centre
(0.65, −0.15) + U(−0.3, 0.3)² on the table (Gym's range, shifted so that its corner is a short throw
from the cup); ball in the cup.

Action ``[7]`` (torques, scaled by the motor gears). Observation ``[26]`` (float32): joint positions
(7), joint velocities (7), cup position (3), ball position (3), ball velocity (3), goal xy (2), held
flag (1). ``state.metrics``: ``success`` (1.0 on the step of a goal hit), ``table_hit``, ``held``.

Hit rates over 4096 episodes (``python benchmarks/env_speed.py --rates``): uniform-random actions hit
the goal in 0.24 % of episodes (10/4096; another 2048-episode draw: 5, 0.24 %), zero actions in 0 %
(the arm sags under gravity, the cup tips past 90° after ~17 steps and the ball drops beside the
arm). A random policy's jerky torques shake the ball out of the cup after ~4 steps on average, so
nearly every random episode ends with a table hit within ~15 steps. Speed: ``benchmarks/README.md``.

Variants (``envs.make`` names): ``thrower`` is the class's defaults. ``thrower_hard`` is harder, as the
paper's Thrower is: its goal centre is halfway to Gym's (``goal_center=(0.55, -0.10)``, Gym's
(0.45, −0.05)), and its torque cost is Gym's (``ctrl_cost=2e-3``). Why: on ``thrower`` a random
policy hits in 0.24 % of episodes (20/8,192), ~8 hits in the first 50,000 training steps, so every
seed passes Figure 3's seed filter and most baseline seeds learn; the paper needs the filter
("the probability of the ball impacting the goal during initial exploration is very low") and 80 %
of its baseline seeds never learn. On ``thrower_hard`` a random policy hits in 0.037 % (6/16,384;
another draw: 3/16,384), ~1.4 hits per 50,000 steps, and 8 of 16 PPO seeds had none in their first
50,000 steps (Figure 3's CPU run); Gym's own goal range gives 0/8,192, which no seed filter could
keep (``python benchmarks/env_speed.py --rates --envs thrower,thrower_hard``).
"""

from __future__ import annotations

import os

import jax
import jax.numpy as jnp
import mujoco
from brax.envs.base import Env, State
from mujoco import mjx

from envs import placement

_XML = os.path.join(os.path.dirname(__file__), "thrower.xml")
_G = 9.81


class Thrower(Env):
  """Throw a ball from a cup into a random goal square on a table (paper 5.1.2)."""

  episode_length = 100

  def __init__(
    self,
    n_substeps: int = 2,
    ctrl_cost: float = 1e-3,
    release_angle: float = 1.5707963267948966,  # 90 degrees: a deep cup
    goal_center: tuple[float, float] = (0.65, -0.15),
    goal_range: float = 0.3,
    goal_half_size: float = 0.075,
    ball_radius: float = 0.03,
    reset_noise: float = 0.02,
  ):
    self.mj_model = mujoco.MjModel.from_xml_path(_XML)
    self.sys = placement.put_model(self.mj_model)
    self.n_substeps = n_substeps
    self.ctrl_cost = ctrl_cost
    self.cos_release = float(jnp.cos(release_angle))
    self.goal_center = jnp.asarray(goal_center, jnp.float32)
    self.goal_range = goal_range
    self.goal_half_size = goal_half_size
    self.ball_radius = ball_radius
    self.reset_noise = reset_noise
    self.dt = float(self.mj_model.opt.timestep) * n_substeps
    m = self.mj_model
    self._cup = m.site("cup").id
    self._cup_body = m.site_bodyid[self._cup]
    self._root = m.body_rootid[self._cup_body]
    self._ball_mocap = m.body_mocapid[m.body("ball").id]
    self._goal_mocap = m.body_mocapid[m.body("goal").id]
    self.table_z = float(m.geom("table").pos[2])
    self.hit_z = self.table_z + ball_radius

  # --- brax.envs.base.Env
  @property
  def observation_size(self) -> int:
    return 26

  @property
  def action_size(self) -> int:
    return 7

  @property
  def backend(self) -> str:
    return "mjx"

  def reset(self, rng: jax.Array) -> State:
    k_q, k_v, k_g = jax.random.split(rng, 3)
    nq, nv = self.mj_model.nq, self.mj_model.nv
    n = self.reset_noise
    qpos = jax.random.uniform(k_q, (nq,), jnp.float32, -n, n)
    qvel = jax.random.uniform(k_v, (nv,), jnp.float32, -0.005, 0.005)
    goal_xy = self.goal_center + jax.random.uniform(k_g, (2,), jnp.float32, -self.goal_range, self.goal_range)
    goal = jnp.concatenate([goal_xy, jnp.array([self.table_z], jnp.float32)])
    data = mjx.make_data(self.sys).replace(qpos=qpos, qvel=qvel)
    data = mjx.forward(self.sys, data)
    cup_pos, cup_vel = self._cup_state(data)
    data = self._place(data, cup_pos, goal)
    info = {
      "goal": goal,
      "ball_vel": cup_vel,
      "held": jnp.ones((), jnp.float32),
      "landed": jnp.zeros((), jnp.float32),
    }
    zero = jnp.zeros((), jnp.float32)
    metrics = {"success": zero, "table_hit": zero, "held": info["held"]}
    return State(data, self._obs(data, info), zero, zero, metrics, info)

  def step(self, state: State, action: jax.Array) -> State:
    info = state.info
    raw = action.astype(jnp.float32)  # the torque cost sees the action as given (Gym), the motors its clamp
    action = jnp.clip(raw, -1.0, 1.0)
    data = state.pipeline_state.replace(ctrl=action)
    data = jax.lax.fori_loop(0, self.n_substeps, lambda _, d: mjx.step(self.sys, d), data)

    cup_pos, cup_vel = self._cup_state(data)
    prev_pos = data.mocap_pos[self._ball_mocap]
    prev_vel = info["ball_vel"]
    held, landed = info["held"] > 0.5, info["landed"] > 0.5

    # Release (module docstring): the cup's specific force has left the cup's cone.
    u = data.site_xmat[self._cup].reshape(3, 3)[:, 2]
    f = (cup_vel - prev_vel) / self.dt + jnp.array([0.0, 0.0, _G])
    keeps = jnp.dot(f, u) >= self.cos_release * jnp.linalg.norm(f)
    still_held = held & keeps & ~landed

    # Candidate end-of-step ball: with the cup, or ballistic (from the release point if the
    # ball left the cup this step, whose velocity is the cup's).
    g = jnp.array([0.0, 0.0, -_G])
    free_pos = prev_pos + prev_vel * self.dt + 0.5 * g * self.dt**2
    free_vel = prev_vel + g * self.dt
    new_pos = jnp.where(held, cup_pos, free_pos)
    new_vel = jnp.where(held, cup_vel, free_vel)

    # Crossing of the hit plane within the step: exact for flight, linear while carried.
    crosses = ~landed & (new_pos[2] <= self.hit_z)
    h = prev_pos[2] - self.hit_z
    disc = jnp.maximum(prev_vel[2] ** 2 + 2.0 * _G * h, 0.0)
    tau_free = jnp.clip((prev_vel[2] + jnp.sqrt(disc)) / _G, 0.0, self.dt)
    hit_free = prev_pos + prev_vel * tau_free + 0.5 * g * tau_free**2
    frac = jnp.clip(h / jnp.maximum(prev_pos[2] - new_pos[2], 1e-9), 0.0, 1.0)
    hit_held = prev_pos + frac * (cup_pos - prev_pos)
    hit_pos = jnp.where(held, hit_held, hit_free).at[2].set(self.hit_z)
    goal = info["goal"]
    in_goal = jnp.all(jnp.abs(hit_pos[:2] - goal[:2]) <= self.goal_half_size)
    goal_hit = crosses & in_goal
    table_hit = crosses & ~in_goal

    ball_pos = jnp.where(landed, prev_pos, jnp.where(crosses, hit_pos, new_pos))
    ball_vel = jnp.where(landed | crosses, jnp.zeros(3, jnp.float32), new_vel)
    landed_new = landed | crosses
    held_new = still_held & ~crosses
    data = self._place(data, ball_pos, goal)

    success = goal_hit.astype(jnp.float32)
    reward = success - self.ctrl_cost * jnp.sum(jnp.square(raw))
    info = {
      **info,
      "ball_vel": ball_vel.astype(jnp.float32),
      "held": held_new.astype(jnp.float32),
      "landed": landed_new.astype(jnp.float32),
    }
    metrics = {
      **state.metrics,  # keys a wrapper added pass through
      "success": success,
      "table_hit": table_hit.astype(jnp.float32),
      "held": info["held"],
    }
    return state.replace(
      pipeline_state=data,
      obs=self._obs(data, info),
      reward=reward.astype(jnp.float32),
      done=info["landed"],
      metrics=metrics,
      info=info,
    )

  # --- helpers
  def _cup_state(self, data: mjx.Data) -> tuple[jax.Array, jax.Array]:
    """World position and linear velocity of the cup site (from ``cvel``, exact)."""
    pos = data.site_xpos[self._cup]
    cvel = data.cvel[self._cup_body]
    vel = cvel[3:] + jnp.cross(cvel[:3], pos - data.subtree_com[self._root])
    return pos.astype(jnp.float32), vel.astype(jnp.float32)

  def _place(self, data: mjx.Data, ball_pos: jax.Array, goal: jax.Array) -> mjx.Data:
    mocap = data.mocap_pos.at[self._ball_mocap].set(ball_pos).at[self._goal_mocap].set(goal)
    return data.replace(mocap_pos=mocap)

  def _obs(self, data: mjx.Data, info: dict) -> jax.Array:
    cup_pos, _ = self._cup_state(data)
    return jnp.concatenate(
      [
        data.qpos,
        data.qvel,
        cup_pos,
        data.mocap_pos[self._ball_mocap],
        info["ball_vel"],
        info["goal"][:2],
        info["held"][None],
      ]
    ).astype(jnp.float32)
