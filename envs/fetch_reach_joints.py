"""FetchReachJoints: FetchReach (paper 5.1.1) with joint-space control of 4 arm joints.

The paper's agent "control[s] its 4 controllable joints in order to move the gripper to a target
position". This env is that reading: the action moves the shoulder pan, shoulder lift, elbow flex
and wrist flex joints of a Fetch-like arm, so the agent must learn the arm's (nonlinear, redundant)
kinematics, where ``fetch_reach`` hands it a Cartesian gripper. It exists because PPO solves
``fetch_reach`` within ~90k steps, too fast for a start buffer to show a gain (docs/environments.md).
Constructor, reset, step and reward are `envs.fetch_reach.ReachBase`'s; this module supplies the arm.

Task: move the gripper to a goal drawn as the gripper position of a random joint configuration,
``q_goal = clip(q_start + U(-goal_range, goal_range)^4, joint ranges)``, so every goal is reachable.
The start is never solved: a goal within ``distance_threshold`` of the start gripper is redrawn (first
unsolved of ``num_goal_draws`` draws; if all are solved, p ~ 1e-16 at the defaults, a fixed far
configuration's gripper position). Reward −1 for every step that ends with the gripper farther than
0.05 from the goal, 0 otherwise; no terminal states (``done`` is always 0); the 50-step time limit is
``episode_length``, enforced by the restarts wrapper, not here.

Physics (``fetch_reach_joints.xml``): 4 hinges on position servos (the real arm's link lengths and
joint ranges, roll joints frozen), no contacts, no constraints, gravity off, 4 Euler substeps of
10 ms per 40 ms env step. The servos reach ~83 % of a commanded joint step within one env step.

Action ``[4]`` in [−1, 1]: joint-position deltas. ``a * action_scale`` rad (default 0.1) is added
to the *current* joint positions to form the servo targets, clipped to the joint ranges (the analogue
of Gym adding the scaled action to the gripper position). At the start pose a full step of one joint
moves the gripper by up to ~8 cm (shoulder lift) and ~3 cm (wrist flex).

Defaults (``goal_range`` 0.4 rad, ``action_scale`` 0.1): goals lie 0.24 m from the start gripper on
average (``fetch_reach``: 0.15 m). A uniform-random policy ends 0.56 % of episodes at the goal
(23/4096, ``python benchmarks/env_speed.py --rates --envs fetch_reach_joints``; ``fetch_reach``: 0.51 %)
and touches the goal region in ~11 % of them (``fetch_reach``: ~15 %); the zero policy never
succeeds. ``action_scale`` 0.05 gave 0.9 % at the last step but only ~7 % touches; ``goal_range``
0.6 gave 0.32 % and ~2.7 % touches (2048-4096 episodes each).

Observation ``[14]`` (float32): joint positions (4), joint velocities (4), gripper position (3,
world frame), goal (3). The gripper position, as in ``fetch_reach``, is MJX's ``site_xpos`` after
the step, i.e. from the forward pass of the last substep (10 ms behind ``qpos``); reward and
``success`` use the same value.

``state.info``: ``goal [3]``. ``state.metrics``: ``success`` (1.0 when the gripper is within 0.05
of the goal after this step; episode success = its value at the last step), ``distance``.

Speed: ~18,000 env steps/s at 64 envs on 2 shared CPU cores (``fetch_reach``: ~40,000 in the same
run); see ``benchmarks/README.md``, "Environments". Learning (PPO, paper protocol): docs/environments.md.
"""

from __future__ import annotations

import os

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from envs.fetch_reach import ReachBase, first_unsolved

_XML = os.path.join(os.path.dirname(__file__), "fetch_reach_joints.xml")
# Added to the start pose to make the fallback goal (0.24 m from the start gripper).
_FALLBACK_OFFSET = (0.4, -0.4, 0.4, 0.0)


class FetchReachJoints(ReachBase):
  """Reach a random reachable 3-D goal by moving 4 arm joints; sparse −1/0 reward (paper 5.1.1)."""

  def __init__(
    self,
    n_substeps: int = 4,
    action_scale: float = 0.1,
    goal_range: float = 0.4,
    distance_threshold: float = 0.05,
    num_goal_draws: int = 8,
  ):
    super().__init__(_XML, n_substeps, action_scale, distance_threshold, num_goal_draws)
    self.goal_range = goal_range
    self._grip_site = self.mj_model.site("grip").id
    key = self.mj_model.key("start")
    self.q_start = jnp.asarray(key.qpos, jnp.float32)
    self._lo = jnp.asarray(self.mj_model.actuator_ctrlrange[:, 0], jnp.float32)
    self._hi = jnp.asarray(self.mj_model.actuator_ctrlrange[:, 1], jnp.float32)
    fallback_q = np.clip(key.qpos + np.asarray(_FALLBACK_OFFSET), self._lo, self._hi)
    self._fallback_goal = jnp.asarray(self.gripper_position(fallback_q), jnp.float32)

  def gripper_position(self, qpos) -> np.ndarray:
    """The gripper site's world position at joint positions ``qpos [4]`` (native MuJoCo, no JAX)."""
    data = mujoco.MjData(self.mj_model)
    data.qpos[:] = np.asarray(qpos, np.float64)
    mujoco.mj_kinematics(self.mj_model, data)
    return data.site_xpos[self._grip_site].copy()

  @property
  def observation_size(self) -> int:
    return 14

  def grip(self, data: mjx.Data) -> jax.Array:
    """The gripper site's position ``[3]`` from `data`'s forward pass (10 ms behind ``qpos`` after a step)."""
    return data.site_xpos[self._grip_site]

  # --- what ReachBase asks of the arm
  def _initial_data(self) -> mjx.Data:
    """The ``start`` keyframe, servos holding it."""
    data = mjx.make_data(self.sys)
    data = data.replace(qpos=self.q_start, ctrl=self.q_start)
    return mjx.forward(self.sys, data)

  def _ctrl(self, data: mjx.Data, action: jax.Array) -> jax.Array:
    """Servo targets: the current joint positions plus ``a * action_scale``, within the joint ranges."""
    return jnp.clip(data.qpos + self.action_scale * action, self._lo, self._hi)

  def goal_joint_draws(self, rng: jax.Array) -> jax.Array:
    """The ``[num_goal_draws, 4]`` joint configurations whose gripper positions are the goal candidates."""
    offsets = jax.random.uniform(rng, (self.num_goal_draws, 4), jnp.float32, -self.goal_range, self.goal_range)
    return jnp.clip(self.q_start + offsets, self._lo, self._hi)

  def _sample_goal(self, rng: jax.Array, data: mjx.Data, grip: jax.Array) -> jax.Array:
    """Gripper position of the first of ``num_goal_draws`` random joint configurations that is not
    solved at the start; the fallback goal if all are. Branch-free, vmap-safe."""
    qs = self.goal_joint_draws(rng)
    goals = jax.vmap(lambda q: mjx.kinematics(self.sys, data.replace(qpos=q)).site_xpos[self._grip_site])(qs)
    dist = jnp.linalg.norm(goals - grip, axis=-1)
    return first_unsolved(goals, dist, self.distance_threshold, self._fallback_goal).astype(jnp.float32)

  def _obs(self, data: mjx.Data, goal: jax.Array) -> jax.Array:
    return jnp.concatenate([data.qpos, data.qvel, self.grip(data), goal]).astype(jnp.float32)
