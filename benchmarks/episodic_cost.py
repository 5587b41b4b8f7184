"""The episodic start buffer's cost at Figure 3's size (issue 42): a training chunk of the episodic arm
against the baseline arm's, as a ratio in one process, and the episodic overhead by component.

    python benchmarks/episodic_cost.py [--seeds 4] [--warmup 4] [--repeats 5]
    python benchmarks/episodic_cost.py --isolated [--seeds 4] [--done-rate 0.08]

Both arms are `configs/paper/fig3_thrower_ppo_{baseline,episodic}.yaml` (80 envs x 25 steps per
iteration, one iteration and one evaluation per chunk) at `--seeds` seeds vmapped, on one device. Each is
first trained `--warmup` chunks, so that the episodic buffer is filled and the envs' episodes are out of
step (buffered starts run T - t steps), as in a run; then `jax.jit(jax.vmap(chunk))` of that state is
timed (`mjx_starts.experiments.timing.median_seconds`, compile excluded).

Components, each the 25-step rollout of one chunk (`rollout.collect` of the episodic arm's restarter,
random actions, from the warmed-up state) with one part of the episodic buffer's work taken out:

- recording: writing each step's snapshot and reward into the envs' trajectories;
- add_trajectories: offering the finished ones to the buffer (admission, replacement, copying);
- sample + restore: drawing `refresh` starts from the buffer each step and restoring them into the
  Thrower's `mjx.Data` (`snapshot.restore`, one `mjx.forward` each);
- rest: what the episodic arm's rollout costs beyond the baseline's with all three taken out (the
  buffered pool's bookkeeping).

`--isolated` times the buffer's own calls alone instead, with no training and no env steps: 25 calls
of `add_trajectories` (a batch of 80 Thrower trajectories of random content, each ended with
probability `--done-rate`, into a buffer first filled with such trajectories), of `sample` (`refresh`
= 10 starts) and of both, each in one `jit(vmap(lax.scan))` over `--seeds` buffers. It runs in a few
seconds, so it can time another checkout's buffers (`PYTHONPATH=<checkout>`).
"""

from mjx_starts import runtime

runtime.configure()

import argparse
import functools
import os
import platform

import jax
import jax.numpy as jnp

import envs
from mjx_starts import ppo, restarts, rollout
from mjx_starts.experiments import reproduce, timing
from mjx_starts.pools import Origin

print = functools.partial(print, flush=True)


def _cpu_name() -> str:
  try:
    with open("/proc/cpuinfo") as f:
      for line in f:
        if line.startswith("model name"):
          return line.split(":", 1)[1].strip()
  except OSError:
    pass
  return platform.processor() or "unknown"


def build(arm: str, seeds: int):
  cfg = reproduce.load_config(f"fig3_thrower_ppo_{arm}", (f"num_seeds={seeds}",))
  env = envs.make(cfg.env)
  algo = ppo.make(cfg, env)
  keys = jnp.stack([jax.random.PRNGKey(s) for s in range(seeds)])
  init = jax.jit(jax.vmap(algo.init))
  chunk = jax.jit(jax.vmap(algo.chunk))
  return cfg, env, algo, init(keys), chunk


class _NoRecord(restarts.Restarter):
  """The episodic restarter without trajectory recording (and so without adding)."""

  def record(self, state, pre, reward, done, buffer_state):
    steps = state.steps + 1
    return state.replace(steps=steps, ep_return=state.ep_return + reward), buffer_state


class _NoSample(restarts.Restarter):
  """The episodic restarter whose buffered pool is refilled with the fresh original starts (no draw, no restore)."""

  def _sample_buffered(self, key, buffer_state, template):
    k = self.refresh
    return template, jnp.zeros(k, jnp.int32), jnp.full(k, self.T, jnp.int32), Origin.original(k)


class _Bare(_NoRecord, _NoSample):
  pass


def rollout_fn(restarter, length: int, action_size: int):
  """jit(vmap(collect)) of `length` steps under uniform random actions."""

  def act(obs, k):
    return jax.random.uniform(k, (obs.shape[0], action_size), minval=-1.0, maxval=1.0), {}

  def run(rs, buf, steps, ratio, key):
    rs, buf, steps, tr = rollout.collect(restarter, act, rs, buf, steps, ratio, key, length)
    return rs, buf, tr["done"].sum()

  return jax.jit(jax.vmap(run))


def isolated(seeds: int, done_rate: float, repeats: int) -> None:
  """The buffer's calls alone at Figure 3's shapes (see the module docstring)."""
  from mjx_starts import buffers

  cfg = reproduce.load_config("fig3_thrower_ppo_episodic", (f"num_seeds={seeds}",))
  env, n, steps = envs.make(cfg.env), cfg.ppo.num_envs, cfg.ppo.unroll_length
  restarter, buffer = restarts.make(cfg.starts, env, n)
  example = restarter.example_item()
  T = restarter.T

  def random_trajs(key):
    leaves, tree = jax.tree.flatten(example)
    ks = jax.random.split(key, len(leaves) + 2)
    states = [jax.random.normal(k, (n, T) + x.shape).astype(x.dtype) for k, x in zip(ks, leaves)]
    return {
      "states": jax.tree.unflatten(tree, states),
      "rewards": jax.random.normal(ks[-2], (n, T)),
      "length": jax.random.randint(ks[-1], (n,), 1, T + 1),
      "valid": jnp.ones(n, bool),
      "class_id": jnp.full(n, -1, jnp.int32),
      "traj_id": jnp.zeros(n, jnp.int32),
      "t0": jnp.zeros(n, jnp.int32),
      "version": jnp.zeros(n, jnp.int32),
    }

  def fill(key):
    add = lambda buf, k: (buffer.add_trajectories(buf, random_trajs(k)), None)
    buf = jax.lax.scan(add, buffer.init(example), jax.random.split(key, 8))[0]
    return buf, random_trajs(jax.random.fold_in(key, 1))

  keys = jnp.stack([jax.random.PRNGKey(s) for s in range(seeds)])
  bufs, trajs = jax.jit(jax.vmap(fill))(keys)

  def scan(mode):
    def run(buf, trajs, key):
      def body(carry, k):
        buf, acc = carry
        if mode != "sample":
          buf = buffer.add_trajectories(buf, dict(trajs, valid=jax.random.uniform(k, (n,)) < done_rate))
        if mode != "add":
          items, _, _ = buffer.sample(buf, k, restarter.refresh)
          acc = acc + jax.tree.leaves(items)[0].sum()
        return (buf, acc), None

      return jax.lax.scan(body, (buf, 0.0), jax.random.split(key, steps))[0]

    return jax.jit(jax.vmap(run))

  print(f"machine: {_cpu_name()}, {os.cpu_count()} cores, jax {jax.__version__}; buffers from {buffers.__file__}")
  print(f"{steps} calls at {seeds} seeds x {n} trajectories of T = {T}, done rate {done_rate}; median of {repeats}")
  for mode in ("add", "sample", "add + sample"):
    t = timing.median_seconds(scan(mode), lambda: (bufs, trajs, keys), repeats)
    print(f"  {mode:<14} {t * 1e3:9.1f} ms")


def main(argv=None) -> int:
  ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  ap.add_argument("--seeds", type=int, default=4)
  ap.add_argument("--warmup", type=int, default=4, help="chunks trained before timing (fills the buffer)")
  ap.add_argument("--repeats", type=int, default=5, help="timed calls per measurement (the median is reported)")
  ap.add_argument("--no-components", action="store_true", help="only the two chunks")
  ap.add_argument("--isolated", action="store_true", help="only the buffer's calls, alone (no training)")
  ap.add_argument("--done-rate", type=float, default=0.08, help="--isolated: share of the batch that ended")
  args = ap.parse_args(argv)
  if args.isolated:
    isolated(args.seeds, args.done_rate, args.repeats)
    return 0

  arms = {}
  for arm in ("baseline", "episodic"):
    cfg, env, algo, ts, chunk = build(arm, args.seeds)
    for _ in range(args.warmup):
      ts, _ = chunk(ts)
    jax.block_until_ready(ts)
    arms[arm] = (cfg, env, algo, ts, chunk)

  times = {
    arm: timing.median_seconds(chunk, lambda ts=ts: (ts,), args.repeats) for arm, (_, _, _, ts, chunk) in arms.items()
  }
  cfg, env, algo, ts, _ = arms["episodic"]
  fill = jnp.mean(jnp.sum(ts.start_buffer.occupied, axis=(1, 2)))
  print(f"machine: {_cpu_name()}, {os.cpu_count()} cores, jax {jax.__version__}, backend {jax.default_backend()}")
  print(
    f"Figure 3 at {args.seeds} seeds x {cfg.ppo.num_envs} envs x {cfg.ppo.unroll_length} steps per chunk, "
    f"after {args.warmup} warm-up chunks (episodic buffer: {float(fill):.0f} of "
    f"{cfg.starts.num_main * (1 + cfg.starts.num_sub)} slots filled); median of {args.repeats}"
  )
  print(f"  chunk, baseline arm   {times['baseline'] * 1e3:9.1f} ms")
  print(f"  chunk, episodic arm   {times['episodic'] * 1e3:9.1f} ms")
  print(f"  ratio episodic / baseline: {times['episodic'] / times['baseline']:.2f}x")
  if args.no_components:
    return 0

  p = cfg.ppo
  L = p.unroll_length
  base_cfg, base_env, _, base_ts, _ = arms["baseline"]
  base_r, _ = restarts.make(base_cfg.starts, base_env, p.num_envs)
  epi_r, buffer = restarts.make(cfg.starts, env, p.num_envs)
  no_add = buffer._replace(add_trajectories=lambda state, trajs: state)
  variants = {
    "baseline": (base_r, base_ts),
    "episodic": (epi_r, ts),
    "no add_trajectories": (restarts.Restarter(env, cfg.starts, p.num_envs, no_add), ts),
    "no recording": (_NoRecord(env, cfg.starts, p.num_envs, buffer), ts),
    "no sample + restore": (_NoSample(env, cfg.starts, p.num_envs, buffer), ts),
    "none of the three": (_Bare(env, cfg.starts, p.num_envs, buffer), ts),
  }
  keys = jnp.stack([jax.random.PRNGKey(100 + s) for s in range(args.seeds)])
  roll = {}
  for name, (r, state) in variants.items():
    fn = rollout_fn(r, L, env.action_size)
    args_ = (state.restarts, state.start_buffer, state.steps, state.ratio, keys)
    roll[name] = timing.median_seconds(fn, lambda a=args_: a, args.repeats)
  dones = float(jnp.mean(rollout_fn(epi_r, L, env.action_size)(*args_)[2]))
  print(f"\n  rollout of one chunk ({L} steps, random actions; {dones:.0f} episodes end in it per seed):")
  for name, t in roll.items():
    print(f"    {name:<22} {t * 1e3:9.1f} ms")
  parts = {
    "recording": roll["no add_trajectories"] - roll["no recording"],
    "add_trajectories": roll["episodic"] - roll["no add_trajectories"],
    "sample + restore": roll["episodic"] - roll["no sample + restore"],
    "rest": roll["none of the three"] - roll["baseline"],
  }
  extra = times["episodic"] - times["baseline"]
  print(f"\n  episodic overhead per chunk: {extra * 1e3:.1f} ms; by component (rollout differences):")
  for name, t in parts.items():
    print(f"    {name:<22} {t * 1e3:9.1f} ms  ({t / times['baseline']:6.1%} of the baseline chunk)")
  return 0


if __name__ == "__main__":
  raise SystemExit(main())
