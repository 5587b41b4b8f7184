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

import jax
import jax.numpy as jnp

from mjx_starts import flat_buffer, snapshot
from mjx_starts.rules.flat import FlatStarts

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


class NoveltyStarts(FlatStarts):
  has_buffer = True

  @classmethod
  def make_buffer(cls, cfg, T: int):
    return flat_buffer.make_flat(cfg.capacity, False, cfg.alpha, cfg.eps, cfg.priority)  # uniform storage

  @classmethod
  def refusal(cls, cfg):
    return None

  def position(self, data):
    """[..., D] the coordinates cells are made of, from pipeline data (or a snapshot's data dict)."""
    if hasattr(self.env, "cell_position"):
      return self.env.cell_position(data)
    qpos = data["qpos"] if isinstance(data, dict) else data.qpos
    return qpos[..., : self.cfg.novelty_dims]

  def cells(self, data):
    return cell_ids(self.position(data), self.cfg.novelty_cell, self.cfg.novelty_buckets)

  def init_buffer(self, example_item):
    return {
      "flat": self.buffer.init(example_item),
      "cell": jnp.zeros(self.cfg.capacity, jnp.int32),
      "visits": jnp.zeros(self.cfg.novelty_buckets, jnp.float32),
    }

  def size(self, buf):
    return self.buffer.size(buf["flat"])

  def _add(self, buf, items):
    flat = buf["flat"]
    b = jax.tree.leaves(items)[0].shape[0]
    skip = max(b - self.cfg.capacity, 0)
    slots = (flat.pos + skip + jnp.arange(b - skip, dtype=jnp.int32)) % self.cfg.capacity
    cells = self.cells(items["snap"].data)[skip:]
    return {**buf, "flat": self.buffer.add(flat, items), "cell": buf["cell"].at[slots].set(cells)}

  def add_visited(self, buf, transitions, td_errors):
    every = self.cfg.store_every

    def keep(x):
      x = x[::every]
      return x.reshape((x.shape[0] * x.shape[1],) + x.shape[2:])

    return self._add(buf, {"snap": jax.tree.map(keep, transitions["snap"]), "t": keep(transitions["t"])})

  def feed(self, buf, transitions, td_errors):
    return self.add_visited(buf, transitions, td_errors), {}

  def feed_step(self, buf, pre, t, count):
    items = {"snap": snapshot.take(self.env, pre), "t": t}
    due = (count // t.shape[0]) % self.cfg.store_every == 0
    return jax.lax.cond(due, lambda b: self._add(b, items), lambda b: b, buf)

  def record(self, state, pre, reward, done, buf):
    return state, {**buf, "visits": buf["visits"].at[self.cells(pre.pipeline_state)].add(1.0)}

  def probabilities(self, buf):
    return novelty_probabilities(buf["visits"], buf["cell"], self.size(buf))

  def sample(self, buf, key, k: int):
    flat = buf["flat"]
    idx = jax.random.choice(key, self.cfg.capacity, (k,), p=self.probabilities(buf)).astype(jnp.int32)
    return self.starts(flat, jax.tree.map(lambda x: x[idx], flat.items), idx)

  def metrics(self, buf) -> dict:
    return {
      "buffer_fill": self.size(buf).astype(jnp.float32),
      "novelty_cells_visited": (buf["visits"] > 0).sum().astype(jnp.float32),
    }
