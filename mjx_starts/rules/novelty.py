"""The novelty start rule (beyond the paper; after Go-Explore's cell selection, Ecoffet et al. 2021): a FIFO
of visited states, each start drawn with weight 1 / sqrt(visits + 1) of its cell, so that the least visited
regions are restarted from most. It needs no success and no TD error: the rule for goals nothing has
touched yet, and it runs under Brax's trainers (`brax_starts.wrap_env_fn`) as under ours.

A cell is a box of side `novelty_cell` over the first `novelty_dims` coordinates of the simulator's
``qpos`` (PointMass, the PointMazes: the ball's position; FetchReach: the gripper's offset), unless the env
defines ``cell_position(pipeline_state) -> [D]`` itself. Cells are hashed into `novelty_buckets` counters
(collisions merge counts; the default 4,096 covers the 400 cells of PointMass's plane). Every env step adds
one visit to the cell of each state acted in; a stored state keeps the cell it was stored in.
"""

from __future__ import annotations

import jax.numpy as jnp

from mjx_starts.rules.scored import ScoredStarts

_PRIMES = jnp.array([73856093, 19349663, 83492791, 49979687, 86028157, 15485863], jnp.uint32)


def cell_ids(position, cell: float, buckets: int):
  """int32 [...]: the counter of each position [..., D] (D <= 6): its box of side `cell`, hashed."""
  box = jnp.floor(position / cell).astype(jnp.int32).astype(jnp.uint32)
  h = jnp.zeros(box.shape[:-1], jnp.uint32)
  for i in range(position.shape[-1]):
    h = h ^ (box[..., i] * _PRIMES[i])
  return (h % jnp.uint32(buckets)).astype(jnp.int32)


def novelty_probabilities(visits, cells, size):
  """[C] float32: draw probabilities of the `size` filled slots [C] whose cells `cells` [C] have `visits`."""
  stored = jnp.arange(cells.shape[0]) < size
  w = jnp.where(stored, 1.0 / jnp.sqrt(visits[cells] + 1.0), 0.0)
  return w / jnp.maximum(w.sum(), 1e-30)


class NoveltyStarts(ScoredStarts):
  def position(self, data):
    """[..., D] the coordinates cells are made of, from pipeline data (or a snapshot's data dict)."""
    if hasattr(self.env, "cell_position"):
      return self.env.cell_position(data)
    qpos = data["qpos"] if isinstance(data, dict) else data.qpos
    return qpos[..., : self.cfg.novelty_dims]

  def cells(self, data):
    return cell_ids(self.position(data), self.cfg.novelty_cell, self.cfg.novelty_buckets)

  def init_side(self):
    return {
      "cell": jnp.zeros(self.cfg.capacity, jnp.int32),
      "visits": jnp.zeros(self.cfg.novelty_buckets, jnp.float32),
    }

  def written(self, buf, slots, items, skip):
    """A stored state keeps the cell it was stored in."""
    return {"cell": buf["cell"].at[slots].set(self.cells(items["snap"].data)[skip:])}

  def record(self, state, pre, reward, done, buf):
    return state, {**buf, "visits": buf["visits"].at[self.cells(pre.pipeline_state)].add(1.0)}

  def probabilities(self, buf):
    return novelty_probabilities(buf["visits"], buf["cell"], self.size(buf))

  def metrics(self, buf) -> dict:
    return {
      "buffer_fill": self.size(buf).astype(jnp.float32),
      "novelty_cells_visited": (buf["visits"] > 0).sum().astype(jnp.float32),
    }
