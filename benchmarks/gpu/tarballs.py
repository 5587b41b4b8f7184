"""Tarballs of a family's folder: what a call returns (`make_tgz`), and what the next call carries in (`carry_in`)."""

from __future__ import annotations

import glob
import io
import json
import os
import shutil
import tarfile
import tempfile

from procs import read_json

MAX_FILE_BYTES = 15 * 2**20  # 16 MiB per file, with room
SKIP_DIRS = ("checkpoints", "tb", "__pycache__")
CACHE = "jax_cache"  # JAX's persistent compilation cache of a family (fig3, fig4): in the tarball if small
CACHE_MAX_BYTES = 8 * 2**20


def dir_bytes(path: str) -> int:
  return sum(os.path.getsize(os.path.join(d, f)) for d, _, fs in os.walk(path) for f in fs)


def _filtered_metrics(path: str, keep: tuple) -> bytes:
  """metrics.jsonl with only the keys `keep`, floats to 5 significant digits."""
  out = io.StringIO()
  with open(path) as f:
    for line in f:
      if line.strip():
        row = json.loads(line)
        out.write(
          json.dumps({k: float(f"{row[k]:.5g}") if isinstance(row[k], float) else row[k] for k in keep if k in row})
        )
        out.write("\n")
  return out.getvalue().encode()


# What each level of make_tgz keeps of a metrics.jsonl: all; what plots and the summary read; what the
# figures and Figure 3's seed filter need (Figure 3's 312 runs x 1,250 chunks are 225 MB of JSON in full).
FIGURE_KEYS = ("chunk", "seed", "ratio", "steps", "eval_return", "eval_success", "eval_any_success")
FIGURE_KEYS += ("train_success", "train_hits_original")
METRIC_KEYS = FIGURE_KEYS + ("buffered_step_share", "entropy", "policy_scale", "train_episode_return")
LEVELS = (None, METRIC_KEYS, FIGURE_KEYS)


def make_tgz(src: str, arcroot: str, dest: str, limit: int = MAX_FILE_BYTES) -> dict:
  """Tar+gzip `src` (as `arcroot/...`) into `dest` without checkpoints, TensorBoard events and the merged
  copies of metrics under `figure/` (`parts.py draw` rebuilds them); while that is over `limit`, again
  with the compilation cache left out and each metrics.jsonl cut to fewer keys (`LEVELS`).
  Returns {members, bytes, metrics_keys (None: all), cache_included}."""
  skip = SKIP_DIRS + ((CACHE,) if dir_bytes(os.path.join(src, CACHE)) > CACHE_MAX_BYTES else ())
  raw = sum(os.path.getsize(p) for p in glob.glob(os.path.join(src, "**", "metrics.jsonl"), recursive=True))
  levels = LEVELS if raw < 4 * limit else LEVELS[1:]  # full JSON metrics gzip about 3.5x
  for keep in levels:
    members = 0
    with tarfile.open(dest, "w:gz", compresslevel=6) as tar:
      for dirpath, dirnames, filenames in os.walk(src):
        dirnames[:] = sorted(d for d in dirnames if d not in skip and not d.endswith((".tmp", ".tmp-shim")))
        for name in sorted(filenames):
          path = os.path.join(dirpath, name)
          rel = os.path.relpath(path, src)
          if name.endswith(".tmp") or (name == "metrics.jsonl" and rel.split(os.sep)[0] == "figure"):
            continue
          arc = os.path.join(arcroot, rel)
          if keep is not None and name == "metrics.jsonl":
            data = _filtered_metrics(path, keep)
            info = tarfile.TarInfo(arc)
            info.size, info.mtime = len(data), int(os.path.getmtime(path))
            tar.addfile(info, io.BytesIO(data))
          else:
            tar.add(path, arc, recursive=False)
          members += 1
    size = os.path.getsize(dest)
    info = {"members": members, "bytes": size, "metrics_keys": keep, "cache_included": CACHE not in skip}
    if size <= limit:
      return info
    skip = skip + (CACHE,)
  return {**info, "over_limit": True}


def last_chunk(metrics_path: str) -> int:
  """The last chunk in a metrics file (0 when there is none)."""
  best = 0
  if os.path.exists(metrics_path):
    with open(metrics_path) as f:
      for line in f:
        if line.strip():
          best = max(best, json.loads(line).get("chunk", 0))
  return best


def carry_in(state: str, family: str, work: str) -> list:
  """Restore the complete run folders of `family` from tarballs an earlier call returned (`<state>/*.tgz`,
  carried in): one whose reproduce.json has all its chunks replaces the local one when that has fewer.
  An incomplete one is not taken (the tarball has no checkpoint, so it would start over anyway); a folder
  the warm machine still holds, with its checkpoint, stays."""
  taken = []
  for tgz in sorted(glob.glob(os.path.join(state, "*.tgz"))):
    with tempfile.TemporaryDirectory() as tmp:
      try:
        with tarfile.open(tgz) as tar:
          members = [m for m in tar.getmembers() if m.name.startswith(family + "/") and (m.isfile() or m.isdir())]
          members = [m for m in members if ".." not in m.name.split("/") and not m.name.startswith("/")]
          tar.extractall(tmp, members=members)
      except (OSError, tarfile.TarError) as e:
        print(f"[gpu] cannot read {tgz}: {e}", flush=True)
        continue
      base = os.path.join(tmp, family)
      cache = os.path.join(base, CACHE)
      for dirpath, _, files in os.walk(cache):
        for f in files:
          dest = os.path.join(work, family, CACHE, os.path.relpath(os.path.join(dirpath, f), cache))
          if not os.path.exists(dest):
            os.makedirs(os.path.dirname(dest), exist_ok=True)
            shutil.copy(os.path.join(dirpath, f), dest)
      for metrics in glob.glob(os.path.join(base, "**", "metrics.jsonl"), recursive=True):
        rel = os.path.relpath(os.path.dirname(metrics), base)
        if rel.split(os.sep)[0] in ("logs", "figure", CACHE):
          continue
        local = os.path.join(work, family, rel)
        rec = read_json(os.path.join(os.path.dirname(metrics), "reproduce.json"), {})
        if not rec.get("num_chunks") or last_chunk(metrics) < rec["num_chunks"]:
          continue
        if last_chunk(metrics) > last_chunk(os.path.join(local, "metrics.jsonl")):
          shutil.rmtree(local, ignore_errors=True)
          shutil.copytree(os.path.dirname(metrics), local)
          taken.append(f"{rel} ({last_chunk(metrics)} chunks, from {os.path.basename(tgz)})")
  for t in taken:
    print(f"[gpu] carried in: {t}", flush=True)
  return taken
