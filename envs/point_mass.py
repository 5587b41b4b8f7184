"""PointMass: a 2-D point mass that must reach a goal; the suite's small, fast env and the CPU demo's.

Observation (6): position, velocity, goal. Action (2): forces in [-1, 1]. Reward: dense
``-|p - goal|`` (or, with ``sparse=True``, -1 per step outside ``threshold`` and 0 inside, like
FetchReach). The episode terminates (a real MDP termination, not a time limit) when the mass leaves
the arena ``|p|_inf > 1``, so tests exercise both termination and truncation paths. No time limit
inside the env: `episode_length` is enforced by `mjx_starts.restarts`.

Variants (constructor arguments; the defaults are the plain env): ``start`` and ``goal`` fix the
centres of the start and goal boxes (half-widths ``start_noise`` and ``goal_noise``; default: start
U(-0.5, 0.5)^2, goal U(-0.7, 0.7)^2); ``damping`` overrides the joints' damping (0.5 in the MJCF);
``walls=True`` replaces the termination by walls: the mass is held inside the arena (position clipped
to ``|p|_inf <= 1``, the velocity into the wall zeroed), so a -1-per-step reward cannot be escaped by
leaving it.

``point_mass_far`` (the `make train` demo, registered in `envs`): sparse, walls, damping 2 (top speed
0.5 per second), 4 physics steps per env step, start U(-0.85, -0.75) x U(-0.05, 0.05) near the left
wall, the goal fixed at (0.1, 0), 0.9 away. Zero-mean noise never gets there: 0 of 20,000 episodes of a
clipped unit normal (PPO's initial noise) and 0 of 20,000 of uniform actions are ever within 0.1 of it
(`benchmarks/demo.py --random 20000`); full force towards it arrives after 25-28 of the 50 steps (26
from the start box's centre) and can stay.
"""

from __future__ import annotations

import os
from typing import Optional

import jax
import jax.numpy as jnp
import mujoco
from brax.envs.base import Env, State
from mujoco import mjx

from envs import placement

_XML = os.path.join(os.path.dirname(__file__), "point_mass.xml")


class PointMass(Env):
  episode_length = 50

  def __init__(
    self,
    sparse: bool = False,
    threshold: float = 0.1,
    n_frames: int = 2,
    start: Optional[tuple] = None,
    start_noise: float = 0.5,
    goal: Optional[tuple] = None,
    goal_noise: float = 0.7,
    walls: bool = False,
    damping: Optional[float] = None,
  ):
    self.mj_model = mujoco.MjModel.from_xml_path(_XML)
    if damping is not None:
      self.mj_model.dof_damping[:] = damping
    self.sys = placement.put_model(self.mj_model)
    self._sparse, self._threshold, self._n_frames = sparse, threshold, n_frames
    self._start = jnp.zeros(2) if start is None else jnp.asarray(start, jnp.float32)
    self._goal = jnp.zeros(2) if goal is None else jnp.asarray(goal, jnp.float32)
    self._start_noise, self._goal_noise, self._walls = start_noise, goal_noise, walls

  def reset(self, rng: jax.Array) -> State:
    k1, k2 = jax.random.split(rng)
    qpos = self._start + jax.random.uniform(k1, (2,), minval=-self._start_noise, maxval=self._start_noise)
    data = mjx.make_data(self.sys).replace(qpos=qpos)
    data = mjx.forward(self.sys, data)
    goal = self._goal + jax.random.uniform(k2, (2,), minval=-self._goal_noise, maxval=self._goal_noise)
    zero = jnp.zeros((), jnp.float32)
    info = {"goal": goal}
    metrics = {"success": self._success(data, goal)}
    return State(data, self._obs(data, goal), zero, zero, metrics, info)

  def step(self, state: State, action: jax.Array) -> State:
    data = state.pipeline_state.replace(ctrl=jnp.clip(action, -1.0, 1.0))
    data = jax.lax.fori_loop(0, self._n_frames, lambda _, d: self._physics_step(d), data)
    goal = state.info["goal"]
    dist = jnp.linalg.norm(data.qpos - goal)
    reward = jnp.where(dist > self._threshold, -1.0, 0.0) if self._sparse else -dist
    if self._walls:
      done = jnp.zeros((), jnp.float32)
    else:
      done = (jnp.max(jnp.abs(data.qpos)) > 1.0).astype(jnp.float32)
    metrics = {**state.metrics, "success": self._success(data, goal)}  # keys a wrapper added pass through
    return state.replace(
      pipeline_state=data, obs=self._obs(data, goal), reward=reward.astype(jnp.float32), done=done, metrics=metrics
    )

  def _physics_step(self, data):
    data = mjx.step(self.sys, data)
    if not self._walls:
      return data
    q = data.qpos
    into_wall = (jnp.abs(q) > 1.0) & (q * data.qvel > 0)
    return data.replace(qpos=jnp.clip(q, -1.0, 1.0), qvel=jnp.where(into_wall, 0.0, data.qvel))

  def _success(self, data, goal):
    return (jnp.linalg.norm(data.qpos - goal) <= self._threshold).astype(jnp.float32)

  def _obs(self, data, goal):
    return jnp.concatenate([data.qpos, data.qvel, goal]).astype(jnp.float32)

  @property
  def observation_size(self) -> int:
    return 6

  @property
  def action_size(self) -> int:
    return 2

  @property
  def backend(self) -> str:
    return "mjx"
