"""PointMass: a 2-D point mass that must reach a random goal; the suite's small, fast env.

Observation (6): position, velocity, goal. Action (2): forces in [-1, 1]. Reward: dense
``-|p - goal|`` (or, with ``sparse=True``, -1 per step outside ``threshold`` and 0 inside, like
FetchReach). The episode terminates (a real MDP termination, not a time limit) when the mass leaves
the arena ``|p|_inf > 1``, so tests exercise both termination and truncation paths. No time limit
inside the env: `episode_length` is enforced by `mjx_starts.restarts`.
"""

from __future__ import annotations

import os

import jax
import jax.numpy as jnp
import mujoco
from brax.envs.base import Env, State
from mujoco import mjx

_XML = os.path.join(os.path.dirname(__file__), "point_mass.xml")


class PointMass(Env):
  episode_length = 50

  def __init__(self, sparse: bool = False, threshold: float = 0.1, n_frames: int = 2):
    self.mj_model = mujoco.MjModel.from_xml_path(_XML)
    self.sys = mjx.put_model(self.mj_model)
    self._sparse, self._threshold, self._n_frames = sparse, threshold, n_frames

  def reset(self, rng: jax.Array) -> State:
    k1, k2 = jax.random.split(rng)
    data = mjx.make_data(self.sys).replace(qpos=jax.random.uniform(k1, (2,), minval=-0.5, maxval=0.5))
    data = mjx.forward(self.sys, data)
    goal = jax.random.uniform(k2, (2,), minval=-0.7, maxval=0.7)
    zero = jnp.zeros((), jnp.float32)
    info = {"goal": goal}
    metrics = {"success": self._success(data, goal)}
    return State(data, self._obs(data, goal), zero, zero, metrics, info)

  def step(self, state: State, action: jax.Array) -> State:
    data = state.pipeline_state.replace(ctrl=jnp.clip(action, -1.0, 1.0))
    data = jax.lax.fori_loop(0, self._n_frames, lambda _, d: mjx.step(self.sys, d), data)
    goal = state.info["goal"]
    dist = jnp.linalg.norm(data.qpos - goal)
    reward = jnp.where(dist > self._threshold, -1.0, 0.0) if self._sparse else -dist
    done = (jnp.max(jnp.abs(data.qpos)) > 1.0).astype(jnp.float32)
    metrics = {"success": self._success(data, goal)}
    return state.replace(
      pipeline_state=data, obs=self._obs(data, goal), reward=reward.astype(jnp.float32), done=done, metrics=metrics
    )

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
