"""Side by side: Gymnasium-Robotics' sparse PointMaze_{UMaze,Medium,Large}-v3 and ours (envs/point_maze.py,
through the native replica), with a pass/fail check of their agreement.

  .venv-anchors/bin/python benchmarks/anchors/point_maze_real.py [--episodes 512] [--out PATH.json]

Run in ``.venv-anchors`` (``make anchors``: gymnasium-robotics 1.4.2, mujoco 3.3.7), never in ``make test``.
What it measures, per maze, on both envs:

- the constants: control period and frame skip, ball mass, damping, gear, solver, time limit, goal radius
  (the real ``compute_reward`` at distances 0.45 and 0.45 + 1e-7), the distance from a wall at which the
  ball's contact forms (its radius plus the contact margin), the observation layout;
- the map: every cell of the real ``maze_map`` against ours, and every wall box (centre and half sizes);
- displacement: from the same start, the ball's per-step displacement under a constant action held for
  30 steps (``[1,0]``, ``[0,-1]``, ``[0.5,0]``, in Large's 6 m corridor, row 3) and under one full ``[1,0]``
  then 29 zero actions; a push into a wall (UMaze, start (3, 1), ``[-1,0]`` for 40 steps): how far the
  ball gets into it and where it ends;
- trajectories: the same start, goal and uniform-random actions for a whole episode (8 per maze):
  the largest gap between the two ball positions, and steps whose rewards differ;
- random-policy rates over ``--episodes`` episodes of the time limit, each env with its own resets
  (the plain env and the hard variant's fixed cells, ``reset(options={"reset_cell", "goal_cell"})`` in the
  real one): episodes that start solved, that touch the goal at any step, that end inside it, and
  resets whose start lies in the goal's cell.

The check passes when the maps and walls are equal, every constant matches, displacements and
trajectories agree within ``ATOL`` (m), rewards agree at every step, no start lies in its goal's cell,
and each touch rate lies within 4 binomial standard errors of the other env's. Prints a markdown
table, writes the numbers as JSON, exits 1 when the check fails.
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

from our_point_maze import NativePointMaze, maze_lib  # noqa: E402

GYM_ID = {"umaze": "PointMaze_UMaze-v3", "medium": "PointMaze_Medium-v3", "large": "PointMaze_Large-v3"}
ATOL = 1e-6
CONSTANT = {"[1,0]": [1.0, 0.0], "[0,-1]": [0.0, -1.0], "[0.5,0]": [0.5, 0.0]}
CORRIDOR = ("large", (3, 1))  # six free cells in a row
WALL = ("umaze", (3, 1), [-1.0, 0.0], 40)  # the wall face at x = -1.5; the ball's centre stops near -1.4
LAYOUT = {
  "real": "dict: observation[4] = ball qpos (2), qvel (2); achieved_goal[2] = ball qpos; desired_goal[2]",
  "ours": "obs[6] = ball qpos (2), qvel (2), goal (2) (observation then desired_goal; achieved_goal = obs[:2])",
}


class Real:
  """The real env behind a small interface: place(start, goal), reset(seed, cells) -> (pos, solved), step(a)."""

  def __init__(self, maze: str):
    import gymnasium as gym

    with warnings.catch_warnings():
      warnings.simplefilter("ignore")
      import gymnasium_robotics

      gym.register_envs(gymnasium_robotics)
      spec_env = gym.make(GYM_ID[maze])
    self.maze = maze
    self.episode_length = spec_env.spec.max_episode_steps
    self.env = spec_env.unwrapped  # no TimeLimit: episodes are cut here
    self.model = self.env.point_env.model
    self.data = self.env.point_env.data
    self.dt = float(self.env.point_env.dt)
    self.frame_skip = int(self.env.point_env.frame_skip)

  def walls(self) -> dict:
    m = self.model
    names = [m.geom(g).name for g in range(m.ngeom)]
    return {
      n[len("block_") :]: (m.geom_pos[g].tolist(), m.geom_size[g].tolist())
      for g, n in enumerate(names)
      if n.startswith("block_")
    }

  def grid(self) -> np.ndarray:
    return np.array([[c == 1 for c in row] for row in self.env.maze.maze_map])

  def goal_radius_rule(self) -> str:
    r = lambda d: float(self.env.compute_reward(np.array([d, 0.0]), np.zeros(2), {}))
    return f"reward(d=0.45) = {r(0.45):g}, reward(d=0.45+1e-7) = {r(0.45 + 1e-7):g}"

  def place(self, start, goal):
    self.env.reset(seed=0)
    self.env.goal = np.asarray(goal, np.float64).copy()
    self.env.update_target_site_pos()
    self.env.point_env.set_state(np.asarray(start, np.float64), np.zeros(2))
    return self.data.qpos.copy()

  def reset(self, seed=None, cells=None):
    options = None if cells is None else {"reset_cell": np.array(cells[0]), "goal_cell": np.array(cells[1])}
    obs, info = self.env.reset(seed=seed, options=options)
    self.goal = obs["desired_goal"].copy()
    return obs["achieved_goal"].copy(), float(info["success"])

  def step(self, action):
    obs, reward, terminated, _, info = self.env.step(np.asarray(action, np.float32))
    assert not terminated
    return obs["achieved_goal"].copy(), float(reward), float(info["success"])


class Ours:
  def __init__(self, maze: str):
    self.native = NativePointMaze(maze)
    self.maze = maze
    self.episode_length = self.native.episode_length
    self.model, self.data = self.native.model, self.native.data
    self.dt, self.frame_skip = self.native.dt, self.native.frame_skip
    self.rng = np.random.default_rng(0)

  def walls(self) -> dict:
    m = self.model
    names = [m.geom(g).name for g in range(m.ngeom)]
    return {
      n[len("wall_") :]: (m.geom_pos[g].tolist(), m.geom_size[g].tolist())
      for g, n in enumerate(names)
      if n.startswith("wall_")
    }

  def grid(self) -> np.ndarray:
    return maze_lib.grid(self.maze)

  def goal_radius_rule(self) -> str:
    return f"d <= {self.native.goal_radius}"

  def place(self, start, goal):
    self.native.reset(start=start, goal=goal)
    return self.data.qpos.copy()

  def reset(self, seed=None, cells=None):
    if seed is not None:
      self.rng = np.random.default_rng(seed)
    self.native.start_cell, self.native.goal_cell = (None, None) if cells is None else cells
    obs = self.native.reset(self.rng)
    self.goal = obs[4:].astype(np.float64)
    return self.data.qpos.copy(), float(np.linalg.norm(self.data.qpos - self.goal) <= self.native.goal_radius)

  def step(self, action):
    _, reward, info = self.native.step(action)
    return self.data.qpos.copy(), reward, info["is_success"]


def constants(env) -> dict:
  m = env.model
  ball = m.body("particle").id if env.__class__ is Real else m.body("ball").id
  return {
    "control_period_s": env.dt,
    "frame_skip": env.frame_skip,
    "timestep_s": float(m.opt.timestep),
    "integrator": int(m.opt.integrator),
    "solver": int(m.opt.solver),
    "iterations": int(m.opt.iterations),
    "ball_mass_kg": round(float(m.body_mass[ball]), 6),
    "damping": m.dof_damping.tolist(),
    "gear": m.actuator_gear[:, 0].tolist(),
    "ctrlrange": m.actuator_ctrlrange.tolist(),
    "episode_length": env.episode_length,
    "goal_radius": env.goal_radius_rule(),
  }


def trajectory(env, start, goal, actions) -> np.ndarray:
  """Ball positions ``[len(actions) + 1, 2]`` and rewards ``[len(actions)]`` from an exact start."""
  pos = [env.place(start, goal)]
  rewards = []
  for a in actions:
    p, r, _ = env.step(a)
    pos.append(p)
    rewards.append(r)
  return np.asarray(pos), np.asarray(rewards)


def response(env) -> dict:
  maze, cell = CORRIDOR
  start = maze_lib.cell_xy(maze, cell)
  far = start + np.array([0.0, 100.0])  # a goal nobody reaches
  out = {}
  for name, a in CONSTANT.items():
    out[f"{name} x30"] = np.diff(trajectory(env, start, far, [a] * 30)[0], axis=0).tolist()
  out["[1,0] then 29 x zero"] = np.diff(
    trajectory(env, start, far, [[1.0, 0.0]] + [[0.0, 0.0]] * 29)[0], axis=0
  ).tolist()
  return out


def wall_contacts(env) -> int:
  m, d = env.model, env.data
  walls = {g for g in range(m.ngeom) if m.geom(g).name.startswith(("block_", "wall_"))}
  return sum(int(d.contact[k].geom1 in walls or d.contact[k].geom2 in walls) for k in range(d.ncon))


def contact_reach(env) -> float:
  """The largest gap (m) between the ball's centre and the wall face at x = -1.5 with a wall contact, by
  bisection: the ball's radius plus the pair's contact margin, as the env's MuJoCo computes them."""
  maze, cell, _, _ = WALL
  start = maze_lib.cell_xy(maze, cell)
  lo, hi = 0.05, 0.2  # contact at lo, none at hi
  for _ in range(40):
    mid = 0.5 * (lo + hi)
    env.place([-1.5 + mid, start[1]], start + np.array([0.0, 100.0]))
    lo, hi = (mid, hi) if wall_contacts(env) else (lo, mid)
  return round(lo, 9)


def wall_push(env) -> dict:
  maze, cell, a, n = WALL
  start = maze_lib.cell_xy(maze, cell)
  pos, _ = trajectory(env, start, start + np.array([0.0, 100.0]), [a] * n)
  return {"x": pos[:, 0].tolist(), "min_x": float(pos[:, 0].min()), "final_x": float(pos[-1, 0])}


def random_rates(env, episodes: int, cells=None, seed: int = 0) -> dict:
  rng = np.random.default_rng(seed + 1)
  start = touch = end = same_cell = 0
  env.reset(seed=seed, cells=cells)
  t0 = time.perf_counter()
  for _ in range(episodes):
    pos, solved = env.reset(cells=cells)
    start += solved
    same_cell += bool((maze_lib.xy_cell(env.maze, pos) == maze_lib.xy_cell(env.maze, env.goal)).all())
    hit = success = False
    for _ in range(env.episode_length):
      _, _, success = env.step(rng.uniform(-1.0, 1.0, 2))
      hit = hit or success > 0
    touch += hit
    end += success > 0
  wall = time.perf_counter() - t0
  return {
    "episodes": episodes,
    "start_solved": start / episodes,
    "touch_any_step": touch / episodes,
    "end_inside": end / episodes,
    "counts": {"start_solved": int(start), "touch_any_step": int(touch), "end_inside": int(end)},
    "start_in_goal_cell": int(same_cell),
    "env_steps_per_s": episodes * env.episode_length / wall,
  }


def measure_maze(maze: str, episodes: int) -> dict:
  real, ours = Real(maze), Ours(maze)
  res = {"real": {"constants": constants(real)}, "ours": {"constants": constants(ours)}}
  rw, ow = real.walls(), ours.walls()
  res["map_equal"] = bool(np.array_equal(real.grid(), ours.grid()))
  res["walls_equal"] = sorted(rw) == sorted(ow)
  res["wall_max_gap_m"] = (
    max(float(np.abs(np.subtract(rw[k][i], ow[k][i])).max()) for k in rw for i in (0, 1))
    if res["walls_equal"]
    else None
  )
  rng = np.random.default_rng(7)
  gaps, reward_mismatch, returns = [], 0, []
  for _ in range(8):
    ours.reset(cells=None)
    start, goal = ours.data.qpos.copy(), ours.goal.copy()
    actions = rng.uniform(-1.0, 1.0, (ours.episode_length, 2)).astype(np.float32)  # what both envs see
    rp, rr = trajectory(real, start, goal, actions)
    op, orw = trajectory(ours, start, goal, actions)
    gaps.append(float(np.abs(rp - op).max()))
    reward_mismatch += int((rr != orw).sum())
    returns.append([float(rr.sum()), float(orw.sum())])
  res["trajectories"] = {
    "episodes": 8,
    "max_gap_m": max(gaps),
    "reward_mismatch_steps": reward_mismatch,
    "returns": returns,
  }
  if maze == CORRIDOR[0]:
    res["real"]["response"], res["ours"]["response"] = response(real), response(ours)
  if maze == WALL[0]:
    res["real"]["wall"], res["ours"]["wall"] = wall_push(real), wall_push(ours)
    res["real"]["constants"]["contact_reach_m"] = contact_reach(real)
    res["ours"]["constants"]["contact_reach_m"] = contact_reach(ours)
  for variant, cells in (("plain", None), ("hard", maze_lib.HARD_CELLS[maze])):
    res["real"][f"random_{variant}"] = random_rates(real, episodes, cells)
    res["ours"][f"random_{variant}"] = random_rates(ours, episodes, cells)
  return res


def check(res: dict) -> list:
  """What disagrees (empty when the check passes)."""
  bad = []
  for maze, r in res["mazes"].items():
    if not (r["map_equal"] and r["walls_equal"] and r["wall_max_gap_m"] < 1e-9):
      bad.append(f"{maze}: maps or walls differ")
    rc, oc = dict(r["real"]["constants"]), dict(r["ours"]["constants"])
    if rc.pop("goal_radius") != "reward(d=0.45) = 1, reward(d=0.45+1e-7) = 0" or oc.pop("goal_radius") != "d <= 0.45":
      bad.append(f"{maze}: goal radius rule")
    for k in rc:
      if not np.allclose(rc[k], oc[k], atol=1e-9, rtol=0):
        bad.append(f"{maze}: {k} {rc[k]} vs {oc[k]}")
    t = r["trajectories"]
    if t["max_gap_m"] > ATOL or t["reward_mismatch_steps"]:
      bad.append(f"{maze}: trajectories gap {t['max_gap_m']:.2e} m, {t['reward_mismatch_steps']} reward mismatches")
    for key in ("response", "wall"):
      if key in r["real"]:
        gap = np.abs(np.asarray(flat(r["real"][key])) - np.asarray(flat(r["ours"][key]))).max()
        if gap > ATOL:
          bad.append(f"{maze}: {key} gap {gap:.2e} m")
    for variant in ("plain", "hard"):
      rr, oo = r["real"][f"random_{variant}"], r["ours"][f"random_{variant}"]
      p, q, n = rr["touch_any_step"], oo["touch_any_step"], rr["episodes"]
      se = np.sqrt(max(p * (1 - p), q * (1 - q), 1.0 / n) / n * 2)
      if abs(p - q) > 4 * se:
        bad.append(f"{maze} {variant}: touch rate {p:.3f} vs {q:.3f} (> 4 SE)")
      if rr["start_in_goal_cell"] or oo["start_in_goal_cell"]:
        bad.append(f"{maze} {variant}: a start in its goal's cell")
  return bad


def flat(x):
  if isinstance(x, dict):
    return [v for k in sorted(x) for v in flat(x[k])]
  if isinstance(x, (list, tuple)):
    return [v for e in x for v in flat(e)]
  return [float(x)]


def markdown(res: dict) -> str:
  rows = ["| quantity | real (Gymnasium-Robotics) | ours |", "| --- | --- | --- |"]
  first = res["mazes"]["umaze"]
  names = {"integrator": ["Euler", "RK4", "implicit", "implicitfast"], "solver": ["PGS", "CG", "Newton"]}
  for k in first["real"]["constants"]:
    if k != "episode_length":
      r, o = first["real"]["constants"][k], first["ours"]["constants"][k]
      r, o = (names[k][r], names[k][o]) if k in names else (r, o)
      rows.append(f"| {k} | {r} | {o} |")
  for maze, r in res["mazes"].items():
    rows.append(
      f"| {maze}: time limit, map, walls | {r['real']['constants']['episode_length']} | "
      f"{r['ours']['constants']['episode_length']}; map equal {r['map_equal']}, walls equal {r['walls_equal']} "
      f"(max gap {r['wall_max_gap_m']}) |"
    )
  lr = res["mazes"][CORRIDOR[0]]
  for name in lr["real"]["response"]:
    axis = 1 if "[0,-1]" in name else 0
    f = lambda d: ", ".join(f"{step[axis] * 100:+.2f}" for step in d[:6]) + f", ... {d[-1][axis] * 100:+.2f}"
    tot = lambda d: sum(step[axis] for step in d)
    rows.append(
      f"| {name}: step displacement along {'xy'[axis]} (cm), first 6 ... last | {f(lr['real']['response'][name])} "
      f"(total {tot(lr['real']['response'][name]):.4f} m) | {f(lr['ours']['response'][name])} "
      f"(total {tot(lr['ours']['response'][name]):.4f} m) |"
    )
  wr = res["mazes"][WALL[0]]
  rows.append(
    f"| push [-1,0] into the wall at x = -1.5 for 40 steps: min x, final x (m) | {wr['real']['wall']['min_x']:.5f}, "
    f"{wr['real']['wall']['final_x']:.5f} | {wr['ours']['wall']['min_x']:.5f}, {wr['ours']['wall']['final_x']:.5f} |"
  )
  for maze, r in res["mazes"].items():
    t = r["trajectories"]
    rows.append(
      f"| {maze}: same start, goal, random actions ({t['episodes']} episodes) | "
      f"max position gap {t['max_gap_m']:.2e} m | {t['reward_mismatch_steps']} steps with another reward |"
    )
    for variant in ("plain", "hard"):
      rr, oo = r["real"][f"random_{variant}"], r["ours"][f"random_{variant}"]
      for key in ("touch_any_step", "end_inside"):
        rows.append(
          f"| {maze} {variant}, random policy: {key} | {100 * rr[key]:.1f} % ({rr['counts'][key]}/{rr['episodes']}) | "
          f"{100 * oo[key]:.1f} % ({oo['counts'][key]}/{oo['episodes']}) |"
        )
  rows.append(f"| observation | {LAYOUT['real']} | {LAYOUT['ours']} |")
  return "\n".join(rows)


def main(argv=None):
  p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
  p.add_argument("--episodes", type=int, default=512)
  p.add_argument("--mazes", default="umaze,medium,large")
  p.add_argument("--out", default="docs/data/anchors/point_maze_real.json")
  args = p.parse_args(argv)
  import gymnasium_robotics
  import mujoco

  res = {
    "versions": {"mujoco": mujoco.__version__, "gymnasium_robotics": gymnasium_robotics.__version__},
    "atol_m": ATOL,
    "observation_layout": LAYOUT,
    "mazes": {maze: measure_maze(maze, args.episodes) for maze in args.mazes.split(",")},
  }
  res["disagreements"] = check(res)
  os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
  with open(args.out, "w") as f:
    json.dump(res, f, indent=1)
  print(markdown(res))
  print("check:", "PASS" if not res["disagreements"] else "FAIL: " + "; ".join(res["disagreements"]))
  print(f"wrote {args.out}")
  return 1 if res["disagreements"] else 0


if __name__ == "__main__":
  sys.exit(main())
