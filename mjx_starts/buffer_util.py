"""What the start buffers share: items stored as pytrees with extra leading axes, their trace-time shape
checks, and the check of a buffer's options against its allowed values. Pure JAX, no MJX."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

from mjx_starts import schema

PyTree = Any


def stack_like(example: PyTree, shape: tuple) -> PyTree:
  """Zeros with ``shape`` prepended to every leaf of ``example``."""
  return jax.tree.map(lambda x: jnp.zeros(shape + jnp.shape(x), jnp.asarray(x).dtype), example)


def check_like(where: str, name: str, given: PyTree, stored: PyTree, skip: int, lead: tuple) -> None:
  """Raise ``ValueError`` unless ``given`` has the structure of ``stored`` and each leaf the shape
  ``lead`` + the stored leaf's shape past its first ``skip`` (storage) axes. Runs at trace time."""
  given_paths, given_def = jax.tree_util.tree_flatten_with_path(given)
  stored_paths, stored_def = jax.tree_util.tree_flatten_with_path(stored)
  if given_def != stored_def:
    raise ValueError(
      f"{where}: {name} has the structure {given_def}; expected {stored_def} (that of the example item given to init)"
    )
  for (path, x), (_, ref) in zip(given_paths, stored_paths):
    expected = tuple(lead) + tuple(jnp.shape(ref)[skip:])
    if tuple(jnp.shape(x)) != expected:
      raise ValueError(
        f"{where}: {name}{jax.tree_util.keystr(path)} has shape {tuple(jnp.shape(x))}; expected {expected}"
      )


def leading(where: str, name: str, tree: PyTree) -> int:
  """The leading (batch) size of the first leaf of ``tree``; a ``ValueError`` if it has none."""
  leaves = jax.tree.leaves(tree)
  if not leaves or jnp.ndim(leaves[0]) < 1:
    raise ValueError(f"{where}: {name} needs a leading batch axis")
  return int(jnp.shape(leaves[0])[0])


def validate(kind: str, limits: dict, values: dict, why: dict) -> None:
  """Raise ``ValueError`` naming the option unless each of `values` lies in its `limits` (`schema.field` bounds)."""
  for name, value in values.items():
    allowed = schema.violation(value, **limits[name])
    if allowed is not None:
      allowed = f"one of {allowed}" if "choices" in limits[name] else allowed
      raise ValueError(f"{kind} buffer {name} must be {allowed}{why.get(name, '')}, got {value!r}")
