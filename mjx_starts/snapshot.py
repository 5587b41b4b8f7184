"""Exact simulator snapshots: the one place that knows which fields make a state (docs/design.md).

A start buffer stores emulator states, never bare observations (paper 4.3.1). A `Snapshot` holds the
named `mjx.Data` fields that make a restore exact, plus the env's own episode state (`info`, which
carries e.g. a goal) and the observation and metrics the env emitted at that state. Storing the
observation is a cache, not a substitute for the physics: it spares the restore a call into an env's
private observation code, so any Brax ``Env`` works unchanged.

Restore = write the fields into a template state, then run the forward dynamics (`mjx.forward`), so
every derived quantity (kinematics, contacts, Brax's ``x``/``xd``) is recomputed from the stored ones.
The stored fields are named, never MuJoCo's ``mjtState`` bits (they shifted between versions).

All functions are shape-polymorphic: they work on a single state or, unchanged, on a batch.
"""

from __future__ import annotations

from typing import Any, Mapping

import chex
import jax
from mujoco import mjx

# The mjx.Data fields a restore writes. `qacc_warmstart` matters: without it the constraint solver
# starts from another guess and contact-rich models diverge within tens of steps (humanoid: qpos off
# by up to 18 within 50 steps; bit-exact with it).
DATA_FIELDS = ("qpos", "qvel", "act", "time", "qacc_warmstart", "ctrl", "mocap_pos", "mocap_quat")
# Brax's MJX pipeline state also carries link transforms and velocities. After a step they lag qpos by
# one integration (they come from the forward pass inside the step), and Brax rewards read them from
# the previous state (halfcheetah's forward velocity), so they are stored rather than recomputed.
BRAX_FIELDS = ("x", "xd")


@chex.dataclass(frozen=True)
class Snapshot:
  """A restorable simulator state. Shapes as in the env's state, optionally with batch axes."""

  data: Mapping[str, jax.Array]
  obs: Any
  info: Mapping[str, Any]
  metrics: Mapping[str, Any]


def fields(env, data) -> tuple[str, ...]:
  """The data fields of `env`'s snapshots: `env.snapshot_fields` if the env names them, else the default.

  An env whose reward or observation reads a derived field of the *previous* state (which lags qpos by
  one integration after a step) must name that field, or keep what it needs in `info`.
  """
  default = DATA_FIELDS + (BRAX_FIELDS if _is_brax_pipeline_state(data) else ())
  return tuple(getattr(env, "snapshot_fields", default))


def take(env, state) -> Snapshot:
  """Snapshot of a (batched or single) Brax-style env state."""
  data = state.pipeline_state
  return Snapshot(
    data={f: getattr(data, f) for f in fields(env, data)},
    obs=state.obs,
    info=dict(state.info),
    metrics=dict(state.metrics),
  )


def _is_brax_pipeline_state(data) -> bool:
  return hasattr(data, "x") and hasattr(data, "q")


def _forward_one(env, data):
  """Recompute derived quantities of one (unbatched) pipeline state from its stored fields."""
  if _is_brax_pipeline_state(data):
    # Brax's MJX pipeline state carries extras (q, qd, x, xd, a reformatted contact) that only its
    # own init builds; run it, then write back the fields it does not take.
    # Mocap targets are written after the forward pass, so Brax models must not move mocap bodies.
    rebuilt = env.pipeline_init(data.qpos, data.qvel, data.act, data.ctrl)
    return rebuilt.replace(**{f: getattr(data, f) for f in fields(env, data)})
  return mjx.forward(env.sys, data)


def restore(env, template, snap: Snapshot, batch_dims: int = 0):
  """Write `snap` into `template` (an env state of the same batch shape) and run the forward dynamics.

  `batch_dims` is the number of leading batch axes of `template` and `snap` (0 or 1, or more).
  Reward and done of the restored state are zero: it is a start, not a transition.
  """

  def one(tmpl, s):
    data = tmpl.pipeline_state.replace(**s.data)
    data = _forward_one(env, data)
    zero = tmpl.reward * 0
    return tmpl.replace(
      pipeline_state=data, obs=s.obs, info=dict(s.info), metrics=dict(s.metrics), reward=zero, done=zero
    )

  fn = one
  for _ in range(batch_dims):
    fn = jax.vmap(fn)
  return fn(template, snap)
