"""Cost of reset-by-scatter: env steps/s of a plain vmapped `env.step` against `Restarter.step`
(auto-reset from the start pools), without and with a full flat prioritized start buffer at the ratio
nearest 0.1 that the env count realises (6 of 64 slots) and horizon 10 (buffer slots restart every 10 steps).
Each is the median of `--repeats` calls of one `jit(lax.scan)` of `--steps` steps after a warm-up
(`mjx_starts.experiments.timing.median_seconds`).

  python benchmarks/restarts.py [--env fetch_reach] [--envs 64] [--steps 200] [--repeats 5]
"""

import argparse

from mjx_starts import runtime  # noqa: E402

runtime.configure()

import jax

import envs
from mjx_starts import buffers, restarts
from mjx_starts.experiments import timing


def main():
  ap = argparse.ArgumentParser()
  ap.add_argument("--env", default="fetch_reach")
  ap.add_argument("--envs", type=int, default=64)
  ap.add_argument("--steps", type=int, default=200)
  ap.add_argument("--repeats", type=int, default=5, help="timed calls per measurement (the median is reported)")
  args = ap.parse_args()
  env, n = envs.make(args.env), args.envs
  keys = jax.random.split(jax.random.PRNGKey(1), args.steps)

  def actions(k):
    return jax.random.uniform(k, (n, env.action_size), minval=-1, maxval=1)

  @jax.jit
  def plain(state, keys):
    return jax.lax.scan(lambda s, k: (jax.vmap(env.step)(s, actions(k)), None), state, keys)[0]

  start = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), n))
  t_plain = timing.median_seconds(plain, lambda: (start, keys), args.repeats)

  rows = [("plain vmapped env.step (no resets)", t_plain)]
  slots = round(0.1 * n)  # slots mode restarts whole env slots: the ratio nearest 0.1 that n envs realise
  ratio = slots / n
  for name, buf in (("restarts, no buffer", None), (f"restarts + flat prioritized buffer, {slots}/{n} slots", "flat")):
    cfg = restarts.Config(buffer=buf or "none", horizon=10, min_fill=1)
    flat = buffers.flat(4096, prioritized=True) if buf else None
    r = restarts.Restarter(env, cfg, n, flat)
    bstate = None
    if buf:  # filled once up front: training adds once per rollout, not per step
      fill = jax.jit(jax.vmap(lambda k: r.example_item(k)))(jax.random.split(jax.random.PRNGKey(2), 4096))
      bstate = jax.jit(flat.add)(flat.init(r.example_item()), fill)
    rs = jax.jit(r.init)(jax.random.PRNGKey(0), bstate)

    @jax.jit
    def run(carry, keys):
      def body(c, k):
        rs, b = c
        rs, _, b = r.step(rs, actions(k), b, ratio, 10**9)
        return (rs, b), None

      return jax.lax.scan(body, carry, keys)[0]

    rows.append((name, timing.median_seconds(run, lambda: ((rs, bstate), keys), args.repeats)))

  print(f"{args.env}, {n} envs, {args.steps} steps, {jax.devices()[0].device_kind}, median of {args.repeats}")
  for name, t in rows:
    print(f"  {name:48s} {n * args.steps / t:>10,.0f} env steps/s   x{t_plain / t:.2f} of plain")


if __name__ == "__main__":
  main()
