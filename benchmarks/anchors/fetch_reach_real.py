"""Side by side: Gymnasium-Robotics' FetchReach-v4 and ours (envs/fetch_reach.py, through the native replica).

  .venv-anchors/bin/python benchmarks/anchors/fetch_reach_real.py [--episodes 4096] [--out PATH.json]

Measurement only; what it reports, for both envs:
- step response: the gripper's per-step displacement (m) under a constant action held for 5 steps
  (``[1,1,1,0]``, ``[-1,0,0,0]``, ``[0,0,1,0]``), and under one full ``[1,0,0,0]`` then 9 zero actions;
- random-policy rates over ``--episodes`` episodes of 50 steps with uniform actions in [-1, 1]^4: the
  fraction of episodes that start solved, that are within the threshold at any step, and that end
  within it (the episode success both envs report);
- the observation layouts, the goal offsets' range, the control period.

The gripper position is the one each env reports (observation ``[:3]``; in both, after the step's last
substep). Success is
each env's own rule: ``d < 0.05`` in Gym's ``is_success``, ``d <= 0.05`` in ours. Prints a markdown
table and writes the numbers as JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from our_fetch_reach import EPISODE_LENGTH, NativeFetchReach  # noqa: E402

CONSTANT = {"[1,1,1,0]": [1, 1, 1, 0], "[-1,0,0,0]": [-1, 0, 0, 0], "[0,0,1,0]": [0, 0, 1, 0]}
LAYOUT = {
  "real": "observation[10] = grip pos (3, world), finger qpos (2), grip site velocity x dt (3, m/step), "
  "finger qvel x dt (2); achieved_goal[3] = grip pos; desired_goal[3] (SB3 anchor feeds observation + desired_goal)",
  "ours": "obs[13] = grip pos (3, world), finger qpos (2, zeros: rigid), grip velocity x dt (3, m/step), "
  "finger qvel x dt (2, zeros), goal (3)",
}


class Real:
  """FetchReach-v4 behind the same small interface as `Ours`: reset(seed) -> grip, step(a) -> (grip, success)."""

  threshold_rule = "d < 0.05"

  def __init__(self):
    import gymnasium as gym

    with warnings.catch_warnings():
      warnings.simplefilter("ignore")
      import gymnasium_robotics

      gym.register_envs(gymnasium_robotics)
      self.env = gym.make("FetchReach-v4").unwrapped  # no TimeLimit: episodes are cut here at 50
    self.dt = float(self.env.model.opt.timestep) * self.env.n_substeps

  def reset(self, seed=None):
    obs, _ = self.env.reset(seed=seed)
    self.goal = obs["desired_goal"].copy()
    return obs["observation"][:3].copy(), float(np.linalg.norm(obs["achieved_goal"] - self.goal) < 0.05)

  def step(self, action):
    obs, _, _, _, info = self.env.step(np.asarray(action, np.float64))
    return obs["observation"][:3].copy(), float(info["is_success"])


class Ours:
  threshold_rule = "d <= 0.05"

  def __init__(self):
    self.core = NativeFetchReach()
    self.dt = self.core.dt
    self.rng = np.random.default_rng(0)

  def reset(self, seed=None):
    if seed is not None:
      self.rng = np.random.default_rng(seed)
    obs = self.core.reset(self.rng)
    self.goal = obs[10:].copy()
    return obs[:3].copy(), float(np.linalg.norm(obs[:3] - self.goal) <= self.core.distance_threshold)

  def step(self, action):
    obs, _, info = self.core.step(np.asarray(action, np.float32))
    return obs[:3].copy(), info["is_success"]


def displacements(env, actions) -> list[list[float]]:
  """Per-step displacement ``[len(actions), 3]`` of the reported gripper position."""
  pos, _ = env.reset(seed=0)
  out = []
  for a in actions:
    new, _ = env.step(a)
    out.append([round(float(x), 5) for x in new - pos])
    pos = new
  return out


def random_rates(env, episodes: int, seed: int = 0) -> dict:
  rng = np.random.default_rng(seed)
  start = touch = end = 0
  offsets = []
  env.reset(seed=seed)
  t0 = time.perf_counter()
  for _ in range(episodes):
    grip, solved = env.reset()
    offsets.append(env.goal - grip)
    start += solved
    hit = False
    for _ in range(EPISODE_LENGTH):
      _, success = env.step(rng.uniform(-1.0, 1.0, 4))
      hit = hit or success > 0
    touch += hit
    end += success > 0
  wall = time.perf_counter() - t0
  offsets = np.abs(np.asarray(offsets))
  return {
    "episodes": episodes,
    "start_solved": start / episodes,
    "touch_any_step": touch / episodes,
    "end_inside": end / episodes,
    "counts": {"start_solved": int(start), "touch_any_step": int(touch), "end_inside": int(end)},
    "goal_offset_abs_max": [round(float(x), 4) for x in offsets.max(axis=0)],
    "env_steps_per_s": episodes * EPISODE_LENGTH / wall,
  }


def measure(env, episodes: int) -> dict:
  return {
    "control_period_s": env.dt,
    "success_rule": env.threshold_rule,
    "constant_5_steps": {name: displacements(env, [a] * 5) for name, a in CONSTANT.items()},
    "impulse_then_zero_10_steps": displacements(env, [[1, 0, 0, 0]] + [[0, 0, 0, 0]] * 9),
    "random_policy": random_rates(env, episodes),
  }


def markdown(res: dict) -> str:
  r, o = res["real"], res["ours"]
  rows = ["| quantity | FetchReach-v4 (real) | ours |", "| --- | --- | --- |"]
  rows.append(f"| control period | {r['control_period_s']:.3f} s | {o['control_period_s']:.3f} s |")
  rows.append(f"| success rule | {r['success_rule']} | {o['success_rule']} |")
  for name in CONSTANT:
    axis = int(np.argmax(np.abs(CONSTANT[name][:3])))
    f = lambda d: ", ".join(f"{step[axis] * 100:+.2f}" for step in d)
    rows.append(
      f"| {name} x5: step displacement along {'xyz'[axis]} (cm) | {f(r['constant_5_steps'][name])} | "
      f"{f(o['constant_5_steps'][name])} |"
    )
  f = lambda d: ", ".join(f"{step[0] * 100:+.2f}" for step in d)
  rows.append(
    f"| [1,0,0,0] then 9 x zero: x displacement (cm) | {f(r['impulse_then_zero_10_steps'])} | "
    f"{f(o['impulse_then_zero_10_steps'])} |"
  )
  f = lambda d: f"{100 * sum(step[0] for step in d):.2f}"
  rows.append(
    f"| ... total x travel (cm) | {f(r['impulse_then_zero_10_steps'])} | {f(o['impulse_then_zero_10_steps'])} |"
  )
  for key, label in [
    ("start_solved", "random policy: start solved"),
    ("touch_any_step", "random policy: within threshold at any step"),
    ("end_inside", "random policy: within threshold at the last step"),
  ]:
    rr, oo = r["random_policy"], o["random_policy"]
    rows.append(
      f"| {label} | {100 * rr[key]:.2f} % ({rr['counts'][key]}/{rr['episodes']}) | "
      f"{100 * oo[key]:.2f} % ({oo['counts'][key]}/{oo['episodes']}) |"
    )
  rows.append(
    f"| goal offset max abs (m) | {r['random_policy']['goal_offset_abs_max']} | "
    f"{o['random_policy']['goal_offset_abs_max']} |"
  )
  rows.append(
    f"| raw env steps/s (random policy) | {r['random_policy']['env_steps_per_s']:.0f} | "
    f"{o['random_policy']['env_steps_per_s']:.0f} |"
  )
  rows.append(f"| observation | {LAYOUT['real']} | {LAYOUT['ours']} |")
  return "\n".join(rows)


def main(argv=None):
  p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
  p.add_argument("--episodes", type=int, default=4096)
  p.add_argument("--out", default="docs/data/anchors/fetch_reach_real.json")
  args = p.parse_args(argv)
  import gymnasium_robotics
  import mujoco

  res = {
    "versions": {"mujoco": mujoco.__version__, "gymnasium_robotics": gymnasium_robotics.__version__},
    "observation_layout": LAYOUT,
    "real": measure(Real(), args.episodes),
    "ours": measure(Ours(), args.episodes),
  }
  os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
  with open(args.out, "w") as f:
    json.dump(res, f, indent=1)
  print(markdown(res))
  print(f"wrote {args.out}")


if __name__ == "__main__":
  main()
