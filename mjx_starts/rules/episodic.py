"""The episodic start rule (paper 4.3.2): whole trajectories kept by their returns, starts drawn by Eq. 1.

Each env records its episode's states and rewards (`State.traj`), and every finished episode is offered
to `buffers.episodic`'s `add_trajectories` with its origin (an original start, or the class, trajectory,
step and version of the buffered state it branched from), where the admission rule decides what is kept.
A start from episodic step t runs for h = T - t steps. The agent feeds nothing: the buffer sees returns.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from mjx_starts import buffers, snapshot
from mjx_starts.pools import Origin
from mjx_starts.rules.base import Rule


class EpisodicStarts(Rule):
  """Starts from whole trajectories kept by their returns (`buffers.episodic`); fed by `record`, not by
  the agent."""

  has_buffer = True

  @classmethod
  def make_buffer(cls, cfg, T: int):
    return buffers.episodic(cfg.num_main, cfg.num_sub, T, eps=cfg.episodic_eps, admission=cfg.admission)

  def sample(self, buf, key, k: int):
    snap, t, info = self.buffer.sample(buf, key, k)
    t = t.astype(jnp.int32)
    origin = Origin.original(k).replace(
      class_id=info["class_id"].astype(jnp.int32),
      traj_id=info["traj_id"].astype(jnp.int32),
      t0=t,
      version=info["version"].astype(jnp.int32),
    )
    return snap, t, info["h"].astype(jnp.int32), origin

  def init_record(self, env_state, n: int):
    snap = snapshot.take(self.env, env_state)
    return {
      "states": jax.tree.map(lambda x: jnp.zeros((n, self.T) + x.shape[1:], x.dtype), snap),
      "rewards": jnp.zeros((n, self.T), jnp.float32),
    }

  def record(self, state, pre, reward, done, buf):
    """Write the step into each env's trajectory and offer every finished one to the buffer."""
    traj, n = state.traj, state.steps.shape[0]
    idx = jnp.arange(n)
    pos = jnp.minimum(state.steps - 1, self.T - 1)
    traj = {
      "states": jax.tree.map(lambda a, v: a.at[idx, pos].set(v), traj["states"], snapshot.take(self.env, pre)),
      "rewards": traj["rewards"].at[idx, pos].set(reward),
    }
    o = state.origin
    buf = self.buffer.add_trajectories(
      buf,
      {
        "states": traj["states"],
        "rewards": traj["rewards"],
        "length": state.steps,
        "valid": done,
        "class_id": o.class_id,
        "traj_id": o.traj_id,
        "t0": o.t0,
        "version": o.version,
      },
    )
    return state.replace(traj=traj), buf
