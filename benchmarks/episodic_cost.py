"""The episodic start buffer's cost at Figure 3's size (issue 42): a training chunk of the episodic arm
against the baseline arm's, as a ratio in one process, and the episodic overhead by component.

    python benchmarks/episodic_cost.py [--seeds 4] [--warmup 4] [--repeats 5]
    python benchmarks/episodic_cost.py --isolated [--seeds 4] [--done-rate 0.08]
    python benchmarks/episodic_cost.py --hlo [--hlo-seeds 4,8,16] [--hlo-chunk --seeds 4]
    python benchmarks/episodic_cost.py --time-chunks [--seeds N] [--chunks 400] [--budget-s 150] [--json F]
        [--profile N] [--hlo-out DIR]
    python benchmarks/episodic_cost.py --census DIR/episodic_chunk.hlo.txt.gz --seeds 168

Both arms are `configs/paper/fig3_thrower_ppo_{baseline,episodic}.yaml` (80 envs x 25 steps per
iteration, one iteration and one evaluation per chunk) at `--seeds` seeds vmapped, on one device. Each is
first trained `--warmup` chunks, so that the episodic buffer is filled and the envs' episodes are out of
step (buffered starts run T - t steps), as in a run; then `jax.jit(jax.vmap(chunk))` of that state is
timed (`mjx_starts.experiments.timing.median_seconds`, compile excluded).

Where the episodic overhead goes: `--time-chunks --profile N` (the device's top ops, each with its JAX
source; on a GPU the question that matters). The rollout-by-component differences this script printed
before the start rules moved recording and sampling into `mjx_starts.rules` were removed with them.

`--isolated` times the buffer's own calls alone instead, with no training and no env steps: 25 calls
of `add_trajectories` (a batch of 80 Thrower trajectories of random content, each ended with
probability `--done-rate`, into a buffer first filled with such trajectories), of `sample` (`refresh`
= 10 starts) and of both, each in one `jit(vmap(lax.scan))` over `--seeds` buffers. It runs in a few
seconds, so it can time another checkout's buffers (`PYTHONPATH=<checkout>`).

`--hlo` times nothing: it compiles and reads XLA's optimized program, device-independent evidence of what
a GPU pays for (a chunk there is bound by memory traffic and kernel launches, not flops). For the buffer's
calls alone (`--isolated`'s program: 25 rounds of add + sample) at each of `--hlo-seeds`, and with
`--hlo-chunk` for both arms' chunks at `--seeds` (jitted as the runner does, state donated; the episodic
chunk compiles for ~8 min on a 2-core CPU), it prints `compiled.cost_analysis()` (flops, bytes accessed;
XLA counts a while loop's body once), `memory_analysis()` (argument and temp bytes) and a census of the
optimized HLO: while loops, sorts, the bytes of the copies and selects of store-sized arrays (leaves
[seeds, M, 1+S, T, ...]) by the loops they run in ("25" a loop of 25 trips, "dyn" a data-dependent one),
and the ops per round of each data-dependent loop with 20 or more (on a GPU, roughly kernel launches).
A store-sized copy or select inside the per-step loop is a pass over the whole store at every env step.

`--time-chunks --profile N` then runs N more chunks of each arm under `jax.profiler` and prints where the
device time goes, by HLO instruction (`mjx_starts.experiments.profile`); `--hlo-out DIR` writes each chunk's
optimized HLO there, whose `metadata={op_name=...}` maps an instruction back to its JAX source.

`--time-chunks` is the GPU check (`bash benchmarks/gpu/run.sh fig3-chunks`): each arm at its config's
seed count (144 and 168; `--seeds N`: both at N) jitted as the runner does (vmapped, state donated),
trained chunk after chunk from its start: `--warmup` chunks untimed (the first compiles), then chunks
timed one by one (`timing.wall_seconds`) until `--chunks` or `--budget-s` seconds; per arm the median,
10th and 90th percentile seconds per chunk, and the ratios episodic / baseline per chunk and per seed.
"""

from mjx_starts import runtime

runtime.configure()

import argparse
import collections
import functools
import gzip
import math
import os
import re
import time
from typing import Optional

import jax
import jax.numpy as jnp
import numpy as np

import envs
from mjx_starts import ppo, restarts
from mjx_starts.experiments import profile, reproduce, timing

print = functools.partial(print, flush=True)


def build(arm: str, seeds: int):
  cfg = reproduce.load_config(f"fig3_thrower_ppo_{arm}", (f"num_seeds={seeds}",))
  env = envs.make(cfg.env)
  algo = ppo.make(cfg, env)
  keys = jnp.stack([jax.random.PRNGKey(s) for s in range(seeds)])
  init = jax.jit(jax.vmap(algo.init))
  chunk = jax.jit(jax.vmap(algo.chunk))
  return cfg, env, algo, init(keys), chunk


def isolated_program(seeds: int, mode: str, done_rate: float = 0.08):
  """(fn, args): `--isolated`'s program of one `mode` ("add", "sample" or "add + sample") at `seeds`
  seeds, jitted (buffers donated), and the shapes of its arguments (`jax.ShapeDtypeStruct`s)."""
  cfg = reproduce.load_config("fig3_thrower_ppo_episodic", (f"num_seeds={seeds}",))
  env, n, steps = envs.make(cfg.env), cfg.ppo.num_envs, cfg.ppo.unroll_length
  restarter = restarts.make(cfg.starts, env, n)
  buffer = restarter.buffer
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

  keys = jax.ShapeDtypeStruct((seeds, 2), jnp.uint32)
  bufs, trajs = jax.eval_shape(jax.vmap(fill), keys)
  program = jax.jit(jax.vmap(run), donate_argnums=0)
  program.fill = jax.jit(jax.vmap(fill))
  return program, (bufs, trajs, keys)


def isolated(seeds: int, done_rate: float, repeats: int) -> None:
  """The buffer's calls alone at Figure 3's shapes (see the module docstring)."""
  from mjx_starts import buffers

  cfg = reproduce.load_config("fig3_thrower_ppo_episodic", (f"num_seeds={seeds}",))
  n, T = cfg.ppo.num_envs, envs.make(cfg.env).episode_length
  keys = jnp.stack([jax.random.PRNGKey(s) for s in range(seeds)])
  print(f"machine: {timing.cpu_name()}, {os.cpu_count()} cores, jax {jax.__version__}; buffers from {buffers.__file__}")
  print(
    f"{cfg.ppo.unroll_length} calls at {seeds} seeds x {n} trajectories of T = {T}, done rate {done_rate}; "
    f"median of {repeats}"
  )
  for mode in ("add", "sample", "add + sample"):
    program, _ = isolated_program(seeds, mode, done_rate)
    bufs, trajs = program.fill(keys)
    copy = lambda: (jax.tree.map(jnp.copy, bufs), trajs, keys)  # the program donates its buffers
    t = timing.median_seconds(program, copy, repeats)
    print(f"  {mode:<14} {t * 1e3:9.1f} ms")


_COMPUTATION = re.compile(r"^(ENTRY )?%?([\w.\-]+) .*\{\s*$")
_INSTRUCTION = re.compile(r"^\s*(?:ROOT )?%?[\w.\-]+ = (.+?) ([a-z][a-z0-9\-]*)\((.*)$")
_ARRAY = re.compile(r"(pred|[suf](?:8|16|32|64)|bf16)\[([0-9,]*)\]")
_CALLEE = re.compile(r"(?:body|condition|calls|to_apply|true_computation|false_computation)=%?([\w.\-]+)")
_BRANCHES = re.compile(r"branch_computations=\{([^}]*)\}")
_TRIPS = re.compile(r'"known_trip_count":\{"n":"(\d+)"')
_BYTES = {"pred": 1, "s8": 1, "u8": 1, "s16": 2, "u16": 2, "f16": 2, "bf16": 2, "s64": 8, "u64": 8, "f64": 8}


def hlo_census(text: str, is_store) -> dict:
  """A census of an optimized HLO module's text (`compiled.as_text()`): ops by kind, and the bytes of
  the copies and selects of arrays whose dims satisfy `is_store`, keyed by the trip counts of the while
  loops they run in (outermost first; "dyn" where XLA knows none)."""
  comps, entry, cur = {}, None, None
  for line in text.splitlines():
    if cur is None:
      m = _COMPUTATION.match(line)
      if m and "=" not in line.split("(")[0]:
        cur = m.group(2)
        comps[cur] = []
        entry = cur if m.group(1) else entry
    elif line.strip() == "}":
      cur = None
    else:
      m = _INSTRUCTION.match(line)
      if m:
        comps[cur].append(m.groups())
  loops, todo, bodies = {entry: ()}, [entry], []
  while todo:
    c = todo.pop()
    for shape, op, rest in comps[c]:
      callees = _CALLEE.findall(rest) + [x.strip().lstrip("%") for b in _BRANCHES.findall(rest) for x in b.split(",")]
      for callee in callees:
        if callee in comps and callee not in loops:
          trips = _TRIPS.search(rest)
          inner = op == "while" and (f"body=%{callee}" in rest or f"body={callee}" in rest)
          loops[callee] = loops[c] + ((trips.group(1) if trips else "dyn"),) if inner else loops[c]
          if inner:
            bodies.append(callee)
          todo.append(callee)
  ops, store = collections.Counter(), collections.Counter()
  for c, instructions in comps.items():
    for shape, op, _ in instructions if c in loops else ():
      ops[op] += 1
      m = _ARRAY.match(shape.strip())
      if m and op in ("copy", "select"):
        dims = tuple(int(d) for d in m.group(2).split(",") if d)
        if is_store(dims) and math.prod(dims):
          store[(op, " > ".join(loops[c]) or "top")] += math.prod(dims) * _BYTES.get(m.group(1), 4)
  trivial = {"parameter", "get-tuple-element", "tuple", "bitcast", "constant"}
  per_round = collections.Counter()  # data-dependent loops: ops per round of their body, by loop nesting
  for b in bodies:
    if loops[b][-1] == "dyn":
      n = sum(op not in trivial for _, op, _ in comps[b])
      per_round[(" > ".join(loops[b]), n, sum(op == "fusion" for _, op, _ in comps[b]))] += 1
  return {"ops": ops, "store": store, "per_round": per_round}


def _store_slots() -> tuple:
  """(M, 1 + S, T) of Figure 3's episodic store: classes, slots per class, snapshots per slot."""
  cfg = reproduce.load_config("fig3_thrower_ppo_episodic", ("num_seeds=1",))
  return cfg.starts.num_main, 1 + cfg.starts.num_sub, envs.make(cfg.env).episode_length


def store_census(text: str, seeds: int, slots: tuple) -> dict:
  """`hlo_census` of `text` with Figure 3's store leaves ([seeds, M, 1+S, T, ...] or flat [seeds, M(1+S), T, ...])."""
  m, w, T = slots
  return hlo_census(text, lambda d: d[:4] == (seeds, m, w, T) or d[:3] == (seeds, m * w, T))


def _print_store(census: dict, indent: str) -> None:
  for (op, where), n in sorted(census["store"].items()):
    print(f"{indent}store-sized {op:<6} in loops [{where}]: {n / 1e6:9.1f} MB")
  if not census["store"]:
    print(f"{indent}store-sized copy/select: none")


def _report(name: str, compiled, seeds: int, slots: tuple) -> None:
  cost = compiled.cost_analysis()
  cost = cost[0] if isinstance(cost, (list, tuple)) else cost
  mem = compiled.memory_analysis()
  census = store_census(compiled.as_text(), seeds, slots)
  ops = census["ops"]
  print(
    f"  {name:<26} seeds {seeds:>3}: flops {cost.get('flops', 0) / 1e6:9.1f} M, bytes accessed "
    f"{cost.get('bytes accessed', 0) / 1e6:9.1f} MB; arguments {mem.argument_size_in_bytes / 1e6:8.1f} MB, "
    f"temp {mem.temp_size_in_bytes / 1e6:8.1f} MB; ops: while {ops['while']}, sort {ops['sort']}, "
    f"scatter {ops['scatter']}, dynamic-update-slice {ops['dynamic-update-slice']}, copy {ops['copy']}"
  )
  _print_store(census, "      ")
  for (where, n, fusions), count in sorted(census["per_round"].items()):
    if n >= 20:
      print(f"      data-dependent loop [{where}] x{count}: {n} ops per round ({fusions} fusions)")


def hlo(seed_counts, chunk_seeds: Optional[int]) -> None:
  """Compile and read the programs (see the module docstring); nothing runs."""
  slots = _store_slots()
  print(f"machine: {timing.cpu_name()}, {os.cpu_count()} cores, jax {jax.__version__}, backend {jax.default_backend()}")
  print(f"store: {slots[0]} classes x {slots[1]} slots x T = {slots[2]} snapshots per seed")
  for seeds in seed_counts:
    fn, args = isolated_program(seeds, "add + sample")
    _report("add + sample, 25 rounds", fn.lower(*args).compile(), seeds, slots)
  if chunk_seeds:
    for arm in ("baseline", "episodic"):
      cfg = reproduce.load_config(f"fig3_thrower_ppo_{arm}", (f"num_seeds={chunk_seeds}",))
      algo = ppo.make(cfg, envs.make(cfg.env))
      keys = jnp.stack([jax.random.PRNGKey(i) for i in range(chunk_seeds)])
      ts = jax.eval_shape(jax.vmap(algo.init), keys)
      t0 = time.perf_counter()
      compiled = jax.jit(jax.vmap(algo.chunk), donate_argnums=0).lower(ts).compile()
      _report(f"chunk, {arm} arm", compiled, chunk_seeds, slots)
      print(f"      (compiled in {time.perf_counter() - t0:.0f} s)")


def census_file(path: str, seeds: int) -> None:
  """`hlo_census`'s store-sized copies and selects of an optimized HLO text file (gzipped or not), for
  Figure 3's store at `seeds` seeds."""
  with (gzip.open if path.endswith(".gz") else open)(path, "rt") as f:
    census = store_census(f.read(), seeds, _store_slots())
  print(f"{path}: {census['ops']['copy']} copies")
  _print_store(census, "  ")


def time_chunks(
  seeds: Optional[int],
  warmup: int,
  chunks: int,
  budget_s: float,
  json_path: Optional[str],
  profile_calls: int = 0,
  hlo_out: Optional[str] = None,
) -> dict:
  """Both arms' chunks timed one by one at Figure 3's size (see the module docstring); with `profile_calls`,
  that many more chunks of each arm under the profiler (`mjx_starts.experiments.profile`); with `hlo_out`, each
  chunk's optimized HLO there (`<arm>_chunk.hlo.txt.gz`)."""
  import json

  out = {"device": str(jax.devices()[0]), "backend": jax.default_backend(), "jax": jax.__version__, "arms": {}}
  print(f"device: {out['device']}, jax {jax.__version__}; machine: {timing.cpu_name()}, {os.cpu_count()} cores")
  for arm in ("baseline", "episodic"):
    cfg = reproduce.load_config(f"fig3_thrower_ppo_{arm}", () if seeds is None else (f"num_seeds={seeds}",))
    n = cfg.num_seeds
    algo = ppo.make(cfg, envs.make(cfg.env))
    ts = jax.jit(jax.vmap(algo.init))(jnp.stack([jax.random.PRNGKey(i) for i in range(n)]))
    t0 = time.perf_counter()
    chunk = jax.jit(jax.vmap(algo.chunk), donate_argnums=0).lower(ts).compile()
    ts, _ = jax.block_until_ready(chunk(ts))
    first = time.perf_counter() - t0
    # the optimized program, to map a profile's instructions to their JAX source (op_name)
    text = chunk.as_text() if hlo_out or profile_calls else None
    if hlo_out:
      os.makedirs(hlo_out, exist_ok=True)
      with gzip.open(os.path.join(hlo_out, f"{arm}_chunk.hlo.txt.gz"), "wt") as f:
        f.write(text)
    for _ in range(warmup - 1):
      ts, _ = chunk(ts)
    jax.block_until_ready(ts)
    times, t0 = [], time.perf_counter()
    while len(times) < chunks and time.perf_counter() - t0 < budget_s:
      t, (ts, metrics) = timing.wall_seconds(lambda ts=ts: chunk(ts))
      times.append(t)
    q = np.percentile(times, [10, 50, 90])
    res = {
      "seeds": n, "first_chunk_s": round(first, 2), "warmup_chunks": warmup, "timed_chunks": len(times),
      "median_s": float(q[1]), "p10_s": float(q[0]), "p90_s": float(q[2]), "mean_s": float(np.mean(times)),
      "steps_at_end": int(np.asarray(metrics["steps"])[0]),
    }  # fmt: skip
    if profile_calls:
      box = [ts]

      def one():
        box[0], m = chunk(box[0])
        return m

      res["profile"] = profile.attach_sources(profile.device_profile(one, profile_calls), text)
      ts = box[0]
      print(profile.format_summary(f"  profile, {arm}", res["profile"]))
    if arm == "episodic":
      res["buffer_slots_filled"] = float(jnp.mean(jnp.sum(ts.start_buffer.occupied, axis=(1, 2))))
    out["arms"][arm] = res
    print(
      f"  {arm:<8} {n:>3} seeds: first chunk (compile) {first:7.1f} s; {len(times)} chunks after {warmup} warm-up: "
      f"median {q[1] * 1e3:8.1f} ms (p10 {q[0] * 1e3:.1f}, p90 {q[2] * 1e3:.1f}), {q[1] / n * 1e3:.2f} ms per seed"
    )
    del ts
  b, e = out["arms"]["baseline"], out["arms"]["episodic"]
  out["ratio_per_chunk"] = e["median_s"] / b["median_s"]
  out["ratio_per_seed"] = (e["median_s"] / e["seeds"]) / (b["median_s"] / b["seeds"])
  print(f"  ratio episodic / baseline: {out['ratio_per_chunk']:.2f}x per chunk, {out['ratio_per_seed']:.2f}x per seed")
  if json_path:
    with open(json_path, "w") as f:
      json.dump(out, f, indent=1)
  return out


def main(argv=None) -> int:
  ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  ap.add_argument("--seeds", type=int, default=None, help="seeds vmapped (default 4; --time-chunks: the configs')")
  ap.add_argument("--warmup", type=int, default=4, help="chunks trained before timing (fills the buffer)")
  ap.add_argument("--repeats", type=int, default=5, help="timed calls per measurement (the median is reported)")
  ap.add_argument("--isolated", action="store_true", help="only the buffer's calls, alone (no training)")
  ap.add_argument("--done-rate", type=float, default=0.08, help="--isolated: share of the batch that ended")
  ap.add_argument(
    "--save", help="an .npz for the warm-up chunks' metrics and the states after them (compare checkouts)"
  )
  ap.add_argument("--compare", nargs=2, metavar=("A", "B"), help="only compare two --save files, array by array")
  ap.add_argument("--hlo", action="store_true", help="only compile and read XLA's programs (cost, memory, op census)")
  ap.add_argument("--hlo-seeds", default="4,8,16", help="--hlo: seed counts of the buffer's calls alone")
  ap.add_argument("--hlo-chunk", action="store_true", help="--hlo: also both arms' chunks at --seeds (slow)")
  ap.add_argument("--time-chunks", action="store_true", help="the GPU check: both arms' chunks one by one")
  ap.add_argument("--chunks", type=int, default=400, help="--time-chunks: at most this many timed chunks per arm")
  ap.add_argument("--budget-s", type=float, default=150, help="--time-chunks: at most this many seconds of them")
  ap.add_argument("--json", help="--time-chunks: write the result here")
  ap.add_argument("--census", help="only read an optimized HLO file (`--hlo-out`'s .hlo.txt.gz) at --seeds seeds")
  ap.add_argument("--profile", type=int, default=0, help="--time-chunks: this many more chunks per arm profiled")
  ap.add_argument("--hlo-out", help="--time-chunks: write each chunk's optimized HLO (gzipped text) into this folder")
  args = ap.parse_args(argv)
  if args.compare:
    a, b = (np.load(f) for f in args.compare)
    if sorted(a.files) != sorted(b.files):
      print(f"different arrays: {sorted(set(a.files) ^ set(b.files))[:5]}")
      return 1
    diff = [k for k in a.files if not np.array_equal(a[k], b[k], equal_nan=True)]
    episodic = sum(k.startswith("episodic/") for k in a.files)
    print(f"{len(a.files)} arrays ({episodic} of the episodic arm), {len(diff)} differ {diff[:5]}")
    return int(bool(diff))
  if args.time_chunks:
    time_chunks(args.seeds, max(1, args.warmup), args.chunks, args.budget_s, args.json, args.profile, args.hlo_out)
    return 0
  args.seeds = 4 if args.seeds is None else args.seeds
  if args.census:
    census_file(args.census, args.seeds)
    return 0
  if args.hlo:
    hlo([int(x) for x in args.hlo_seeds.split(",") if x], args.seeds if args.hlo_chunk else None)
    return 0
  if args.isolated:
    isolated(args.seeds, args.done_rate, args.repeats)
    return 0

  arms, saved = {}, {}
  for arm in ("baseline", "episodic"):
    cfg, env, algo, ts, chunk = build(arm, args.seeds)
    for i in range(args.warmup):
      ts, metrics = chunk(ts)
      saved.update({f"{arm}/chunk{i}/{k}": np.asarray(v) for k, v in metrics.items()})
    jax.block_until_ready(ts)
    leaves = jax.tree_util.tree_leaves_with_path(ts)
    saved.update({f"{arm}/state{jax.tree_util.keystr(p)}": np.asarray(x) for p, x in leaves})
    arms[arm] = (cfg, env, algo, ts, chunk)
  if args.save:
    np.savez_compressed(args.save, **saved)
    print(f"saved the warm-up chunks' metrics and the states after them: {args.save} ({len(saved)} arrays)")

  times = {
    arm: timing.median_seconds(chunk, lambda ts=ts: (ts,), args.repeats) for arm, (_, _, _, ts, chunk) in arms.items()
  }
  cfg, env, algo, ts, _ = arms["episodic"]
  fill = jnp.mean(jnp.sum(ts.start_buffer.occupied, axis=(1, 2)))
  print(f"machine: {timing.cpu_name()}, {os.cpu_count()} cores, jax {jax.__version__}, backend {jax.default_backend()}")
  print(
    f"Figure 3 at {args.seeds} seeds x {cfg.ppo.num_envs} envs x {cfg.ppo.unroll_length} steps per chunk, "
    f"after {args.warmup} warm-up chunks (episodic buffer: {float(fill):.0f} of "
    f"{cfg.starts.num_main * (1 + cfg.starts.num_sub)} slots filled); median of {args.repeats}"
  )
  print(f"  chunk, baseline arm   {times['baseline'] * 1e3:9.1f} ms")
  print(f"  chunk, episodic arm   {times['episodic'] * 1e3:9.1f} ms")
  print(f"  ratio episodic / baseline: {times['episodic'] / times['baseline']:.2f}x")
  return 0


if __name__ == "__main__":
  raise SystemExit(main())
