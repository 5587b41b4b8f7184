"""The in-process training driver of Figures 3 and 4 (`parts.py drive`) and their figure (`parts.py draw`).

Each runs in a child of a part. JAX (through mjx_starts) is imported only inside these functions, so the
orchestrator can import this module for the arms' names without importing JAX.
"""

from __future__ import annotations

import glob
import json
import os
import shutil
import sys
import time

from procs import read_json, write_json
from tarballs import CACHE

FIG3_ARMS = ("fig3_thrower_ppo_baseline", "fig3_thrower_ppo_episodic")
# Figure 3's protocol with the start rules beyond the paper (reproduce.FIGURES["fig3_rules"], docs/rules.md)
FIG3_RULE_ARMS = ("fig3_thrower_ppo_learnability", "fig3_thrower_ppo_novelty", "fig3_thrower_ppo_learnability_keep")
# The families drawn with `mjx_starts.reproduce` (their figure there, its seed filter), and their arms
FIGURE_ARMS = {"fig3": FIG3_ARMS, "fig3_rules": FIG3_RULE_ARMS}
FIG4_VARIANTS = ("baseline", "uniform_h10", "prioritized_h10", "uniform_h1000", "prioritized_h1000")


class DeadlineReached(Exception):
  pass


def _patch_optional_imports():
  """Without matplotlib the run folders get no curves.png (the tarball's metrics redraw them here); a
  TensorBoard writer that fails to import for any reason is left out as if not installed."""
  try:
    import matplotlib  # noqa: F401
  except Exception:  # noqa: BLE001
    from mjx_starts import plots

    plots.curves = lambda *a, **k: None
    print("[drive] matplotlib missing: no curves.png (the figure: `parts.py draw` here, from the tarball)", flush=True)
  try:
    from tensorboardX import SummaryWriter  # noqa: F401
  except Exception as e:  # noqa: BLE001
    sys.modules["tensorboardX"] = None
    print(f"[drive] tensorboardX unusable ({type(e).__name__}): no tb/ events", flush=True)


def drive(fam: str, out: str, arms: list, stop_at: float, dry: bool, seeds: str | None):
  """Train each arm (a config of configs/paper) to its end with `mjx_starts.reproduce.run`, resuming from
  its checkpoint when this machine still holds one. Checkpoints are written only when `stop_at` comes
  near (the state of chunk c, saved before chunk c+1 would start), so a call ends on time and the next
  call on the warm machine resumes bit for bit; arms already complete are skipped."""
  from mjx_starts import runtime

  runtime.configure()
  import jax
  import numpy as np

  from mjx_starts import checkpoint, runner

  # Compiled programs kept beside the run folders: a later call on the warm machine (or one that carries
  from mjx_starts.experiments import reproduce

  # the tarball in, when the cache fits in it) skips the compile of each arm.
  for option, value in (
    ("jax_compilation_cache_dir", os.path.join(out, CACHE)),
    ("jax_persistent_cache_min_compile_time_secs", 1.0),
    ("jax_persistent_cache_enable_xla_caches", "xla_gpu_per_fusion_autotune_cache_dir"),  # GPU autotuning too
  ):
    try:
      jax.config.update(option, value)
    except Exception as e:  # noqa: BLE001 - a JAX without the option compiles as before
      print(f"[drive] jax option {option}: {type(e).__name__}: {e}", flush=True)

  _patch_optional_imports()
  overrides = ["checkpoint_every=0"]  # saves only at the deadline (a 3.6 GB state each for Figure 3's episodic arm)
  if dry:
    overrides += dry_overrides(fam)
  if seeds:
    a, b = (int(x) for x in seeds.split(":"))
    overrides += [f"seed={a}", f"num_seeds={b - a}"]
    out = os.path.join(out, "slices", f"s{a}-{b}")
  os.makedirs(out, exist_ok=True)
  timing = {"interval": []}
  stop_after = int(os.environ.get("GPU_STOP_AFTER") or 0)  # tests: stop each arm after this many chunks
  orig_build = runner.build

  def build(cfg):
    algo, init, chunk, labels = orig_build(cfg)
    ckpt_dir = os.path.join(out, cfg.name, "checkpoints")
    per_chunk = algo.steps_per_iter * algo.iters_per_chunk
    calls = []

    def guarded(state):
      t = time.time()
      if calls:
        timing["interval"].append(t - calls[-1])
      calls.append(t)
      recent = timing["interval"][1:][-5:] or timing["interval"][-1:]
      est = max(recent) if recent else 0.0
      nbytes = sum(x.nbytes for x in jax.tree.leaves(state))
      save_s = 5 + nbytes / 150e6
      forced = stop_after and len(calls) > stop_after
      if calls[1:] and (forced or t + 1.5 * est + save_s > stop_at):
        done = int(np.max(jax.device_get(state.steps))) // per_chunk
        t_save = time.time()
        checkpoint.save(ckpt_dir, done, state, keep=1)
        print(
          f"[drive] {cfg.name}: deadline near; saved chunk {done} ({nbytes / 2**20:.0f} MiB) in "
          f"{time.time() - t_save:.0f} s; the next call on this warm machine resumes it",
          flush=True,
        )
        raise DeadlineReached(done)
      return chunk(state)

    return algo, init, guarded, labels

  runner.build = build
  for name in arms:
    fig = reproduce.Figure(fam, fam, "eval_return", ((fam, (name,)),))  # one arm (`only` matches substrings)
    remaining = stop_at - time.time()
    if remaining < (20 if dry else 120):  # its compile alone may take that long
      print(f"[drive] {name}: not started, {remaining:.0f} s left", flush=True)
      continue
    timing["interval"] = []
    t0 = time.time()
    record_path = os.path.join(out, name, "reproduce.json")
    before = reproduce._read_json(record_path)
    try:
      reproduce.run(fig, out, resume=True, overrides=tuple(overrides), progress=False)
    except DeadlineReached:
      algo = orig_build(reproduce.load_config(name, tuple(overrides)))[0]
      rec = {
        "wall_s": before.get("wall_s", 0.0) + time.time() - t0,
        "loop_s": before.get("loop_s", 0.0) + time.time() - t0,
        "calls": before.get("calls", 0) + 1,
        "device": jax.devices()[0].device_kind,
        "chunks": reproduce._last_chunk(os.path.join(out, name, "metrics.jsonl")),
        "num_chunks": algo.num_chunks,
      }
      with open(record_path, "w") as f:
        json.dump(rec, f, indent=1)
      print(f"[drive] {name}: stopped at the deadline, {rec['chunks']}/{rec['num_chunks']} chunks", flush=True)
      break
    steady = timing["interval"][1:]
    if timing["interval"]:
      print(
        f"[drive] {name}: {len(timing['interval']) + 1} chunks this call, the first (with its compile) "
        f"{timing['interval'][0]:.1f} s" + (f", then median {np.median(steady):.3f} s per chunk" if steady else ""),
        flush=True,
      )


def dry_overrides(fam: str) -> list:
  """Tiny sizes for `--dry` on the CPU: 2 seeds, Figure 3 3 chunks of 2,000 steps, Figure 4 2 of 1,920."""
  if fam in FIGURE_ARMS:
    return ["num_seeds=2", "total_steps=6000"]
  return ["num_seeds=2", "total_steps=3840", "eval.every=1920"]


def draw(fam: str, out: str, dry: bool = False):
  """Merge each arm's run folder with its seed slices into `<out>/figure/` (each run, a (ratio, seed), from
  the one folder where it got furthest), then write the figure (Figure 3: `mjx_starts.reproduce.draw`, its
  table and PNG; Figure 4: eval returns) and `figure/summary.json`."""
  from mjx_starts import loop, plots
  from mjx_starts.experiments import reproduce

  fig_dir = os.path.join(out, "figure")
  shutil.rmtree(fig_dir, ignore_errors=True)
  os.makedirs(fig_dir)
  arms = FIGURE_ARMS.get(fam) or tuple(f"fig4_halfcheetah_{v}" for v in FIG4_VARIANTS)
  summary = {"arms": {}}
  for name in arms:
    cfg = reproduce.load_config(name, tuple(dry_overrides(fam) if dry else ()))
    num_chunks = loop.chunk_counts(cfg, cfg.ppo.num_envs * cfg.ppo.unroll_length)[1]
    expected = cfg.num_seeds * len(cfg.ratios if cfg.ratios is not None else (cfg.starts.ratio,))
    sources = [os.path.join(out, name)] + sorted(glob.glob(os.path.join(out, "slices", "*", name)))
    best, record, cfg_src = {}, {"wall_s": 0.0, "calls": 0}, None  # run -> (chunks, its rows)
    info = {"sources": []}
    for src in sources:
      path = os.path.join(src, "metrics.jsonl")
      if not os.path.exists(path):
        continue
      rec = read_json(os.path.join(src, "reproduce.json"), {})
      info["sources"].append({"folder": os.path.relpath(src, out), **rec})
      record["wall_s"] += rec.get("wall_s", 0.0)
      record["calls"] += rec.get("calls", 0)
      record["device"] = rec.get("device", record.get("device"))
      cfg_src = cfg_src or os.path.join(src, "config.yaml")
      runs = {}
      for r in plots.load(path):
        runs.setdefault((r["ratio"], r["seed"]), []).append(r)
      for run, rs in runs.items():
        if run not in best or len(rs) > best[run][0]:
          best[run] = (len(rs), rs)
    if not best:
      summary["arms"][name] = {"complete": False, "chunks": 0, "num_chunks": num_chunks, "runs": 0}
      continue
    rows = [r for run in sorted(best) for r in sorted(best[run][1], key=lambda r: r["chunk"])]
    done = [n for n, _ in best.values()]
    info.update(
      runs=len(best),
      runs_expected=expected,
      chunks=min(done),
      num_chunks=num_chunks,
      complete=len(best) >= expected and min(done) >= num_chunks,
      wall_s=record["wall_s"],
      device=record.get("device"),
    )
    dest = os.path.join(fig_dir, name)
    os.makedirs(dest)
    with open(os.path.join(dest, "metrics.jsonl"), "w") as f:
      f.writelines(json.dumps(r) + "\n" for r in rows)
    if cfg_src and os.path.exists(cfg_src):
      shutil.copy(cfg_src, os.path.join(dest, "config.yaml"))
    write_json(os.path.join(dest, "reproduce.json"), record)
    if fam in FIGURE_ARMS:
      f3 = reproduce.FIGURES[fam]
      stats = reproduce.summarize(reproduce.keep_runs(rows, f3.hit_within), f3.metric)
      info["kept"] = {str(k): {kk: vv for kk, vv in v.items() if kk != "curve"} for k, v in stats.items()}
    else:
      by = plots.mean_se(rows, "eval_return")
      info["eval_return"] = {
        str(k): {"steps": s.tolist(), "mean": m.tolist(), "se": e.tolist()} for k, (s, m, e) in by.items()
      }
    summary["arms"][name] = info
  try:
    import matplotlib  # noqa: F401

    has_mpl = True
  except Exception:  # noqa: BLE001
    has_mpl = False
    summary["figure"] = "not drawn: matplotlib missing (redraw here from the tarball, README.md beside run.sh)"
  if has_mpl and fam in FIGURE_ARMS:
    png, md, _ = reproduce.draw(reproduce.FIGURES[fam], fig_dir)
    summary["figure"] = [os.path.relpath(png, out), os.path.relpath(md, out)]
  elif has_mpl:
    summary["figure"] = [os.path.relpath(fig4_plot(summary, fig_dir), out)]
  write_json(os.path.join(fig_dir, "summary.json"), summary)
  for name, info in summary["arms"].items():
    print(f"[draw] {name}: {info.get('chunks')}/{info.get('num_chunks')} chunks, complete={info.get('complete')}")


def fig4_plot(summary: dict, fig_dir: str) -> str:
  import matplotlib
  import numpy as np

  matplotlib.use("Agg")
  import matplotlib.pyplot as plt

  fig, ax = plt.subplots(figsize=(7, 4.5))
  for name, info in summary["arms"].items():
    for _, c in (info.get("eval_return") or {}).items():
      s, m, e = (np.asarray(c[k]) for k in ("steps", "mean", "se"))
      ax.plot(s, m, label=name.replace("fig4_halfcheetah_", ""))
      ax.fill_between(s, m - e, m + e, alpha=0.2)
  ax.set_xlabel("training steps")
  ax.set_ylabel("eval return (mean ± s.e. over seeds)")
  ax.set_title("halfcheetah, PPO (paper Figure 4)")
  ax.legend(fontsize=8)
  fig.tight_layout()
  path = os.path.join(fig_dir, "fig4_halfcheetah.png")
  fig.savefig(path, dpi=110)
  plt.close(fig)
  return path
