"""A start rule beyond the paper's, as a user would add one: uniform over the `WINDOW` most recently stored
states. One file; registered with one line (``rules.RULES["recent"] = RecentStarts``, in test_rules)."""

import jax
import jax.numpy as jnp

from mjx_starts.rules.flat import FlatStarts

WINDOW = 4


class RecentStarts(FlatStarts):
  """The flat rule (FIFO of visited states, fed by the agent or at every step under Brax), sampling
  uniformly among the last `WINDOW` states written instead of the whole buffer."""

  def sample(self, buf, key, k: int):
    recent = jnp.maximum(jnp.minimum(buf.count, WINDOW), 1)
    back = jax.random.randint(key, (k,), 0, recent, jnp.int32)
    idx = (buf.pos - 1 - back) % self.cfg.capacity
    return self.starts(buf, jax.tree.map(lambda x: x[idx], buf.items), idx)


def window(buf) -> set:
  """The slots of the last `WINDOW` writes of the flat buffer state `buf` (unbatched)."""
  capacity = jax.tree.leaves(buf.items)[0].shape[0]
  return {(int(buf.pos) - 1 - j) % capacity for j in range(min(WINDOW, int(buf.count)))}
