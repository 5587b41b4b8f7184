"""A stand-in for `orbax.checkpoint` on the GPU machine, where orbax-checkpoint is not installed.

The real package needs tensorstore and uvloop (about 27 MB of wheels), which do not fit beside the other
wheels in one device call (64 MiB with the working tree). `benchmarks/gpu/run.sh` puts this folder first
on `PYTHONPATH`, on the GPU and in its CPU dry runs alike, so that:

- `mjx_starts.checkpoint` saves and restores whole training states: it calls only
  `StandardCheckpointer().save(path, {name: array}, custom_metadata=...)`, `.wait_until_finished()`,
  `.restore(path, {name: ShapeDtypeStruct})` and `.metadata(path).item_metadata.tree`. Here a
  checkpoint is the folder `path` holding `state.npz` and orbax's step-metadata file
  `_CHECKPOINT_METADATA` (JSON, with `custom_metadata` as given), written into a temporary folder and
  renamed when complete (orbax's atomicity); arrays come back bit for bit. Checkpoints written by it
  are read only by it, not by orbax.
- Brax's PPO imports (`brax.training.checkpoint`, `flax.training.orbax_utils` import `orbax.checkpoint`
  at module level) succeed; saving a Brax checkpoint (never asked for here) raises.
"""

from __future__ import annotations

import json
import os
import shutil
import types

import numpy as np

SHIM = True  # lets a run report which orbax it used
_FILE = "state.npz"
_STEP_METADATA = "_CHECKPOINT_METADATA"


class StandardCheckpointer:
  """`save(path, {str: array})`, `wait_until_finished()`, `restore(path, abstract)` over one .npz file."""

  def save(self, path, item: dict, force: bool = False, custom_metadata: dict | None = None, **_):
    path = os.path.abspath(os.fspath(path))
    if os.path.exists(path):
      if not force:
        raise ValueError(f"checkpoint folder exists: {path}")
      shutil.rmtree(path)
    tmp = path + ".tmp-shim"  # not all digits, so mjx_starts.checkpoint.steps never lists it
    shutil.rmtree(tmp, ignore_errors=True)
    os.makedirs(tmp)
    arrays = {str(k): np.asarray(v) for k, v in item.items()}
    with open(os.path.join(tmp, _FILE), "wb") as f:
      np.savez(f, **arrays)
      f.flush()
      os.fsync(f.fileno())
    with open(os.path.join(tmp, _STEP_METADATA), "w") as f:
      json.dump({"custom_metadata": custom_metadata or {}}, f)
    os.replace(tmp, path)

  def wait_until_finished(self):
    """Saving is synchronous here."""

  def metadata(self, path):
    """`.item_metadata.tree`: {name: (shape, dtype)} of the saved arrays, as orbax's metadata gives them."""
    with np.load(os.path.join(os.fspath(path), _FILE), allow_pickle=False) as z:
      tree = {k: types.SimpleNamespace(shape=z[k].shape, dtype=z[k].dtype) for k in z.files}
    return types.SimpleNamespace(item_metadata=types.SimpleNamespace(tree=tree))

  def restore(self, path, target=None, **_):
    with np.load(os.path.join(os.fspath(path), _FILE), allow_pickle=False) as z:
      out = {k: z[k] for k in z.files}
    if target is not None:
      if set(target) != set(out):
        raise ValueError(f"checkpoint {path}: keys differ from the template ({len(out)} vs {len(target)})")
      for k, t in target.items():
        if tuple(out[k].shape) != tuple(t.shape) or out[k].dtype != np.dtype(t.dtype):
          raise ValueError(f"checkpoint {path}: leaf {k} is {out[k].dtype}{out[k].shape}, template {t.dtype}{t.shape}")
    return out


def _missing(name):
  def fail(*args, **kwargs):
    raise NotImplementedError(f"orbax.checkpoint.{name}: not in the GPU runs' stand-in (benchmarks/gpu/orbax_shim)")

  return fail


PyTreeCheckpointer = CheckpointManager = Checkpointer = _missing("checkpointers other than StandardCheckpointer")
SaveArgs = RestoreArgs = Transform = _missing("SaveArgs/RestoreArgs/Transform")
