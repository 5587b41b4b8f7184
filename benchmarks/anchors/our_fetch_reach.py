"""Our FetchReach (``envs/fetch_reach.py``) replayed in plain numpy + native MuJoCo, no JAX.

`NativeFetchReach` loads the same ``envs/fetch_reach.xml`` and applies the MJX env's rules one for one,
so that a reference library (Stable-Baselines3, which steps one env at a time on the CPU) trains on
the same task the project's DDPG trains on:

- reset: ``mj_resetData`` (qpos0 = 0, qvel = 0), ``mj_forward``; the goal is the gripper position plus
  the first of 8 uniform draws in the ±``target_range`` cube that lies farther than ``distance_threshold``
  from it (the last draw pushed out radially to 1.2 x the threshold if all 8 are solved): the rule of
  ``FetchReach._sample_goal``, drawn from a numpy ``Generator`` (same distribution, not the same numbers
  as ``jax.random``).
- step: the action clipped to [-1, 1]; servo target = current gripper ``qpos[:3]`` + 0.05 a[:3], clipped
  to the workspace; ``a[3]`` ignored (the fingers are rigid, as Gym's blocked ones); ``n_substeps``
  calls of ``mj_step``.
- gripper position: the gripper body's position plus ``qpos[:3]``, i.e. after the last substep, as the
  MJX env computes it (``tests/test_anchor_env.py`` checks the two trajectories agree).
- reward: 0 if the distance to the goal is <= the threshold after the step, else -1; no terminations.
- observation ``[13]`` float32, Gym's layout: gripper position (3), finger positions (2, zeros), gripper
  velocity x dt (3), finger velocities x dt (2, zeros), goal (3).

The core class imports only numpy and mujoco, so it runs in the project's ``.venv`` (mujoco 3.17.0,
no gymnasium) for the equivalence test as well as in ``.venv-anchors`` (mujoco 3.3.7). `make_gym_env`
wraps it as a ``gymnasium.Env`` with the 50-step time limit as truncation and ``info['is_success']``
on every step (its value at the last step is the episode's success, which SB3 reports).
"""

from __future__ import annotations

import os
import sys

import mujoco
import numpy as np

ROOT = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".."))
if ROOT not in sys.path:
  sys.path.insert(0, ROOT)

from envs import fetch_reach_task as task  # noqa: E402  (constants only: the MJX env's defaults)

XML = task.XML
EPISODE_LENGTH = task.EPISODE_LENGTH


class NativeFetchReach:
  """One FetchReach env on native MuJoCo: `reset(rng | goal) -> obs`, `step(action) -> (obs, reward, info)`."""

  observation_size = 13
  action_size = 4

  def __init__(
    self,
    n_substeps: int = task.N_SUBSTEPS,
    action_scale: float = task.ACTION_SCALE,
    target_range: float = task.TARGET_RANGE,
    distance_threshold: float = task.DISTANCE_THRESHOLD,
    num_goal_draws: int = task.NUM_GOAL_DRAWS,
    xml: str = XML,
  ):
    self.model = mujoco.MjModel.from_xml_path(os.path.normpath(xml))
    self.data = mujoco.MjData(self.model)
    self.n_substeps = n_substeps
    self.action_scale = action_scale
    self.target_range = target_range
    self.distance_threshold = distance_threshold
    self.num_goal_draws = num_goal_draws
    self.dt = float(self.model.opt.timestep) * n_substeps
    self._origin = self.model.body("gripper").pos + self.model.site("grip").pos
    self._workspace = self.model.actuator_ctrlrange[:3, 1].copy()
    self.goal = np.zeros(3)

  @property
  def grip(self) -> np.ndarray:
    """The gripper position ``[3]`` (world frame) the reward and observation read: after the last substep."""
    return (self._origin + self.data.qpos[:3]).astype(np.float32)

  def sample_goal(self, rng: np.random.Generator, grip: np.ndarray) -> np.ndarray:
    """First of ``num_goal_draws`` uniform offsets farther than the threshold; else the last one pushed out."""
    offsets = rng.uniform(-self.target_range, self.target_range, (self.num_goal_draws, 3)).astype(np.float32)
    norms = np.linalg.norm(offsets, axis=-1)
    ok = norms > self.distance_threshold
    if ok.any():
      offset = offsets[int(np.argmax(ok))]
    elif norms[-1] > 1e-6:
      offset = 1.2 * self.distance_threshold * offsets[-1] / norms[-1]
    else:
      offset = np.array([1.2 * self.distance_threshold, 0.0, 0.0])
    return (grip + offset).astype(np.float32)

  def reset(self, rng: np.random.Generator | None = None, goal: np.ndarray | None = None) -> np.ndarray:
    """Fixed initial pose; the goal given, or sampled from `rng`. Returns the observation ``[13]``."""
    mujoco.mj_resetData(self.model, self.data)
    mujoco.mj_forward(self.model, self.data)
    if goal is None:
      goal = self.sample_goal(rng if rng is not None else np.random.default_rng(), self.grip)
    self.goal = np.asarray(goal, np.float32).copy()
    self.data.mocap_pos[0] = self.goal
    return self.obs()

  def step(self, action: np.ndarray) -> tuple[np.ndarray, float, dict]:
    """One env step (``n_substeps`` physics steps). Returns (obs ``[13]``, reward, info)."""
    action = np.clip(np.asarray(action, np.float32), -1.0, 1.0)
    target = np.clip(self.data.qpos[:3] + self.action_scale * action[:3], -self._workspace, self._workspace)
    self.data.ctrl[:] = target
    for _ in range(self.n_substeps):
      mujoco.mj_step(self.model, self.data)
    dist = float(np.linalg.norm(self.grip.astype(np.float32) - self.goal))
    success = float(dist <= self.distance_threshold)
    return self.obs(), success - 1.0, {"is_success": success, "distance": dist}

  def obs(self) -> np.ndarray:
    d = self.data
    zeros = np.zeros(2, np.float32)
    return np.concatenate([self.grip, zeros, d.qvel[:3] * self.dt, zeros, self.goal]).astype(np.float32)


def make_gym_env(**kwargs):
  """`NativeFetchReach` as a ``gymnasium.Env``: Box obs ``[13]`` and action ``[4]``, 50-step truncation."""
  import gymnasium as gym

  class OurFetchReachEnv(gym.Env):
    metadata = {"render_modes": []}

    def __init__(self):
      self.core = NativeFetchReach(**kwargs)
      self.observation_space = gym.spaces.Box(-np.inf, np.inf, (NativeFetchReach.observation_size,), np.float32)
      self.action_space = gym.spaces.Box(-1.0, 1.0, (NativeFetchReach.action_size,), np.float32)
      self._t = 0

    def reset(self, *, seed=None, options=None):
      super().reset(seed=seed)
      self._t = 0
      obs = self.core.reset(self.np_random)
      return obs, {"distance": float(np.linalg.norm(self.core.grip - self.core.goal))}

    def step(self, action):
      obs, reward, info = self.core.step(action)
      self._t += 1
      return obs, reward, False, self._t >= EPISODE_LENGTH, info

  return OurFetchReachEnv()
