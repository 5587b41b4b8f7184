"""PPO throughput on halfcheetah with Brax PPO's published hyperparameters, in one process, one device.

  (a) raw env steps/s: vmapped `env.step` with random actions, no resets;
  (b) our PPO, no start buffer (configs/halfcheetah_fast.yaml); (c) our PPO with the flat TD-prioritized
      buffer at ratio 0.1 (configs/halfcheetah_fast_prioritized.yaml);
  (d) `brax.training` PPO (with a shim for the removed `jax.device_put_replicated`).
For b, c, d: training steps/s with evaluation excluded, and the wall-clock of a whole run of
`--steps` steps with 3 evaluations, compile included. Prints the ratios b/d, c/b, b/a, wall(b)/wall(d).
Steps/s of a and b, c: the median of `--repeats` calls after a warm-up (`mjx_starts.experiments.timing`), of 1000
random steps (a) or of one chunk's iterations without its evaluation (b, c); d: Brax's own
`training/sps` of its training epochs after the first (which compiles), their median.

  python benchmarks/throughput.py [--parts abc|d] [--envs 2048] [--steps 8500000] [--repeats 3]
                                 [--eval-episodes N]  # b, c, d: evaluation episodes (default 128)
"""

import argparse
import json
import os
import statistics

from mjx_starts import runtime

runtime.configure()

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

import jax
import jax.numpy as jnp

import envs
from mjx_starts import config, ppo
from mjx_starts.experiments import timing

UNROLL, BATCH, MINIBATCHES, EPOCHS = 20, 512, 32, 8  # Brax PPO halfcheetah


def raw(env, n, repeats, steps=1000):
  state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), n))

  @jax.jit
  def run(state, key):
    def body(s, k):
      a = jax.random.uniform(k, (n, env.action_size), minval=-1, maxval=1)
      return jax.vmap(env.step)(s, a), None

    return jax.lax.scan(body, state, jax.random.split(key, steps))[0]

  keys = iter(jax.random.split(jax.random.PRNGKey(1), repeats + 1))
  return n * steps / timing.median_seconds(run, lambda: (state, next(keys)), repeats)


def ours(n, steps, buffer: bool, batch: int, repeats: int, eval_episodes=None):
  unroll = UNROLL * batch * MINIBATCHES // n  # Brax collects batch*minibatches sequences of UNROLL steps
  per_iter = n * unroll
  iters = -(-steps // (3 * per_iter))
  # The fast presets hold the PPO settings (Brax parity: nets, tanh-normal, GAE segments, ...); c adds the
  # flat TD-prioritized buffer at ratio 0.1, horizon 10.
  path = os.path.join(ROOT, "configs", "halfcheetah_fast_prioritized.yaml" if buffer else "halfcheetah_fast.yaml")
  cfg = config.load(
    path,
    (
      f"ppo.num_envs={n}",
      f"ppo.unroll_length={unroll}",
      f"ppo.num_minibatches={MINIBATCHES}",
      f"ppo.update_epochs={EPOCHS}",
      f"eval.every={iters * per_iter}",
      f"total_steps={3 * iters * per_iter}",
      # with a buffer, the ratio nearest 0.1 that n env slots realise exactly (205/2048 at 2048 envs)
      *((f"starts.ratio={round(0.1 * n) / n!r}",) if buffer else ()),
      *((f"eval.episodes={eval_episodes}",) if eval_episodes else ()),
    ),
  )
  env = envs.make(cfg.env)

  def whole_run():
    algo = ppo.make(cfg, env)
    chunk = jax.jit(algo.chunk, donate_argnums=0)
    ts = jax.jit(algo.init)(jax.random.PRNGKey(0))
    for _ in range(algo.num_chunks):
      ts, m = jax.block_until_ready(chunk(ts))
    return algo, ts, m

  wall, (algo, ts, m) = timing.wall_seconds(whole_run)
  # Steps/s without evaluation: `iterate` (one chunk's iterations, compiled separately) from the end state.
  sps = iters * per_iter / timing.median_seconds(jax.jit(algo.iterate), lambda: (ts,), repeats)
  return {"sps": sps, "wall": wall, "steps": int(m["steps"]), "eval_return": float(m["eval_return"])}


def brax_ppo(n, steps, batch: int, eval_episodes=None):
  if not hasattr(jax, "device_put_replicated"):  # removed from JAX; Brax PPO still calls it
    jax.device_put_replicated = lambda x, devices: jax.tree.map(lambda a: jnp.stack([a] * len(devices)), x)
  from brax import envs as brax_envs
  from brax.training.agents.ppo import train as brax_train

  sps = []

  def progress(step, metrics):
    if "training/sps" in metrics:
      sps.append(float(metrics["training/sps"]))

  env = brax_envs.get_environment("halfcheetah", backend="mjx")
  wall, (_, _, metrics) = timing.wall_seconds(
    lambda: brax_train.train(
      environment=env,
      num_timesteps=steps,
      num_evals=3,
      reward_scaling=1,
      episode_length=1000,
      normalize_observations=True,
      action_repeat=1,
      unroll_length=UNROLL,
      num_minibatches=MINIBATCHES,
      num_updates_per_batch=EPOCHS,
      discounting=0.95,
      learning_rate=6e-4,
      entropy_cost=1e-2,
      num_envs=n,
      batch_size=batch,
      seed=0,
      progress_fn=progress,
      **({"num_eval_envs": eval_episodes} if eval_episodes else {}),
    )
  )
  # Brax times each training epoch itself; the first one compiles, as our warm-up call does.
  warm = sps[1:] or sps
  return {
    "sps": statistics.median(warm) if warm else float("nan"),
    "wall": wall,
    "steps": steps,
    "eval_return": float(metrics.get("eval/episode_reward", float("nan"))),
  }


def main():
  ap = argparse.ArgumentParser()
  ap.add_argument("--parts", default="abcd")
  ap.add_argument("--envs", type=int, default=2048)
  ap.add_argument("--steps", type=int, default=8_500_000)
  ap.add_argument("--json", default=None)
  ap.add_argument("--batch", type=int, default=BATCH, help="Brax batch_size (smaller only for a CPU smoke test)")
  ap.add_argument("--repeats", type=int, default=3, help="timed calls per steps/s measurement (the median)")
  ap.add_argument("--eval-episodes", type=int, default=None, help="b, c, d: evaluation episodes (default 128)")
  args = ap.parse_args()
  env = envs.make("halfcheetah")
  res = {"device": str(jax.devices()[0].device_kind), "envs": args.envs}
  if "a" in args.parts:
    res["a_raw_sps"] = raw(env, args.envs, args.repeats)
    print(f"(a) raw env steps/s: {res['a_raw_sps']:,.0f}", flush=True)
  if "b" in args.parts:
    res["b"] = ours(
      args.envs, args.steps, buffer=False, batch=args.batch, repeats=args.repeats, eval_episodes=args.eval_episodes
    )
    print("(b) ours, no buffer:", res["b"], flush=True)
  if "c" in args.parts:
    res["c"] = ours(
      args.envs, args.steps, buffer=True, batch=args.batch, repeats=args.repeats, eval_episodes=args.eval_episodes
    )
    print("(c) ours, flat prioritized, ratio 0.1:", res["c"], flush=True)
  if "d" in args.parts:
    res["d"] = brax_ppo(args.envs, args.steps, args.batch, args.eval_episodes)
    print("(d) brax PPO:", res["d"], flush=True)
  if "b" in res and "d" in res:
    print(
      f"b/d = {res['b']['sps'] / res['d']['sps']:.2f}   wall(b)/wall(d) = {res['b']['wall'] / res['d']['wall']:.2f}"
    )
  if "b" in res and "c" in res:
    print(f"c/b = {res['c']['sps'] / res['b']['sps']:.2f}")
  if "b" in res and "a_raw_sps" in res:
    print(f"b/a = {res['b']['sps'] / res['a_raw_sps']:.2f}")
  if args.json:
    with open(args.json, "w") as f:
      json.dump(res, f, indent=1)


if __name__ == "__main__":
  main()
