"""Env throughput: env steps/s with uniform-random actions inside ``jit(lax.scan)``, per env count.

Compares our FetchReach, FetchReachJoints and Thrower with Brax's MJX halfcheetah in the same run, and
with native MuJoCo (C, one CPU core, ``mj_step`` × the env's substeps with random ``ctrl``) on the
same model. Native numbers are physics only (the env's own logic is not replicated), stepped from a
Python loop (``mujoco.rollout`` measured slower here for these small models because it records every
state).

    python benchmarks/env_speed.py                          # 1 and 64 envs (the CPU default)
    python benchmarks/env_speed.py --num-envs 1,64,4096     # the GPU table
    python benchmarks/env_speed.py --envs thrower --steps 200
    python benchmarks/env_speed.py --rates                  # random/zero-policy success rates, no timing
    python benchmarks/env_speed.py --rates --envs fetch_reach_joints
    python benchmarks/env_speed.py --rates --envs dial --json rates.json   # every setting of envs.DIAL
    python benchmarks/env_speed.py --rates --envs mazes     # the PointMazes and their hard variants
    python benchmarks/env_speed.py --rates --envs mypkg.tasks:make_task    # your own env (`make_env`)

Time per call of ``--steps`` steps: the median of ``--repeats`` calls after a warm-up call that
compiles (``mjx_starts.experiments.timing.median_seconds``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys

from mjx_starts import runtime  # noqa: E402

runtime.configure()

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from mjx_starts.experiments import timing  # noqa: E402


def make_env(name: str):
  """A registry name of `envs`, ``halfcheetah`` (Brax's), or ``module:factory`` for your own env:
  ``factory()`` returns a Brax-style env with `episode_length` set, whose `state.metrics["success"]` is 1
  where the state is at the goal (what `--rates` counts)."""
  if ":" in name:
    import importlib

    module, _, attr = name.partition(":")
    env = getattr(importlib.import_module(module), attr)()
    if not hasattr(env, "episode_length"):
      raise ValueError(f"--envs {name}: the env has no episode_length; set it (its time limit T) in {attr}()")
    return env
  if name == "halfcheetah":
    from brax import envs as brax_envs

    return brax_envs.get_environment("halfcheetah", backend="mjx")
  import envs

  return envs.make(name)


def mjx_steps_per_s(env, num_envs: int, steps: int, repeats: int) -> float:
  """Env steps/s of ``num_envs`` vmapped envs in one ``lax.scan`` of ``steps`` steps."""
  reset = jax.jit(jax.vmap(env.reset))

  @jax.jit
  def run(state, key):
    def body(s, k):
      a = jax.random.uniform(k, (num_envs, env.action_size), minval=-1.0, maxval=1.0)
      return jax.vmap(env.step)(s, a), ()

    return jax.lax.scan(body, state, jax.random.split(key, steps))[0]

  state = reset(jax.random.split(jax.random.PRNGKey(0), num_envs))
  keys = iter(jax.random.split(jax.random.PRNGKey(1), repeats + 1))
  return num_envs * steps / timing.median_seconds(run, lambda: (state, next(keys)), repeats)


def native_steps_per_s(env, repeats: int, steps: int = 5000) -> float:
  """Env steps/s of native MuJoCo on one core: ``n_substeps`` × ``mj_step`` with random ctrl,
  ``steps`` env steps per timed call."""
  model = env.mj_model if hasattr(env, "mj_model") else env.sys.mj_model
  n_sub = int(getattr(env, "n_substeps", getattr(env, "_n_frames", 1)))
  data = mujoco.MjData(model)
  mujoco.mj_forward(model, data)
  rng = np.random.default_rng(0)
  lo, hi = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
  lim = model.actuator_ctrllimited.astype(bool)
  lo, hi = np.where(lim, lo, -1.0), np.where(lim, hi, 1.0)
  ctrls = rng.uniform(lo, hi, size=(1000, model.nu))

  def run():
    for i in range(steps):
      data.ctrl[:] = ctrls[i % 1000]
      for _ in range(n_sub):
        mujoco.mj_step(model, data)
      if i % 200 == 199:  # keep the arm in its range of motion, as episodes do
        mujoco.mj_resetData(model, data)

  return steps / timing.median_seconds(run, repeats=repeats)


def brax_substeps(env) -> int:
  return int(getattr(env, "_n_frames", getattr(env, "n_substeps", 1)))


def success_rates(names, num_episodes: int, chunk: int = 512, policies=("random", "zero")) -> dict:
  """Random- and zero-policy episode success rates (FetchReach, FetchReachJoints, the PointMazes: success
  at the last of the T steps, and the share of episodes that touch the goal region at any step; Thrower:
  a goal hit within 100 steps), printed and returned as ``{name: {policy: {"episodes", "end", "touch"}}}`` (shares;
  Thrower has no "touch")."""
  out = {}
  for name in names:
    env = make_env(name)
    T = env.episode_length

    @jax.jit
    def run(key, scale):
      k0, k1 = jax.random.split(key)
      s = jax.vmap(env.reset)(jax.random.split(k0, chunk))

      def body(c, k):
        s, hits = c
        a = scale * jax.random.uniform(k, (chunk, env.action_size), minval=-1.0, maxval=1.0)
        s = jax.vmap(env.step)(s, a)
        return (s, hits + s.metrics["success"]), ()

      (s, hits), _ = jax.lax.scan(body, (s, jnp.zeros(chunk)), jax.random.split(k1, T))
      success = hits.sum() if name.startswith("thrower") else s.metrics["success"].sum()
      return success, jnp.sum(hits > 0)

    out[name] = {}
    for policy, scale in (("random", 1.0), ("zero", 0.0)):
      if policy not in policies:
        continue
      n_chunks = max(1, num_episodes // chunk)
      counts = [run(jax.random.PRNGKey(1000 + c), scale) for c in range(n_chunks)]
      total, touched = (sum(float(c[i]) for c in counts) for i in (0, 1))
      n = n_chunks * chunk
      out[name][policy] = {"episodes": n, "end": total / n}
      line = f"{name:18s} {policy:6s} policy: {total:.0f}/{n} episodes succeed ({total / n:.3%})"
      if not name.startswith("thrower"):  # the goal region reached at any step, not only at the last
        line += f"; {touched:.0f}/{n} touch the goal ({touched / n:.1%})"
        out[name][policy]["touch"] = touched / n
      print(line, flush=True)
  return out


def env_names(spec: str) -> list:
  """Comma-separated env names; ``dial`` stands for every setting of ``envs.DIAL``, in its order, ``mazes``
  for every PointMaze (``envs.MAZE_NAMES``)."""
  import envs

  groups = {"dial": envs.DIAL_NAMES, "mazes": envs.MAZE_NAMES}
  return [n for part in spec.split(",") for n in groups.get(part, (part,))]


def main(argv=None) -> int:
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("--envs", default="fetch_reach,fetch_reach_joints,thrower,halfcheetah")
  p.add_argument("--num-envs", default="1,64", help="comma-separated env counts, e.g. 1,64,4096")
  p.add_argument("--steps", type=int, default=100, help="scan length per timed call")
  p.add_argument("--repeats", type=int, default=5, help="timed calls per measurement (the median is reported)")
  p.add_argument("--no-native", action="store_true")
  p.add_argument("--rates", action="store_true", help="print random/zero-policy success rates and exit")
  p.add_argument("--episodes", type=int, default=4096, help="episodes per policy for --rates")
  p.add_argument("--json", default=None, help="with --rates: also write the rates to this JSON file")
  p.add_argument("--policies", default="random,zero", help="with --rates: the policies to run (random, zero)")
  args = p.parse_args(argv)

  if args.rates:
    names = [n for n in env_names(args.envs) if n != "halfcheetah"]
    rates = success_rates(names, args.episodes, policies=tuple(args.policies.split(",")))
    if args.json:
      with open(args.json, "w") as f:
        json.dump(rates, f, indent=1)
    return 0

  counts = [int(c) for c in args.num_envs.split(",")]
  names = env_names(args.envs)
  dev = jax.devices()[0]
  print(
    f"# jax {jax.__version__} on {dev.platform} ({dev.device_kind}), mujoco {mujoco.__version__}, "
    f"{os.cpu_count()} CPU cores; XLA_FLAGS={os.environ.get('XLA_FLAGS', '')}"
  )
  print(f"# env steps/s, uniform-random actions, jit(lax.scan) of {args.steps} steps, median of {args.repeats}")
  header = f"{'env':18s} {'substeps':>8s} " + " ".join(f"{f'{n} envs':>12s}" for n in counts)
  header += f" {'native 1 core':>14s}" if not args.no_native else ""
  print(header)
  for name in names:
    env = make_env(name)
    row = f"{name:18s} {brax_substeps(env):8d} "
    for n in counts:
      sps = mjx_steps_per_s(env, n, args.steps, args.repeats)
      row += f" {sps:12,.0f}"
    if not args.no_native:
      row += f" {native_steps_per_s(env, args.repeats):14,.0f}"
    print(row, flush=True)
  return 0


if __name__ == "__main__":
  sys.exit(main())
