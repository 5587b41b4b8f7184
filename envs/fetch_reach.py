"""FetchReach (paper 5.1.1) as a lean MJX environment.

Task: move the gripper to a goal sampled uniformly in a 0.3 m cube centred on the initial gripper
position (Gym's ``target_range`` 0.15). The paper's modification holds: the start is never solved
(a goal within ``distance_threshold`` of the gripper is resampled). Reward −1 for every step that
ends with the gripper farther than 0.05 from the goal, 0 otherwise; no terminal states (``done`` is
always 0); the 50-step time limit is ``episode_length``, enforced by the restarts wrapper, not here.

Physics (``fetch_reach.xml``): a 3-DoF Cartesian gripper on slide joints driven by position servos,
instead of Gym's mocap-welded 7-DoF arm (the arm is a static silhouette for rendering). This keeps what
the agent sees at a fraction of the cost: 3 DoFs, no contacts, no constraints, gravity off, 4 Euler
substeps of 10 ms per 40 ms env step. The servo (kp 3500, damping 154, 1 kg) is fitted to Gymnasium-
Robotics' ``FetchReach-v4`` (MuJoCo 3.3.7; ``benchmarks/anchors/fetch_reach_real.py`` measures both side
by side): a held full action moves the gripper 0.0304, then 0.033 m per step (real: 0.0306, 0.0334,
0.0330), and one full action then zeros moves it 0.0304 + 0.0028 m (real: 0.0302 + 0.0026).

Action ``[4]`` in [−1, 1]: ``a[:3] * 0.05`` m is added to the *current* gripper position to form the
servo target (clipped to a ±0.25 m workspace, as Gym adds the scaled action to the gripper position
to set the mocap target); ``a[3]`` is ignored, as Gym's FetchReach blocks its gripper (zeroes its
action and pins the fingers).

Observation ``[13]`` (float32), Gym's layout (``observation`` then ``desired_goal``): gripper position
(3, world frame: the model puts the gripper at Gym's initial position, 1.3418 0.7491 0.5347), finger
positions (2, always 0: rigid fingers, as Gym's pinned ones read), gripper velocity x dt (3, m per
step), finger velocities x dt (2, always 0), goal (3). The gripper position is the one after the
step's last substep (computed from ``qpos``: the gripper does not rotate), which the reward and
success read too.

``state.info``: ``goal [3]`` (the only episode state the reward and observation read besides
``mjx.Data``). ``state.metrics``: ``success`` (1.0 when the gripper is within 0.05 of the goal after
this step; episode success = its value at the last step), ``distance``.

Measured over 4096 episodes (``python benchmarks/env_speed.py --rates``): a uniform-random policy
succeeds (within 0.05 at the last step) in 0.81 % of episodes (33/4096) and touches the goal in 14.3 %
(the real FetchReach-v4: 0.76 % and 14.6 % of its unsolved starts), the zero policy in 0 %.
Speed: see ``benchmarks/README.md``, "Environments".
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
from brax.envs.base import Env, State
from mujoco import mjx

from envs import fetch_reach_task as task, placement

_XML = task.XML


def first_unsolved(candidates: jax.Array, distances: jax.Array, threshold: float, fallback: jax.Array) -> jax.Array:
  """The first of `candidates` [K, ...] whose distance from the start gripper (`distances` [K]) exceeds
  `threshold` (a goal not solved at the start: the paper's modification), else `fallback`. Branch-free,
  vmap-safe; FetchReach and FetchReachJoints draw their goals through it."""
  ok = distances > threshold
  return jnp.where(jnp.any(ok), candidates[jnp.argmax(ok)], fallback)


class ReachBase(Env):
  """What FetchReach and FetchReachJoints share (paper 5.1.1): a model with one goal mocap body, `n_substeps`
  MJX steps per env step, a goal never solved at the start, the sparse −1/0 reward within
  `distance_threshold` of the goal, no terminal states, and ``state.metrics`` ``success`` and ``distance``.

  A subclass supplies the arm: `grip` (the gripper position ``[3]`` of an ``mjx.Data``), `_initial_data`,
  `_sample_goal`, `_ctrl` (the servo targets of a clipped action) and `_obs`, and its `observation_size`.
  """

  episode_length = task.EPISODE_LENGTH

  def __init__(self, xml: str, n_substeps: int, action_scale: float, distance_threshold: float, num_goal_draws: int):
    self.mj_model = mujoco.MjModel.from_xml_path(xml)
    self.sys = placement.put_model(self.mj_model)
    self.n_substeps = n_substeps
    self.action_scale = action_scale
    self.distance_threshold = distance_threshold
    self.num_goal_draws = num_goal_draws
    self.dt = float(self.mj_model.opt.timestep) * n_substeps

  # --- brax.envs.base.Env
  @property
  def action_size(self) -> int:
    return 4

  @property
  def backend(self) -> str:
    return "mjx"

  def reset(self, rng: jax.Array) -> State:
    """The fixed initial pose; a goal from `_sample_goal`, never already solved."""
    data = self._initial_data()
    grip = self.grip(data)
    goal = self._sample_goal(rng, data, grip)
    data = data.replace(mocap_pos=data.mocap_pos.at[0].set(goal))
    dist = jnp.linalg.norm(grip - goal)
    zero = jnp.zeros((), jnp.float32)
    metrics = {"success": (dist <= self.distance_threshold).astype(jnp.float32), "distance": dist}
    return State(data, self._obs(data, goal), zero, zero, metrics, {"goal": goal})

  def step(self, state: State, action: jax.Array) -> State:
    data = state.pipeline_state
    goal = state.info["goal"]
    action = jnp.clip(action.astype(jnp.float32), -1.0, 1.0)
    data = data.replace(ctrl=self._ctrl(data, action))
    data = jax.lax.fori_loop(0, self.n_substeps, lambda _, d: mjx.step(self.sys, d), data)
    dist = jnp.linalg.norm(self.grip(data) - goal).astype(jnp.float32)
    success = (dist <= self.distance_threshold).astype(jnp.float32)
    reward = success - 1.0
    metrics = {**state.metrics, "success": success, "distance": dist}  # keys a wrapper added pass through
    return state.replace(
      pipeline_state=data,
      obs=self._obs(data, goal),
      reward=reward,
      done=jnp.zeros((), jnp.float32),
      metrics=metrics,
    )


class FetchReach(ReachBase):
  """Reach a random 3-D goal with a Fetch-like gripper; sparse −1/0 reward (paper 5.1.1)."""

  def __init__(
    self,
    n_substeps: int = task.N_SUBSTEPS,
    action_scale: float = task.ACTION_SCALE,
    target_range: float = task.TARGET_RANGE,
    distance_threshold: float = task.DISTANCE_THRESHOLD,
    num_goal_draws: int = task.NUM_GOAL_DRAWS,
  ):
    super().__init__(_XML, n_substeps, action_scale, distance_threshold, num_goal_draws)
    self.target_range = target_range
    self._origin = jnp.asarray(self.mj_model.body("gripper").pos + self.mj_model.site("grip").pos, jnp.float32)
    self._workspace = jnp.asarray(self.mj_model.actuator_ctrlrange[:3, 1], jnp.float32)

  @property
  def observation_size(self) -> int:
    return 13

  def grip(self, data: mjx.Data) -> jax.Array:
    """The gripper position ``[3]`` (world frame) of `data`'s ``qpos``: the slides move it without rotation."""
    return (self._origin + data.qpos[:3]).astype(jnp.float32)

  # --- what ReachBase asks of the arm
  def _initial_data(self) -> mjx.Data:
    return mjx.forward(self.sys, mjx.make_data(self.sys))

  def _ctrl(self, data: mjx.Data, action: jax.Array) -> jax.Array:
    """Servo targets: the current gripper position plus ``a[:3] * action_scale``, within the workspace."""
    target = data.qpos[:3] + self.action_scale * action[:3]
    return jnp.clip(target, -self._workspace, self._workspace)

  def _sample_goal(self, rng: jax.Array, data: mjx.Data, grip: jax.Array) -> jax.Array:
    """First of ``num_goal_draws`` uniform draws that is not solved; if all are (p < 1e-13),
    the last draw pushed out radially to 1.2 × the threshold. Branch-free, vmap-safe."""
    offsets = jax.random.uniform(rng, (self.num_goal_draws, 3), jnp.float32, -self.target_range, self.target_range)
    norms = jnp.linalg.norm(offsets, axis=-1)
    fallback_dir = offsets[-1] / jnp.maximum(norms[-1], 1e-6)
    fallback_dir = jnp.where(norms[-1] > 1e-6, fallback_dir, jnp.array([1.0, 0.0, 0.0]))
    fallback = 1.2 * self.distance_threshold * fallback_dir
    offset = first_unsolved(offsets, norms, self.distance_threshold, fallback)
    return (grip + offset).astype(jnp.float32)

  def _obs(self, data: mjx.Data, goal: jax.Array) -> jax.Array:
    fingers = jnp.zeros((2,), jnp.float32)
    velocity = data.qvel[:3] * self.dt
    return jnp.concatenate([self.grip(data), fingers, velocity, fingers, goal]).astype(jnp.float32)
