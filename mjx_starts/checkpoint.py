"""Checkpoints of whole training states (params, optimizer, buffers, priorities, RNG), via orbax.

`save` writes `<dir>/<step>` through orbax, which writes into a temporary folder and renames it when
complete, so a crash mid-write never leaves a half checkpoint; older checkpoints beyond `keep` are
removed only after the new one is complete. The state is stored as a flat mapping of its non-empty
leaves (orbax refuses zero-size arrays, such as `act` of an env without actuator state; empty leaves
come back from the template), and orbax's step metadata records, in the same atomic write, the
project version (and git revision) that wrote it and every leaf's path, shape, dtype and CRC-32.

`restore` needs a template state of the same structure (a freshly initialised one) and returns the
saved values bit for bit. What can go wrong is reported, never as a traceback from inside orbax:

- A checkpoint of another structure (written before a field was added, or by a run of another
  config) raises `IncompatibleCheckpoint`, naming the fields it lacks or has extra, or the leaves whose
  shape differs, the version that wrote it, and what to do.
- An unreadable one (a truncated or deleted file, a checksum that fails) is moved aside to
  `<step>.corrupt-<n>` (never deleted) and the newest intact one before it is restored, each step
  reported through `log`; with none intact, `NoIntactCheckpoint`.
"""

from __future__ import annotations

import datetime
import functools
import json
import os
import re
import shutil
import subprocess
import sys
import zlib

import jax
import numpy as np

FORMAT = 1  # layout of the metadata below; a checkpoint without it predates this module's metadata
_META = "mjx_starts"  # key of our record in orbax's custom step metadata
_STEP_METADATA = "_CHECKPOINT_METADATA"  # orbax's step metadata file, written inside the atomic save


class CheckpointError(RuntimeError):
  """A checkpoint that cannot be resumed from; the message says which, why and what to do."""


class IncompatibleCheckpoint(CheckpointError):
  """The checkpoint holds a training state of another structure than this run's."""


class NoIntactCheckpoint(CheckpointError):
  """Every checkpoint in the folder is unreadable (all were moved aside)."""


class CorruptCheckpoint(CheckpointError):
  """One checkpoint's files are missing, cut short or fail their checksums."""


def _checkpointer():
  import orbax.checkpoint as ocp  # lazy: runs that write no checkpoints never need orbax

  if jax.process_count() == 1:
    return ocp.StandardCheckpointer()
  # Under `jax.distributed` the runner has process 0 save host copies of the whole state and every process
  # restore by itself, so orbax must neither wait for the other processes nor leave the writing to one.
  me = jax.process_index()
  alone = ocp.options.MultiprocessingOptions(
    primary_host=me, active_processes={me}, barrier_sync_key_prefix=f"mjx_starts_process_{me}"
  )
  return ocp.StandardCheckpointer(multiprocessing_options=alone)


def steps(directory: str) -> list[int]:
  """The completed checkpoints in `directory`, oldest first."""
  if not os.path.isdir(directory):
    return []
  return sorted(int(n) for n in os.listdir(directory) if re.fullmatch(r"\d+", n))


def _path(keys) -> str:
  return jax.tree_util.keystr(keys, simple=True, separator=".")


def _crc(x: np.ndarray) -> int:
  return zlib.crc32(np.ascontiguousarray(x).reshape(-1).view(np.uint8))


def _leaves(tree) -> list[tuple[str, np.ndarray]]:
  return [(_path(k), np.asarray(x)) for k, x in jax.tree_util.tree_flatten_with_path(tree)[0]]


@functools.lru_cache(maxsize=1)
def _revision() -> str | None:
  """The git revision of this source tree, when it is a git checkout."""
  try:
    out = subprocess.run(
      ["git", "rev-parse", "--short=12", "HEAD"],
      cwd=os.path.dirname(os.path.abspath(__file__)),
      capture_output=True,
      text=True,
      timeout=10,
    )
  except (OSError, subprocess.SubprocessError):
    return None
  return (out.stdout.strip() or None) if out.returncode == 0 else None


def _this_version() -> dict:
  from mjx_starts import __version__

  return {"version": __version__, "revision": _revision()}


def _version_text(meta: dict) -> str:
  rev = meta.get("revision")
  return f"mjx_starts {meta.get('version', 'unknown')}" + (f" (git {rev})" if rev else "")


def save(directory: str, step: int, state, keep: int = 2) -> str:
  """Write `state` as checkpoint `step` in `directory` (atomically); keep the newest `keep`."""
  path = os.path.abspath(os.path.join(directory, str(step)))
  if os.path.exists(path):
    shutil.rmtree(path)
  leaves = _leaves(state)
  meta = {
    "format": FORMAT,
    **_this_version(),
    "written": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    "leaves": [[p, list(x.shape), str(x.dtype), _crc(x) if x.size else None] for p, x in leaves],
  }
  ckptr = _checkpointer()
  ckptr.save(path, {str(i): x for i, (_, x) in enumerate(leaves) if x.size}, custom_metadata={_META: meta})
  ckptr.wait_until_finished()
  for old in steps(directory)[:-keep]:
    shutil.rmtree(os.path.join(directory, str(old)))
  return path


def restore(directory: str, template, step: int | None = None, log=None):
  """(state, step) of the newest intact (or the given) checkpoint, shaped like `template`.

  Without `step`, an unreadable newest checkpoint is moved aside to `<step>.corrupt-<n>` and the one
  before it tried, each reported through `log` (default: a line on stderr); `NoIntactCheckpoint`
  when none is left. With `step`, that checkpoint only (`CorruptCheckpoint` if it is unreadable,
  nothing is moved). `IncompatibleCheckpoint` when the newest readable one has another structure.
  """
  log = log or (lambda line: print(line, file=sys.stderr, flush=True))
  done = steps(directory)
  if not done:
    raise FileNotFoundError(f"no checkpoint in {directory}")
  if step is not None:
    return _restore(os.path.join(directory, str(step)), template), step
  aside = []
  for s in reversed(done):
    path = os.path.join(directory, str(s))
    try:
      state = _restore(path, template)
    except CorruptCheckpoint as e:
      moved = _move_aside(path)
      aside.append(moved)
      log(f"checkpoint {path} is unreadable ({e}); moved aside to {moved}")
      continue
    if aside:
      log(f"resuming from the newest intact checkpoint, {path}")
    return state, s
  raise NoIntactCheckpoint(
    f"no intact checkpoint in {directory}: every one was unreadable and moved aside ({', '.join(aside)}); "
    "start a fresh run (without --resume)"
  )


def _move_aside(path: str) -> str:
  n = 1
  while os.path.exists(f"{path}.corrupt-{n}"):
    n += 1
  os.rename(path, f"{path}.corrupt-{n}")
  return f"{path}.corrupt-{n}"


def _restore(path: str, template):
  path = os.path.abspath(path)
  template_leaves = _leaves(template)
  meta = _read_meta(path)
  if meta is None:
    return _restore_legacy(path, template, template_leaves)
  saved = {p: (tuple(shape), dtype, crc, i) for i, (p, shape, dtype, crc) in enumerate(meta["leaves"])}
  _check_structure(path, meta, saved, template_leaves)
  index = {p: str(saved[p][3]) for p, x in template_leaves if x.size}
  arrays = _read(path, {index[p]: jax.ShapeDtypeStruct(x.shape, x.dtype) for p, x in template_leaves if x.size})
  leaves = []
  for p, x in template_leaves:
    a = np.asarray(arrays[index[p]]) if x.size else x
    if x.size and (a.shape != x.shape or a.dtype != x.dtype or _crc(a) != saved[p][2]):
      raise CorruptCheckpoint(f"the data of `{p}` fails its checksum")
    leaves.append(a)
  return jax.tree.unflatten(jax.tree.structure(template), leaves)


def _read_meta(path: str) -> dict | None:
  """Our record from the checkpoint's step metadata; None for a checkpoint written before we kept one."""
  try:
    with open(os.path.join(path, _STEP_METADATA)) as f:
      step_meta = json.load(f)
  except FileNotFoundError:
    raise CorruptCheckpoint(f"its metadata file {_STEP_METADATA} is missing") from None
  except (OSError, ValueError) as e:
    raise CorruptCheckpoint(f"its metadata file {_STEP_METADATA} is unreadable: {e}") from None
  meta = (step_meta.get("custom_metadata") or {}).get(_META) if isinstance(step_meta, dict) else None
  if meta is None:
    return None
  if not isinstance(meta, dict) or not isinstance(meta.get("leaves"), list):
    raise CorruptCheckpoint(f"its metadata file {_STEP_METADATA} holds no list of leaves")
  return meta


def _read(path: str, stored: dict) -> dict:
  """orbax's restore of `stored` (str index -> ShapeDtypeStruct), with any failure as one line."""
  _quiet_closed_loop()
  try:
    return _checkpointer().restore(path, stored)
  except Exception as e:  # tensorstore / orbax errors of many types: a file missing, cut short, garbled
    raise CorruptCheckpoint(_first_line(e)) from None


def _quiet_closed_loop():
  """When orbax fails a read, tensorstore may still finish other reads, whose callbacks then find orbax's
  event loop closed; Python prints each as an unraisable ``RuntimeError('Event loop is closed')`` with a
  traceback from inside asyncio, possibly after `restore` has returned. From the first read on, drop
  exactly those; pass on the rest."""
  previous = sys.unraisablehook
  if getattr(previous, "_drops_closed_loop", False):
    return

  def hook(unraisable):
    if not (isinstance(unraisable.exc_value, RuntimeError) and str(unraisable.exc_value) == "Event loop is closed"):
      previous(unraisable)

  hook._drops_closed_loop = True
  sys.unraisablehook = hook


def _first_line(e: Exception, limit: int = 240) -> str:
  text = " ".join(str(e).split()) or type(e).__name__
  return text if len(text) <= limit else text[: limit - 3] + "..."


def _check_structure(path: str, meta: dict, saved: dict, template_leaves: list):
  ours = {p: (x.shape, str(x.dtype)) for p, x in template_leaves}
  lacks = _collapse([p for p in ours if p not in saved], list(ours))
  extra = _collapse([p for p in saved if p not in ours], list(saved))
  differ = [
    f"`{p}` {_shape(saved[p][:2])} in the checkpoint, {_shape(ours[p])} in this run"
    for p in ours
    if p in saved and (saved[p][0], saved[p][1]) != ours[p]
  ]
  if not (lacks or extra or differ):
    return
  what = []
  if lacks:
    what.append(f"it lacks {_names(lacks)}")
  if extra:
    what.append(f"it has {_names(extra)} that this version's state does not")
  if differ:
    what.append(f"leaves differ in shape or dtype: {_names(differ, quote=False)}")
  fix = "start a fresh run (without --resume, or under another name), or resume with the version that wrote it" + (
    f" (git checkout {meta['revision']})" if meta.get("revision") else ""
  )
  if differ and not (lacks or extra):
    fix = "resume with the config that wrote it (runs/<name>/config.yaml of that run), or start a fresh run"
  raise IncompatibleCheckpoint(
    f"checkpoint {path} does not match this run's training state: {'; '.join(what)}. "
    f"It was written by {_version_text(meta)} on {meta.get('written', 'an unknown date')}; "
    f"this is {_version_text(_this_version())}. To continue: {fix}."
  )


def _restore_legacy(path: str, template, template_leaves: list):
  """A checkpoint without our metadata (written by mjx_starts before it kept one): leaves by index."""
  ours = {str(i): (p, x) for i, (p, x) in enumerate(template_leaves) if x.size}
  try:
    tree = _checkpointer().metadata(path).item_metadata.tree
    theirs = {k: (tuple(v.shape), str(np.dtype(v.dtype))) for k, v in tree.items()}
  except Exception as e:
    raise CorruptCheckpoint(f"its array metadata is unreadable: {_first_line(e)}") from None
  if theirs.keys() != ours.keys() or any(theirs[k] != (x.shape, str(x.dtype)) for k, (_, x) in ours.items()):
    first = next(
      (
        f"; the first that differs is `{p}`, {_shape((x.shape, x.dtype))} here"
        for k, (p, x) in ours.items()
        if theirs.get(k) != (x.shape, str(x.dtype))
      ),
      "",
    )
    raise IncompatibleCheckpoint(
      f"checkpoint {path} does not match this run's training state: it was written by an earlier mjx_starts "
      f"that recorded neither its version nor the state's field names, and holds {len(theirs)} arrays where "
      f"this version's state has {len(ours)}{first}. This is {_version_text(_this_version())}. To continue: "
      "start a fresh run (without --resume, or under another name), or resume with the version that wrote it."
    )
  arrays = _read(path, {k: jax.ShapeDtypeStruct(x.shape, x.dtype) for k, (_, x) in ours.items()})
  leaves = [np.asarray(arrays[str(i)]) if x.size else x for i, (_, x) in enumerate(template_leaves)]
  return jax.tree.unflatten(jax.tree.structure(template), leaves)


def _collapse(paths: list[str], universe: list[str]) -> list[str]:
  """`paths` with every subtree wholly in it named by its root (a missing field, not its 40 leaves)."""
  chosen = set(paths)
  out = []
  for p in paths:
    parts = p.split(".")
    for n in range(1, len(parts) + 1):
      root = ".".join(parts[:n])
      under = [q for q in universe if q == root or q.startswith(root + ".")]
      if all(q in chosen for q in under):
        if root not in out:
          out.append(root)
        break
  return out


def _names(items: list[str], quote: bool = True, limit: int = 8) -> str:
  shown = [f"`{x}`" if quote else x for x in items[:limit]]
  more = f" and {len(items) - limit} more" if len(items) > limit else ""
  return ", ".join(shown) + more


def _shape(shape_dtype) -> str:
  shape, dtype = shape_dtype
  return f"{dtype}[{', '.join(map(str, shape))}]"
