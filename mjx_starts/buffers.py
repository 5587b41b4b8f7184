"""Starting-state buffers (paper 4.3): a flat FIFO buffer and an episodic, return-selected buffer.

Each is a factory returning a NamedTuple of pure functions over an explicit state pytree
(optax / flashbax style). Sizes and options are static (validated once by the factory and bound to
the functions); the state holds only arrays. The functions are also module-level, taking the state and
their options explicitly, each buffer in its own module: the flat buffer's in `mjx_starts.flat_buffer`
(``flat_init``, ``flat_add``, ...), the episodic buffer's in `mjx_starts.episodic_buffer`
(``episodic_init``, ``episodic_add_trajectories``, ``episodic_sample``, ...); this module gathers their
public names. Items are arbitrary pytrees (e.g. simulator snapshots), stored with extra leading axes.
Every function is fixed-shape and safe under ``jax.jit`` and ``jax.vmap`` (vmap the state and the key to
run one buffer per seed).
"""

from mjx_starts.episodic_buffer import (
  ADMISSIONS,
  EPISODIC_ARGS,
  TRAJECTORY_FIELDS,
  EpisodicBuffer,
  EpisodicState,
  episodic,
  episodic_add_trajectories,
  episodic_can_sample,
  episodic_init,
  episodic_probabilities,
  episodic_sample,
  episodic_size,
  validate_episodic_args,
)
from mjx_starts.flat_buffer import FLAT_ARGS, FlatBuffer, FlatState, flat, make_flat, validate_flat_args

__all__ = [
  "FlatState",
  "FlatBuffer",
  "flat",
  "make_flat",
  "FLAT_ARGS",
  "validate_flat_args",
  "EpisodicState",
  "EpisodicBuffer",
  "episodic",
  "ADMISSIONS",
  "EPISODIC_ARGS",
  "TRAJECTORY_FIELDS",
  "validate_episodic_args",
  "episodic_init",
  "episodic_add_trajectories",
  "episodic_sample",
  "episodic_probabilities",
  "episodic_size",
  "episodic_can_sample",
]
