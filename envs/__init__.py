"""MJX environments and the one registry that names them.

`make(name, **kwargs)` builds an env; its attribute `env.episode_length` is its time limit T, enforced
as a truncation by `mjx_starts.restarts` (envs never truncate themselves, as in Brax). `DIAL` names the
difficulty dial's settings (harder and harder FetchReach and PointMass, docs/dial.md), `DIAL_NAMES` all;
`MAZE_NAMES` the PointMazes and their hard variants (envs/point_maze.py).
Importing `envs` sets the XLA:CPU flags when JAX has not started yet and keeps MJX's import quiet
(`envs.xla_cpu`), so vmapped MJX is fast from a user's own script too, and gives JAX the
``device_put_replicated`` that Brax's trainers call (`envs.brax_compat`).
"""

from __future__ import annotations

import importlib
import warnings

from envs import xla_cpu as _xla_cpu

_xla_cpu.apply_on_import()

from envs import brax_compat as _brax_compat  # noqa: E402  (after the XLA flags)

_brax_compat.install_on_import()  # Brax 0.14's trainers call jax.device_put_replicated, which JAX 0.10 removed

from envs import maze as _maze  # noqa: E402  (maps and time limits only: numpy, no MuJoCo or JAX)

# name -> (module, class, time limit T, constructor kwargs)
_REGISTRY = {
  "point_mass": ("envs.point_mass", "PointMass", 50, {}),
  "point_mass_sparse": ("envs.point_mass", "PointMass", 50, {"sparse": True}),
  # the `make train` demo: sparse, walls, a start box near the left wall 0.9 from a fixed goal (envs/point_mass.py)
  "point_mass_far": (
    "envs.point_mass",
    "PointMass",
    50,
    {
      "sparse": True,
      "walls": True,
      "n_frames": 4,
      "damping": 2.0,
      "start": (-0.8, 0.0),
      "start_noise": 0.05,
      "goal": (0.1, 0.0),
      "goal_noise": 0.0,
    },
  ),
  "fetch_reach": ("envs.fetch_reach", "FetchReach", 50, {}),
  "fetch_reach_joints": ("envs.fetch_reach_joints", "FetchReachJoints", 50, {}),
  "thrower": ("envs.thrower", "Thrower", 100, {}),
  # the goal further from the cup and Gym's torque cost: random hits 7x rarer (envs/thrower.py, "Variants")
  "thrower_hard": ("envs.thrower", "Thrower", 100, {"goal_center": (0.55, -0.10), "ctrl_cost": 2e-3}),
}
# Gymnasium-Robotics' sparse PointMaze_{UMaze,Medium,Large}-v3 with their time limits (envs/point_maze.py), and
# the hard variants: start and goal fixed in the maze's farthest pair of cells (envs/maze.py, HARD_CELLS)
MAZE_NAMES = tuple(f"point_maze_{m}{v}" for m in _maze.EPISODE_LENGTH for v in ("", "_hard"))
for _name, _length in _maze.EPISODE_LENGTH.items():
  _start, _goal = _maze.HARD_CELLS[_name]
  _REGISTRY[f"point_maze_{_name}"] = ("envs.point_maze", "PointMaze", _length, {"maze": _name})
  _REGISTRY[f"point_maze_{_name}_hard"] = (
    "envs.point_maze",
    "PointMaze",
    _length,
    {"maze": _name, "start_cell": _start, "goal_cell": _goal},
  )
# The difficulty dial (docs/dial.md): per base env, settings in declared order of difficulty, from the most to
# the least frequent goal touches of a uniform-random policy (`python benchmarks/env_speed.py --rates --envs
# dial`). Each is a registry name: the base env's entry with these constructor kwargs on top. Every setting
# keeps the base env's no-solved-start rule (tests/test_dial.py).
DIAL = {
  # FetchReach's goal radius `distance_threshold` (m; the name says mm), goals as the paper's (target_range 0.15)
  "fetch_reach": {
    "fetch_reach_r050": {"distance_threshold": 0.05},
    "fetch_reach_r030": {"distance_threshold": 0.03},
    "fetch_reach_r015": {"distance_threshold": 0.015},
    "fetch_reach_r007": {"distance_threshold": 0.007},
  },
  # the demo's start-to-goal distance (the name says hundredths; point_mass_far itself is 0.9): the goal at
  # (-0.8 + d, 0), the start box's centre at (-0.8, 0), goal radius 0.1
  "point_mass_far": {
    "point_mass_far_d22": {"goal": (-0.58, 0.0)},
    "point_mass_far_d30": {"goal": (-0.5, 0.0)},
    "point_mass_far_d40": {"goal": (-0.4, 0.0)},
    "point_mass_far_d50": {"goal": (-0.3, 0.0)},
  },
}
for _base, _settings in DIAL.items():
  _module, _cls, _length, _defaults = _REGISTRY[_base]
  for _name, _kwargs in _settings.items():
    _REGISTRY[_name] = (_module, _cls, _length, {**_defaults, **_kwargs})
DIAL_NAMES = tuple(name for settings in DIAL.values() for name in settings)

_BRAX = {
  "halfcheetah": 1000,
  "walker2d": 1000,
  "humanoid": 1000,
  "hopper": 1000,
  "ant": 1000,
  "inverted_pendulum": 1000,
  "inverted_double_pendulum": 1000,
  "reacher": 1000,
}

NAMES = tuple(sorted(set(_REGISTRY) | set(_BRAX)))


def make(name: str, **kwargs):
  """The env called `name` (one of `NAMES`), with its time limit as `env.episode_length`."""
  if name in _BRAX:
    from brax import envs as brax_envs

    with warnings.catch_warnings():  # Brax's notice that its own pipelines are unmaintained: we use its MJX envs only
      warnings.filterwarnings("ignore", message="Brax System, piplines and environments", category=UserWarning)
      env = brax_envs.get_environment(name, backend="mjx", **kwargs)
    env.episode_length = _BRAX[name]
    return env
  if name not in _REGISTRY:
    raise ValueError(f"env: unknown name {name!r}; allowed: {', '.join(NAMES)}")
  module, cls, length, defaults = _REGISTRY[name]
  env = getattr(importlib.import_module(module), cls)(**{**defaults, **kwargs})
  env.episode_length = length
  return env
