"""The host loop: runs an agent's compiled chunks for a vmapped sweep, and writes the run folder.

`runs/<name>/` gets the resolved `config.yaml`, `metrics.jsonl` (one row per run of the sweep and
evaluation point), TensorBoard events, `checkpoints/` (whole training states, for exact resume)
and `curves.png` (mean with a standard-error band across seeds, one line per ratio).

The sweep axis is seeds x ratios, flattened, and every compiled chunk covers all of it (`jax.vmap`).
Host work happens only between chunks. A NaN or Inf in any metric stops the run after its chunk with
a message naming the metric and the step; the last good checkpoint stays untouched. A resume restores
the newest intact checkpoint (an unreadable one is moved aside, and said so on stderr); one of another
structure raises `checkpoint.IncompatibleCheckpoint` (see `mjx_starts.checkpoint`).
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import json
import os
import sys
import time
import warnings
from typing import Optional

import jax
import jax.numpy as jnp
import numpy as np
import yaml

import envs
from mjx_starts import agents, checkpoint, config as config_lib, runtime, watchdog


class NonFiniteError(RuntimeError):
  pass


def agent_module(cfg):
  """The module of `cfg.agent` (`mjx_starts.agents`); an unknown agent is a `ConfigError`."""
  try:
    agent = agents.get(cfg.agent)
  except ValueError as e:
    raise config_lib.ConfigError(str(e)) from None
  return importlib.import_module(agent.module)


def sweep(cfg) -> tuple[jax.Array, jax.Array, list[dict]]:
  """Keys [R], ratios [R] and a label per run, for seeds x ratios (seed-major within each ratio)."""
  ratios = cfg.ratios if cfg.ratios is not None else (cfg.starts.ratio,)
  seeds = [cfg.seed + i for i in range(cfg.num_seeds)]
  labels = [{"seed": s, "ratio": float(r)} for r in ratios for s in seeds]
  keys = jnp.stack([jax.random.PRNGKey(l["seed"]) for l in labels])
  return keys, jnp.asarray([l["ratio"] for l in labels], jnp.float32), labels


def build(cfg):
  """(algo, init_fn, chunk_fn, labels): jitted, vmapped over the sweep of `cfg` and sharded over
  `cfg.num_devices` devices (default: see `device_count`)."""
  keys, ratios, labels = sweep(cfg)
  algo, init, chunk = _compiled(
    dataclasses.replace(cfg, name="", seed=0, checkpoint_every=0, chunk_timeout=None), len(labels)
  )
  # Host arrays: under `jax.distributed` every process passes the same values, which jit places on its mesh.
  keys, ratios = np.asarray(keys), np.asarray(ratios)
  return algo, lambda: init(keys, ratios), chunk, labels


def device_count(cfg, num_runs: int) -> int:
  """How many devices the sweep is split over: `cfg.num_devices`, checked, or by default the most of the
  visible devices that divide the split axis (the sweep's runs, or with `parallel: envs` each run's envs).

  On a CPU, `mjx_starts.runtime` makes one host device per core, so by default a sweep of 10 runs on 2
  cores runs 5 per core, and a single run stays on one device."""
  visible = len(jax.devices())
  if cfg.parallel == "runs":
    size, what, fix = num_runs, f"the sweep of {num_runs} runs (num_seeds x ratios)", ", or parallel: envs"
  else:
    size = agents.num_envs(cfg)
    what, fix = f"{cfg.agent}.num_envs = {size}", ""
  n = cfg.num_devices
  if n is None:
    return max(d for d in range(1, visible + 1) if size % d == 0)
  if n > visible:
    raise config_lib.ConfigError(f"num_devices: got {n}; allowed: 1..{visible} (the visible devices)")
  if size % n:
    raise config_lib.ConfigError(
      f"num_devices: got {n}, which does not divide {what}; allowed: a divisor of {size}{fix}"
    )
  return n


def shardings(cfg, abstract_state, n: int):
  """Shardings of a sweep's training state over `n` devices (see `device_count`), by JAX's own partitioner.

  `parallel: runs` splits the sweep axis (leading, [num_runs]) over the devices: each device trains
  whole runs. `parallel: envs` is data parallelism within each run: every leaf of the restart state
  (envs, their start pools and trajectories, [num_runs, num_envs, ...]) is split along its env axis,
  everything else (parameters, optimizer, start and replay buffers) is replicated; the compiled
  program is the same as on one device, so gradients are averaged over all envs as before, with the
  partitioner inserting the collectives. Results equal the one-device run up to reduction order.
  """
  from jax.sharding import Mesh, NamedSharding, PartitionSpec as P

  mesh = Mesh(np.array(jax.devices()[:n]), ("dev",))
  if cfg.parallel == "runs":
    return jax.tree.map(lambda _: NamedSharding(mesh, P("dev")), abstract_state)

  def env_axis(x):
    ok = x.ndim >= 2 and x.shape[1] % n == 0
    return NamedSharding(mesh, P(None, "dev") if ok else P())

  replicated = NamedSharding(mesh, P())
  return abstract_state.replace(
    **{
      f: (jax.tree.map(env_axis, v) if f == "restarts" else jax.tree.map(lambda _: replicated, v))
      for f, v in abstract_state.items()
    }
  )


@functools.lru_cache(maxsize=4)
def _compiled(cfg, num_runs: int):
  """Cached per config up to run labels and seeds, so resumed runs and sweeps of other seeds in the
  same process reuse one compiled program."""
  env = envs.make(cfg.env)
  algo = agent_module(cfg).make(cfg, env)
  keys = jnp.zeros((num_runs, 2), jnp.uint32)
  ratios = jnp.zeros(num_runs)
  abstract = jax.eval_shape(jax.vmap(algo.init), keys, ratios)

  def jitted(n):
    shard = shardings(cfg, abstract, n)
    init = jax.jit(jax.vmap(algo.init), out_shardings=shard)
    chunk = jax.jit(jax.vmap(algo.chunk), in_shardings=(shard,), out_shardings=(shard, None), donate_argnums=0)
    return init, chunk

  n = device_count(cfg, num_runs)
  init, chunk = jitted(n)
  if n > 1 and jax.default_backend() == "cpu":
    # Lowering here costs nothing extra: jit reuses it when the program is first called.
    bad = runtime.unsafe_lapack(init.lower(keys, ratios).as_text() + chunk.lower(abstract).as_text())
    if bad:
      why = (
        f"the program calls LAPACK kernels ({', '.join(bad)}) that can deadlock jaxlib 0.10's XLA:CPU when "
        "a program is split over several host devices (see mjx_starts/runtime.py)"
      )
      if cfg.num_devices is not None:
        raise config_lib.ConfigError(f"num_devices: got {n}; {why}; allowed here: 1 (or null)")
      warnings.warn(f"mjx_starts: running the sweep on one device instead of {n}: {why}", RuntimeWarning)
      init, chunk = jitted(1)
  return algo, init, chunk


def _check_finite(metrics: dict, step: int):
  for k, v in metrics.items():
    if not np.all(np.isfinite(v)):
      raise NonFiniteError(
        f"non-finite value in metric {k!r} at training step {step}; "
        "the run stopped and its last good checkpoint is kept"
      )


def _gather(tree):
  """Host (numpy) copies of `tree`'s whole values: `jax.device_get` in one process; under
  `jax.distributed`, an all-gather that every process must join."""
  if jax.process_count() == 1:
    return jax.device_get(tree)
  from jax.experimental import multihost_utils

  return multihost_utils.process_allgather(tree, tiled=True)


def _barrier(name: str):
  """Under `jax.distributed`, wait until every process gets here; nothing in one process."""
  if jax.process_count() > 1:
    from jax.experimental import multihost_utils

    multihost_utils.sync_global_devices(name)


def _restore(ckpt_dir: str, state, main: bool):
  """The newest intact checkpoint, placed as `state` is. Under `jax.distributed` process 0 restores first
  (it alone moves an unreadable checkpoint aside and reports), then the others read what it chose."""
  shardings = jax.tree.map(lambda x: x.sharding, state)
  template = _gather(state)
  log = (lambda line: print(f"resume: {line}", file=sys.stderr)) if main else (lambda line: None)
  if main:
    restored, start = checkpoint.restore(ckpt_dir, template, log=log)
  _barrier("mjx_starts restore")
  if not main:
    restored, start = checkpoint.restore(ckpt_dir, template, log=log)
  return jax.tree.map(jax.device_put, restored, shardings), start


def _start(cfg, folder: str, ckpt_dir: str, metrics_path: str, resume: bool, main: bool):
  """(algo, chunk, labels, state, start chunk): the run folder's config.yaml written (by process 0), the
  sweep built and initialised, and with `resume` the newest checkpoint restored (metrics past it cut);
  without, an old metrics.jsonl removed."""
  if main:
    os.makedirs(folder, exist_ok=True)
    with open(os.path.join(folder, "config.yaml"), "w") as f:
      yaml.safe_dump(config_lib.to_dict(cfg), f, sort_keys=False)
  algo, init, chunk, labels = build(cfg)
  state = init()
  start = 0
  if resume and checkpoint.steps(ckpt_dir):
    state, start = _restore(ckpt_dir, state, main)
    if main:
      _truncate_metrics(metrics_path, start)
  elif main and os.path.exists(metrics_path):
    os.remove(metrics_path)
  return algo, chunk, labels, state, start


def _log(metrics_path: Optional[str], writer, labels: list, chunk: int, m: dict, step: int) -> None:
  """One chunk's metrics [num_runs]: a row per run of the sweep in `metrics_path` (None: not this process),
  and their means to TensorBoard (`writer`, or None)."""
  if metrics_path is not None:
    with open(metrics_path, "a") as f:
      for i, label in enumerate(labels):
        row = {"chunk": chunk, **label, **{k: float(v[i]) for k, v in m.items()}}
        f.write(json.dumps(row) + "\n")
  if writer is not None:
    for k, v in m.items():
      writer.add_scalar(k, float(np.mean(v)), step)
    writer.flush()


def run(
  cfg, out_dir: str = "runs", resume: bool = False, max_chunks: Optional[int] = None, progress: bool = True
) -> tuple[str, float]:
  """Train `cfg` to its end (or `max_chunks` more chunks); returns (run folder, wall seconds).

  Each chunk runs under `watchdog.guard`: one that does not return within `cfg.chunk_timeout`
  (default: see `watchdog.limit`) ends the process with a report and exit code `watchdog.EXIT_CODE`.

  Under `jax.distributed` (`train.py --distributed`) every process runs this with the same `cfg`; the
  sweep is sharded over all processes' devices, and process 0 alone writes the run folder (config,
  metrics, TensorBoard, checkpoints of the whole state, gathered from all processes, and the curves),
  which must be on a file system every process reads, for `--resume`.
  """
  main = jax.process_index() == 0
  folder = os.path.join(out_dir, cfg.name)
  ckpt_dir = os.path.join(folder, "checkpoints")
  metrics_path = os.path.join(folder, "metrics.jsonl")
  algo, chunk, labels, state, start = _start(cfg, folder, ckpt_dir, metrics_path, resume, main)

  end = algo.num_chunks if max_chunks is None else min(algo.num_chunks, start + max_chunks)
  writer = _tensorboard(folder) if main else None
  bar = _progress(progress and main, total=algo.num_chunks, initial=start, desc=cfg.name)
  t0 = time.time()
  first_chunk_s = None
  try:
    for c in range(start, end):
      what = (
        f"chunk {c + 1} of {algo.num_chunks} of run {cfg.name!r} ({len(labels)} runs vmapped, {cfg.env}, {cfg.agent})"
      )
      t_chunk = time.time()
      with watchdog.guard(watchdog.limit(first_chunk_s, cfg.chunk_timeout), what, lambda: _last_checkpoint(ckpt_dir)):
        state, m = chunk(state)
        m = _gather(m)
      first_chunk_s = first_chunk_s if first_chunk_s is not None else time.time() - t_chunk
      step = int(np.max(m["steps"]))
      _check_finite(m, step)
      _log(metrics_path if main else None, writer, labels, c + 1, m, step)
      if cfg.checkpoint_every and ((c + 1) % cfg.checkpoint_every == 0 or c + 1 == end):
        whole = _gather(state)
        if main:
          checkpoint.save(ckpt_dir, c + 1, whole)
        _barrier(f"mjx_starts checkpoint {c + 1}")
      if bar is not None:
        shown = {k: f"{np.mean(m[k]):.3g}" for k in ("eval_return", "eval_success") if k in m}
        bar.set_postfix(step=step, **shown)
        bar.update(1)
  finally:
    if bar is not None:
      bar.close()
    if writer is not None:
      writer.close()
  if main and os.path.exists(metrics_path):
    from mjx_starts import plots

    plots.curves(metrics_path, os.path.join(folder, "curves.png"), title=f"{cfg.name} ({cfg.env}, {cfg.agent})")
  return folder, time.time() - t0


def _last_checkpoint(ckpt_dir: str) -> str:
  """The watchdog's line on what survives a hang (listed only when it reports)."""
  last = checkpoint.steps(ckpt_dir)
  return f"last good checkpoint: {os.path.join(ckpt_dir, str(last[-1]))}" if last else "no checkpoint yet"


def _truncate_metrics(path: str, upto_chunk: int):
  """Drop metric rows past the checkpoint being resumed from, so a resumed run logs each chunk once."""
  if not os.path.exists(path):
    return
  with open(path) as f:
    rows = [l for l in f if json.loads(l)["chunk"] <= upto_chunk]
  tmp = path + ".tmp"
  with open(tmp, "w") as f:
    f.writelines(rows)
  os.replace(tmp, path)


def _tensorboard(folder):
  try:
    from tensorboardX import SummaryWriter
  except ImportError:
    return None
  return SummaryWriter(os.path.join(folder, "tb"))


def _progress(enabled, **kwargs):
  if not enabled:
    return None
  from tqdm import tqdm

  return tqdm(unit="eval", **kwargs)
