"""Checkpoints of whole training states (params, optimizer, buffers, priorities, RNG), via orbax.

`save` writes `<dir>/<step>` through orbax, which writes into a temporary folder and renames it when
complete, so a crash mid-write never leaves a half checkpoint; older checkpoints beyond `keep` are
removed only after the new one is complete. `restore` needs a template state of the same structure
(a freshly initialised one) and returns the saved values bit for bit. The state is stored as a flat
mapping of its non-empty leaves (orbax refuses zero-size arrays, such as `act` of an env without
actuator state); empty leaves come back from the template.
"""

from __future__ import annotations

import os
import re
import shutil

import jax
import numpy as np


def _checkpointer():
  import orbax.checkpoint as ocp  # lazy: runs that write no checkpoints never need orbax

  return ocp.StandardCheckpointer()


def steps(directory: str) -> list[int]:
  """The completed checkpoints in `directory`, oldest first."""
  if not os.path.isdir(directory):
    return []
  return sorted(int(n) for n in os.listdir(directory) if re.fullmatch(r"\d+", n))


def save(directory: str, step: int, state, keep: int = 2) -> str:
  path = os.path.abspath(os.path.join(directory, str(step)))
  if os.path.exists(path):
    shutil.rmtree(path)
  ckptr = _checkpointer()
  leaves = jax.tree.leaves(state)
  ckptr.save(path, {str(i): np.asarray(x) for i, x in enumerate(leaves) if np.size(x)})
  ckptr.wait_until_finished()
  for old in steps(directory)[:-keep]:
    shutil.rmtree(os.path.join(directory, str(old)))
  return path


def restore(directory: str, template, step: int | None = None):
  """(state, step) of the latest (or the given) checkpoint, shaped like `template`."""
  done = steps(directory)
  if not done:
    raise FileNotFoundError(f"no checkpoint in {directory}")
  step = done[-1] if step is None else step
  leaves = jax.tree.leaves(template)
  abstract = {
    str(i): jax.ShapeDtypeStruct(np.shape(x), np.asarray(x).dtype) for i, x in enumerate(leaves) if np.size(x)
  }
  restored = _checkpointer().restore(os.path.abspath(os.path.join(directory, str(step))), abstract)
  leaves = [np.asarray(restored[str(i)]) if np.size(x) else np.asarray(x) for i, x in enumerate(leaves)]
  return jax.tree.unflatten(jax.tree.structure(template), leaves), step
