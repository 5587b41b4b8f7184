"""Learning comparison: our PPO against `brax.training`'s PPO, same env, hyperparameters and networks.

Both train in one process on a Brax MJX env; each prints its evaluation return against env steps,
mean and standard error over seeds. Ours runs all seeds of a variant as one vmapped program
(`jax.vmap(algo.train)`); Brax's PPO runs its seeds one after another.

Variants of ours (`--variants`, comma-separated):
  today          the paper's Baselines-style PPO (config defaults: 2 x 64 tanh, clipped Gaussian with a
                 free log-std, grad clip 0.5, Adam eps 1e-5, clip 0.2, obs statistics after the update,
                 GAE over the whole unroll computed once, truncations bootstrapped)
  parity         today with every difference X below switched on
  today+X        today with difference X switched on;  parity-X: parity with X switched off
  fast           configs/halfcheetah_fast.yaml's PPO settings (layer sizes: the preset's)
Differences X (see `switches`): net (policy/value sizes, swish, LeCun-uniform init; its halves: sizes,
swish), dist (tanh_normal),
clip_grad (no gradient clipping), obs_stats (statistics updated before the update), segments (GAE over
`unroll_length`-step segments, recomputed with the current value net per minibatch), mask (truncated TD
errors zeroed), td_lambda (Brax's advantage), adam_eps (1e-8), clip_eps (0.3). Join several with +/-.

  python benchmarks/learning.py --preset cpu --json /tmp/learning_cpu.json --png /tmp/learning_cpu.png
  python benchmarks/learning.py --preset cpu --only ours --variants today+dist,today+net+dist,parity-dist
  python benchmarks/learning.py --preset gpu --only brax --seeds 1 --json brax.json  # halfcheetah, 8.5 M steps
  python benchmarks/learning.py --preset gpu --only ours --seeds 1 --json ours.json
  python benchmarks/learning.py --merge brax.json ours.json --png curves.png
  ... --final-eval  # also evaluate each seed's final policy both ways (mode and sampled actions)
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import os

from mjx_starts import runtime  # noqa: E402

runtime.configure()  # XLA:CPU flags before JAX starts (mjx_starts/runtime.py)

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import envs  # noqa: E402
from mjx_starts import config, evaluate, ppo  # noqa: E402
from mjx_starts.experiments import timing

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@dataclasses.dataclass(frozen=True)
class Preset:
  """Brax PPO's arguments; ours are derived from them (one update = batch * minibatches segments)."""

  env: str
  num_envs: int
  num_timesteps: int
  num_evals: int  # Brax's count, the evaluation at step 0 included
  unroll_length: int = 20
  batch_size: int = 512
  num_minibatches: int = 32
  num_updates_per_batch: int = 8
  learning_rate: float = 6e-4
  entropy_cost: float = 1e-2
  discounting: float = 0.95
  reward_scaling: float = 1.0
  episode_length: int = 1000
  num_eval_envs: int = 128
  policy_hidden: tuple = (32,) * 4
  value_hidden: tuple = (256,) * 5
  variants: tuple = ("today", "parity")

  @property
  def steps_per_update(self):
    return self.batch_size * self.num_minibatches * self.unroll_length

  @property
  def steps_per_eval(self):
    """Brax's epoch: whole updates covering num_timesteps / (num_evals - 1)."""
    return -(-self.num_timesteps // ((self.num_evals - 1) * self.steps_per_update)) * self.steps_per_update


PRESETS = {
  # 2 CPU cores: reacher, 128 envs; 8 unrolls of 20 steps per update as the GPU preset.
  "cpu": Preset(
    env="reacher",
    num_envs=128,
    num_timesteps=400_000,
    num_evals=5,
    batch_size=32,
    num_minibatches=32,
    num_updates_per_batch=4,
    learning_rate=1e-3,
    episode_length=1000,
    num_eval_envs=16,
    policy_hidden=(32,) * 4,
    value_hidden=(64,) * 3,
    variants=("today", "fast"),
  ),
  # benchmarks/throughput.py: Brax PPO's published halfcheetah hyperparameters.
  "gpu": Preset(env="halfcheetah", num_envs=2048, num_timesteps=8_500_000, num_evals=4, variants=("fast",)),
}


def switches(h: Preset) -> dict:
  """Each difference between our PPO as configured today and Brax's PPO, as config overrides."""
  ints = lambda xs: "[" + ",".join(map(str, xs)) + "]"
  return {
    "sizes": (f"ppo.policy_hidden={ints(h.policy_hidden)}", f"ppo.value_hidden={ints(h.value_hidden)}"),
    "swish": ("ppo.activation=swish", "ppo.kernel_init=lecun_uniform"),
    "dist": ("ppo.distribution=tanh_normal",),
    "clip_grad": ("ppo.max_grad_norm=null",),
    "obs_stats": ("ppo.obs_stats_update=before",),
    "segments": (f"ppo.gae_segment={h.unroll_length}", "ppo.recompute_advantages=true"),
    "mask": ("ppo.truncation=mask",),
    "td_lambda": ("ppo.advantage=td_lambda",),
    "adam_eps": ("ppo.adam_eps=1.0e-8",),
    "clip_eps": ("ppo.clip_eps=0.3",),
  }


ALIASES = {"net": ("sizes", "swish")}


def variant_config(h: Preset, variant: str, deterministic_eval: bool):
  sw = switches(h)

  def names(spec: str, sep: str) -> list:
    out = [n for x in spec.split(sep) for n in ALIASES.get(x, (x,))]
    for n in out:
      if n not in sw:
        raise SystemExit(f"--variants: unknown difference {n!r} in {variant!r}; allowed: {', '.join([*sw, *ALIASES])}")
    return out

  if variant == "today":
    path, on = None, []
  elif variant == "parity":
    path, on = None, list(sw)
  elif variant == "fast":  # the preset's settings, with the layer sizes of this benchmark's preset
    path, on = os.path.join(ROOT, "configs", "halfcheetah_fast.yaml"), ["sizes"]
  elif variant.startswith("today+"):
    path, on = None, names(variant[len("today+") :], "+")
  elif variant.startswith("parity-"):
    off = names(variant[len("parity-") :], "-")
    path, on = None, [n for n in sw if n not in off]
  else:
    raise SystemExit(f"--variants: unknown {variant!r}; allowed: today, parity, fast, today+X, parity-X")
  extra = sum((sw[n] for n in on), ())
  if h.batch_size * h.num_minibatches % h.num_envs:
    raise SystemExit("preset: batch_size * num_minibatches must be a multiple of num_envs")
  unroll = h.unroll_length * h.batch_size * h.num_minibatches // h.num_envs
  base = (
    f"name=learning_{variant}",
    f"env={h.env}",
    "agent=ppo",
    "starts.buffer=none",
    "starts.ratio=0.0",
    f"total_steps={(h.num_evals - 1) * h.steps_per_eval}",
    f"eval.every={h.steps_per_eval}",
    f"eval.episodes={h.num_eval_envs}",
    f"ppo.num_envs={h.num_envs}",
    f"ppo.unroll_length={unroll}",
    f"ppo.num_minibatches={h.num_minibatches}",
    f"ppo.update_epochs={h.num_updates_per_batch}",
    f"ppo.learning_rate={h.learning_rate}",
    f"ppo.entropy_coef={h.entropy_cost}",
    f"ppo.gamma={h.discounting}",
    "ppo.gae_lambda=0.95",
    f"ppo.reward_scaling={h.reward_scaling}",
    "ppo.normalize_obs=true",
    f"ppo.deterministic_eval={str(deterministic_eval).lower()}",
  )
  return config.load(path, base + tuple(extra))


def final_key(seed: int):
  """The key of the final evaluations (`--final-eval`), the same for ours and Brax's."""
  return jax.random.PRNGKey(10_000 + seed)


def run_ours(h: Preset, variant: str, seeds: int, deterministic_eval: bool, final_eval: bool = False) -> dict:
  cfg = variant_config(h, variant, deterministic_eval)
  env = envs.make(cfg.env)
  env.episode_length = h.episode_length
  algo = ppo.make(cfg, env)
  keys = jnp.stack([jax.random.PRNGKey(s) for s in range(seeds)])
  wall, (ts, m) = timing.wall_seconds(lambda: jax.jit(jax.vmap(algo.train))(keys))
  m = jax.tree.map(np.asarray, m)
  extra = {}
  if final_eval:
    final_keys = jnp.stack([final_key(s) for s in range(seeds)])
    extra["final_eval"] = {
      mode: np.asarray(
        jax.jit(
          jax.vmap(
            lambda s, k, det=det: evaluate.evaluate(
              env, lambda o, kk: algo.act(s.params, s.obs_stats, o, kk, det), k, h.num_eval_envs
            )["eval_return"]
          )
        )(ts, final_keys)
      ).tolist()
      for mode, det in (("deterministic", True), ("stochastic", False))
    }
  return {
    **extra,
    "steps": m["steps"][0].tolist(),
    "returns": m["eval_return"].T.tolist(),
    "wall_s": wall,
    "policy_scale": m["policy_scale"].mean(0).tolist(),
    "entropy": m["entropy"].mean(0).tolist(),
    "config": config.to_dict(cfg)["ppo"],
  }


def run_brax(h: Preset, seeds: int, deterministic_eval: bool, final_eval: bool = False) -> dict:
  if not hasattr(jax, "device_put_replicated"):  # removed from JAX; Brax PPO still calls it
    jax.device_put_replicated = lambda x, devices: jax.tree.map(lambda a: jnp.stack([a] * len(devices)), x)
  from brax import envs as brax_envs
  from brax.training import acting
  from brax.training.agents.ppo import networks as brax_networks, train as brax_train

  env = brax_envs.get_environment(h.env, backend="mjx")
  factory = functools.partial(
    brax_networks.make_ppo_networks, policy_hidden_layer_sizes=h.policy_hidden, value_hidden_layer_sizes=h.value_hidden
  )
  curves, walls, steps, finals = [], [], [], {"deterministic": [], "stochastic": []}
  for seed in range(seeds):
    points = []
    wall, (make_policy, params, _) = timing.wall_seconds(
      lambda: brax_train.train(
        environment=env,
        num_timesteps=h.num_timesteps,
        num_evals=h.num_evals,
        reward_scaling=h.reward_scaling,
        episode_length=h.episode_length,
        normalize_observations=True,
        action_repeat=1,
        unroll_length=h.unroll_length,
        num_minibatches=h.num_minibatches,
        num_updates_per_batch=h.num_updates_per_batch,
        discounting=h.discounting,
        learning_rate=h.learning_rate,
        entropy_cost=h.entropy_cost,
        num_envs=h.num_envs,
        batch_size=h.batch_size,
        seed=seed,
        num_eval_envs=h.num_eval_envs,
        deterministic_eval=deterministic_eval,
        network_factory=factory,
        progress_fn=lambda step, metrics: (
          points.append((int(step), float(metrics["eval/episode_reward"])))
          if "eval/episode_reward" in metrics
          else None
        ),
      )
    )
    walls.append(wall)
    if final_eval:  # Brax's own evaluator (as its train builds it) on the final parameters, both ways
      eval_env = brax_envs.training.wrap(env, episode_length=h.episode_length, action_repeat=1)
      for mode, det in (("deterministic", True), ("stochastic", False)):
        evaluator = acting.Evaluator(
          eval_env,
          functools.partial(make_policy, deterministic=det),
          num_eval_envs=h.num_eval_envs,
          episode_length=h.episode_length,
          action_repeat=1,
          key=final_key(seed),
        )
        finals[mode].append(float(evaluator.run_evaluation(params, {})["eval/episode_reward"]))
    steps = [s for s, _ in points]
    curves.append([r for _, r in points])
    print(f"  brax seed {seed}: {walls[-1]:.0f} s, " + ", ".join(f"{s:,}: {r:.1f}" for s, r in points), flush=True)
  return {
    **({"final_eval": finals} if final_eval else {}),
    "steps": steps,
    "returns": np.asarray(curves).T.tolist(),
    "wall_s": float(np.sum(walls)),
    "wall_s_per_seed": walls,
  }


def summary(run: dict) -> tuple[np.ndarray, np.ndarray]:
  r = np.asarray(run["returns"])  # [points, seeds]
  se = r.std(1, ddof=1) / np.sqrt(r.shape[1]) if r.shape[1] > 1 else np.zeros(len(r))
  return r.mean(1), se


def final_line(run: dict) -> str:
  if "final_eval" not in run:
    return ""
  return "; final policy: " + ", ".join(f"{k} {np.mean(v):.1f}" for k, v in run["final_eval"].items())


def table(runs: dict) -> str:
  steps = sorted({s for run in runs.values() for s in run["steps"] if s > 0})
  head = f"{'variant':<44}" + "".join(f"{s:>18,}" for s in steps) + f"{'wall s':>9}"
  lines = [head]
  for name, run in runs.items():
    mean, se = summary(run)
    at = dict(zip(run["steps"], zip(mean, se)))
    cells = "".join(f"{at[s][0]:>10.1f} ± {at[s][1]:<5.1f}" if s in at else f"{'':>18}" for s in steps)
    lines.append(f"{name:<44}{cells}{run['wall_s']:>9.0f}")
  return "\n".join(lines)


def plot(runs: dict, path: str, title: str):
  import matplotlib

  matplotlib.use("Agg")
  import matplotlib.pyplot as plt

  fig, ax = plt.subplots(figsize=(7, 4.5))
  for name, run in runs.items():
    mean, se = summary(run)
    steps = np.asarray(run["steps"])
    ax.plot(steps, mean, marker="o", ms=3, label=name)
    ax.fill_between(steps, mean - se, mean + se, alpha=0.2)
  ax.set_xlabel("env steps")
  ax.set_ylabel("eval return (mean ± s.e. over seeds)")
  ax.set_title(title)
  ax.legend(fontsize=8)
  fig.tight_layout()
  fig.savefig(path, dpi=120)


def main():
  ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  ap.add_argument("--preset", choices=tuple(PRESETS), default="cpu")
  ap.add_argument("--seeds", type=int, default=3)
  ap.add_argument("--variants", default=None, help="comma-separated variants of ours (default: the preset's)")
  ap.add_argument("--only", choices=("ours", "brax"), default=None, help="run only ours or only Brax's PPO")
  ap.add_argument("--env", default=None, help="override the preset's env (a Brax MJX env in envs.NAMES)")
  ap.add_argument("--steps", type=int, default=None, help="override the preset's num_timesteps")
  ap.add_argument("--evals", type=int, default=None, help="override the preset's num_evals (step 0 included)")
  ap.add_argument("--stochastic-eval", action="store_true", help="evaluate sampled actions (default: the mode)")
  ap.add_argument(
    "--final-eval",
    action="store_true",
    help="after training, evaluate each seed's final policy both deterministically and stochastically",
  )
  ap.add_argument("--json", default=None)
  ap.add_argument("--png", default=None)
  ap.add_argument(
    "--merge",
    nargs="+",
    default=None,
    metavar="JSON",
    help="run nothing: print one table (and --json/--png) from earlier --json files",
  )
  ap.add_argument(
    "--cache",
    default=os.path.expanduser("~/.cache/mjx_starts/jax"),
    help="JAX persistent compilation cache ('' to disable): Brax's seeds and reruns compile once",
  )
  args = ap.parse_args()
  if args.cache:
    jax.config.update("jax_compilation_cache_dir", args.cache)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
  if args.merge:
    merged = [json.load(open(path)) for path in args.merge]
    runs = {k: v for m in merged for k, v in m["runs"].items()}
    print(table(runs))
    if args.json:
      with open(args.json, "w") as f:
        json.dump({**merged[0], "runs": runs, "merged_from": args.merge}, f, indent=1)
    if args.png:
      h = merged[0]["hyper"]
      plot(runs, args.png, f"{h['env']}, {h['num_envs']} envs, {merged[0]['seeds']} seeds ({merged[0]['device']})")
    return
  h = PRESETS[args.preset]
  if args.env:
    h = dataclasses.replace(h, env=args.env)
  if args.steps:
    h = dataclasses.replace(h, num_timesteps=args.steps)
  if args.evals:
    h = dataclasses.replace(h, num_evals=args.evals)
  variants = args.variants.split(",") if args.variants else list(h.variants)
  det = not args.stochastic_eval
  print(
    f"preset {args.preset}: {h}\ndevice: {jax.devices()[0].device_kind}, {args.seeds} seeds, "
    f"{h.steps_per_eval:,} steps per evaluation",
    flush=True,
  )
  runs = {}
  if args.only != "ours":
    runs["brax"] = run_brax(h, args.seeds, det, args.final_eval)
    print(f"brax: {runs['brax']['wall_s']:.0f} s" + final_line(runs["brax"]), flush=True)
  if args.only != "brax":
    for v in variants:
      runs[v] = run_ours(h, v, args.seeds, det, args.final_eval)
      mean, se = summary(runs[v])
      print(
        f"{v}: {runs[v]['wall_s']:.0f} s; "
        + ", ".join(f"{s:,}: {m:.1f} ± {e:.1f}" for s, m, e in zip(runs[v]["steps"], mean, se))
        + f"; policy scale {np.round(runs[v]['policy_scale'], 3).tolist()}"
        + final_line(runs[v]),
        flush=True,
      )
  print(table(runs))
  if args.json:
    with open(args.json, "w") as f:
      json.dump(
        {
          "preset": args.preset,
          "hyper": dataclasses.asdict(h),
          "device": jax.devices()[0].device_kind,
          "seeds": args.seeds,
          "deterministic_eval": det,
          "runs": runs,
        },
        f,
        indent=1,
      )
  if args.png:
    plot(runs, args.png, f"{h.env}, {h.num_envs} envs, {args.seeds} seeds ({jax.devices()[0].device_kind})")


if __name__ == "__main__":
  main()
