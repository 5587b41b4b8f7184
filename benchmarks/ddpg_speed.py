"""DDPG throughput on the CPU: ours (one vmapped program over all seeds) beside Stable-Baselines3's.

Ours: the Figure 2 DDPG config (FetchReach, 10 envs x 50 steps, 250 gradient steps of batch 256 per
iteration: 0.5 gradient steps per env step; TD3's twin critics and delayed actor since #31), `--seeds`
seeds vmapped in one program; one chunk of `--iters` iterations timed after a warm-up
(`mjx_starts.experiments.timing.median_seconds`, with updates active and the replay filled). The same program with 1
gradient step per iteration gives the rollout's share; the difference is the gradient steps' cost.
Reported: env steps/s and gradient steps/s for the whole machine and per seed.

SB3 (`--sb3`, needs `make anchors`; `--sb3-algo ddpg,td3` for both): `benchmarks/anchors/sb3.py` on our
FetchReach through native MuJoCo, one process per core (`--sb3-procs`, default: the cores), 1 torch
thread each, the same replay ratio and batch; its training env steps/s (evaluation excluded) per
process, summed.

`--cpu-devices N` (default: one per core, what `train.py` uses): XLA:CPU runs one program on one core;
with N host devices (``--xla_force_host_platform_device_count=N``) the seeds are sharded over them, as
`train.py` does by default (README, "Several devices"), and N cores work. `--cpu-devices 1` is the
one-device program.

  python benchmarks/ddpg_speed.py [--seeds 6] [--iters 8] [--repeats 3] [--cpu-devices 1] [--one-device-too] [--sb3]
      [--json out.json]
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile

from mjx_starts import runtime


def _cpu_devices() -> int:
  """`--cpu-devices` read before JAX starts (the flag must be in XLA_FLAGS by then); default: one per core,
  as `train.py` runs."""
  for i, a in enumerate(sys.argv):
    if a == "--cpu-devices":
      return int(sys.argv[i + 1])
    if a.startswith("--cpu-devices="):
      return int(a.split("=", 1)[1])
  return runtime.cpu_devices()


runtime.configure({runtime.DEVICE_COUNT: str(_cpu_devices())})

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec as P

import envs
from mjx_starts import config, ddpg
from mjx_starts.experiments import timing

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONFIG = os.path.join(ROOT, "configs", "paper", "fig2_fetch_reach_ddpg_baseline.yaml")


def ours(seeds: int, iters: int, repeats: int, overrides=(), devices: int = 1) -> dict:
  """Seconds per env step and per gradient step of one vmapped program of `seeds` runs, sharded over
  `devices` devices."""
  out = {}
  for upd in (None, 1):
    extra = [f"eval.every={iters * 500}", *overrides] + ([f"ddpg.updates_per_step={upd}"] if upd else [])
    cfg = config.load(CONFIG, extra)
    algo = ddpg.make(cfg, envs.make(cfg.env))
    ts = jax.jit(jax.vmap(algo.init))(jax.random.split(jax.random.PRNGKey(0), seeds))
    ts = ts.replace(steps=ts.steps + cfg.ddpg.warmup_steps)  # updates active from the first iteration
    if devices > 1:
      ts = jax.device_put(ts, NamedSharding(Mesh(np.array(jax.devices()[:devices]), ("d",)), P("d")))
    it = jax.jit(jax.vmap(algo.iterate))
    ts = jax.block_until_ready(it(ts)[0])  # compile, and fill the replay with one chunk
    seconds = timing.median_seconds(it, lambda: (ts,), repeats)
    env_steps = seeds * algo.steps_per_iter * algo.iters_per_chunk
    grad_steps = seeds * cfg.ddpg.updates_per_step * algo.iters_per_chunk
    out["rollout_only" if upd else "full"] = {"seconds": seconds, "env_steps": env_steps, "grad_steps": grad_steps}
  full, roll = out["full"], out["rollout_only"]
  rollout_s = roll["seconds"] * full["env_steps"] / roll["env_steps"]
  return {
    "seeds": seeds,
    "devices": devices,
    "env_steps_per_s": full["env_steps"] / full["seconds"],
    "env_steps_per_s_per_seed": full["env_steps"] / full["seconds"] / seeds,
    "grad_steps_per_s": full["grad_steps"] / full["seconds"],
    "rollout_share": min(1.0, rollout_s / full["seconds"]),
    "raw": out,
  }


def sb3(procs: int, steps: int, algo: str = "ddpg") -> dict:
  """SB3's `algo` (ddpg or td3), `procs` processes at once, each `steps` training steps; their steps/s summed.

  Each process's rate is taken over its steady state: from its first evaluation after the 1,000 warm-up
  steps (2,000) to its last (`steps`), training time only, so that every step counted runs at the same
  replay ratio as ours (the warm-up's steps have no gradient steps)."""
  py = os.path.join(ROOT, ".venv-anchors", "bin", "python")
  if not os.path.exists(py):
    raise SystemExit("--sb3 needs the anchors environment: make anchors")
  if steps < 4000 or steps % 2000:
    raise SystemExit(f"--sb3-steps must be a multiple of 2,000 and >= 4,000, got {steps}")
  tmp = tempfile.mkdtemp()
  script = os.path.join(ROOT, "benchmarks", "anchors", "sb3.py")
  cmd = lambda s: (
    [py, script, "--env", "ours", "--algo", algo, "--seeds", str(s), "--steps", str(steps)]
    + ["--eval-every", "2000", "--eval-episodes", "1", "--out", tmp]
  )
  running = [subprocess.Popen(cmd(s), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE) for s in range(procs)]
  for p in running:
    _, err = p.communicate()
    if p.returncode:
      raise SystemExit(f"SB3 process failed (rc {p.returncode}): {err.decode()[-2000:]}")
  rates = []
  for name in sorted(os.listdir(tmp)):
    evals = json.load(open(os.path.join(tmp, name)))["evals"]
    first = next(e for e in evals if e["step"] == 2000)
    last = evals[-1]
    rates.append((last["step"] - first["step"]) / (last["train_wall_s"] - first["train_wall_s"]))
  return {"algo": algo, "procs": procs, "steps": steps, "per_process": rates, "env_steps_per_s": sum(rates)}


def main():
  parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  parser.add_argument("--seeds", type=int, default=6)
  parser.add_argument("--cpu-devices", type=int, default=runtime.cpu_devices(), help="host devices to shard over")
  parser.add_argument("--iters", type=int, default=8, help="iterations (500 env steps each) per timed call")
  parser.add_argument("--repeats", type=int, default=3)
  parser.add_argument("--sb3", action="store_true", help="also time SB3 DDPG (needs make anchors)")
  parser.add_argument("--sb3-procs", type=int, default=os.cpu_count())
  parser.add_argument("--sb3-steps", type=int, default=6000)
  parser.add_argument("--sb3-algo", default="ddpg", help="ddpg, td3, or both (ddpg,td3), each timed in turn")
  parser.add_argument("--one-device-too", action="store_true", help="also time the one-device program, same process")
  parser.add_argument("--json", default=None)
  parser.add_argument("overrides", nargs="*", help="config overrides for ours, e.g. ddpg.exploration=gaussian")
  args = parser.parse_args()
  result = {"machine": f"{os.cpu_count()} cores, jax {jax.__version__}, {jax.devices()[0].device_kind}"}
  if args.seeds % args.cpu_devices:
    parser.error(f"--seeds {args.seeds} must be a multiple of --cpu-devices {args.cpu_devices}")
  layouts = [args.cpu_devices] + ([1] if args.cpu_devices > 1 and args.one_device_too else [])
  for n in layouts:
    key = "ours" if n == args.cpu_devices else "ours_one_device"
    result[key] = o = ours(args.seeds, args.iters, args.repeats, args.overrides, n)
    print(
      f"ours: {args.seeds} seeds on {n} device(s), {o['env_steps_per_s']:.0f} env steps/s whole machine "
      f"({o['env_steps_per_s_per_seed']:.0f} per seed), {o['grad_steps_per_s']:.0f} gradient steps/s, "
      f"rollout {100 * o['rollout_share']:.0f} % of the time"
    )
  o = result["ours"]
  if args.sb3:
    for algo in args.sb3_algo.split(","):
      key = "sb3" if algo == "ddpg" else f"sb3_{algo}"
      result[key] = s = sb3(args.sb3_procs, args.sb3_steps, algo)
      print(
        f"sb3 {algo}: {s['procs']} processes, {s['env_steps_per_s']:.0f} env steps/s whole machine "
        f"(per process {', '.join(f'{r:.0f}' for r in s['per_process'])}); ours / sb3 = "
        f"{o['env_steps_per_s'] / s['env_steps_per_s']:.1f}"
      )
  if args.json:
    with open(args.json, "w") as f:
      json.dump(result, f, indent=1)


if __name__ == "__main__":
  sys.exit(main())
