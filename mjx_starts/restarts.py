"""Reset-by-scatter: batched auto-resets from original starts or from a start-state buffer (paper 4.3).

After every step, the envs that are done are replaced, in one branch-free operation (`jnp.where` over
the state pytree), by an original start or a buffered start. Which one is decided per env slot:

- mode ``slots`` (default): the first ``ratio * num_envs`` slots always restart from the buffer, so
  the share of experienced steps that stem from buffered starts is exactly `ratio` (paper 4.3). That
  needs ``ratio * num_envs`` to be a whole number: `buffered_slots` checks it on the host (the config
  does so for every ratio of a sweep before anything is traced);
- mode ``episodes``: a Bernoulli(`ratio`) draw at each reset, so the share of *restarts* is `ratio`.

`ratio` is a traced value: a sweep can `vmap` over it. Until the buffer holds `min_fill` states and
`start_after` training steps have passed, buffer slots restart from original starts.

Horizons are truncations, never terminations: an original start runs for the env's time limit T, a
flat-buffer start for `horizon` steps, an episodic-buffer start from episodic step t for
h = T - t steps (paper 4.3.2). Every transition carries the true final observation of its episode
(`next_obs`, taken before the reset) so agents bootstrap from it on truncation.

**Start pools** (`mjx_starts.pools`). Starts are not made on the spot: the state keeps two pools of `pool_size` ready
starts, one of fresh `env.reset` draws and one of restored buffer samples. A done env takes the next
unused row of its pool; after each step `refresh` rows of each pool are redrawn, round-robin, so
every row is renewed at least every `pool_size / refresh` steps. An auto-reset thus costs a gather and
a `where`, and the resets and restores run on `refresh` rows per step instead of on all envs, which
keeps restarts below the cost of an env step. Original starts are fresh draws, never "the same first
state forever"; a pool row is reused before it is renewed only when more than `refresh` envs per step
take from one pool on average, and a buffered start may be up to `pool_size / refresh` steps stale
with respect to the buffer. Rows of the buffered pool drawn before the buffer was ready hold original
starts and are marked so (`pools.Pool.buffered`): buffer slots take only marked rows (reusing them while
few are, as sampling with replacement would), and only at the step the buffer becomes ready, before
any row is marked, do they restart as original starts (horizon T, t = 0, `from_buffer` False). So
every start flagged `from_buffer` is a restored buffered state with its own horizon and t.

**Episodic bookkeeping.** With the episodic buffer, each env records its episode's states and rewards,
and finished episodes go to `episodic.add_trajectories` with their origin (original start, or the
class, trajectory, step and version of the buffered state they branched from), where the admission
rule decides what is kept. The flat buffer is fed by the agent instead, since its priorities are the
agent's TD errors: transitions carry the snapshot (`snap`) and episodic step (`t`) of each visited state,
and, on the first step of an episode restored from the flat buffer, the buffer slot it came from
(`start_index`, with the buffer's `writes` when it was sampled, `start_sampled_at`), so the agent can
write that state's new TD error back as its priority (`buffers.flat(...).update_priorities`).

**What agents call.** `Config` is the run config's ``starts:`` section; `make` builds the `Restarter`
and its start-buffer namespace from it, `init_buffer` the empty start buffer, `feed` what the buffer
takes from a rollout (refreshed priorities, then visited states) and `buffer_metrics` its statistics.
"""

from __future__ import annotations

import dataclasses
import fractions
from typing import Any, Optional

import chex
import jax
import jax.numpy as jnp

from mjx_starts import buffers, pools, schema, snapshot, sum_tree
from mjx_starts.pools import Origin, Pool

BUFFERS = ("none", "flat", "episodic")
MODES = ("slots", "episodes")


def buffered_slots(ratio: float, num_envs: int, envs_key: str = "num_envs", mode_key: str = "mode") -> int:
  """The env slots that restart from the buffer in mode ``slots``: ``ratio * num_envs``, a whole number.

  A host-side check (plain Python numbers): a ratio that ``num_envs`` slots cannot realise exactly
  raises a ``ValueError`` naming the nearest exact ratios and env counts, since rounding would give
  another share of buffered experience than asked for (0.1 of 16 envs would be 2/16 = 12.5 %).
  """
  ratio, n = float(ratio), int(num_envs)
  k = round(ratio * n)
  if abs(ratio * n - k) <= 1e-6:
    return k
  lo, hi = int(ratio * n) / n, (int(ratio * n) + 1) / n
  frac = fractions.Fraction(ratio).limit_denominator(10_000)
  envs = ""
  if abs(float(frac) - ratio) <= 1e-9:
    q = frac.denominator
    counts = sorted({c for c in ((n // q) * q, (n // q + 1) * q) if c >= 1})
    envs = f"{envs_key} a multiple of {q} for {ratio:g} (nearest: {', '.join(map(str, counts))}), "
  raise ValueError(
    f"got {ratio:g} with {envs_key} = {n}, i.e. {ratio * n:g} env slots, but slots mode restarts whole "
    f"slots from the buffer (rounding would give {k}/{n} = {k / n:g}); allowed: a multiple of 1/{n} "
    f"(nearest: {lo:g}, {hi:g}), {envs}or {mode_key} 'episodes'"
  )


@dataclasses.dataclass(frozen=True)
class Config:
  """Start-state buffer and restart settings (paper 4.3): the ``starts:`` section of a run's config.

  Checked on construction (`mjx_starts.schema`), in library code as from YAML; errors name the key
  as ``starts.<field>``. The buffer options' allowed values are the buffer factories' own
  (`buffers.FLAT_ARGS`, `buffers.EPISODIC_ARGS`), so a value this section accepts is one the buffers
  accept.
  """

  buffer: str = schema.field("none", choices=BUFFERS)
  ratio: float = schema.field(0.0, low=0.0, high=1.0, doc="share of experienced steps from buffered starts")
  mode: str = schema.field("slots", choices=MODES)
  horizon: Optional[int] = schema.field(None, low=1, doc="flat buffer: steps from a buffered start (null: T)")
  start_after: int = schema.field(0, low=0, doc="training steps before buffered starts are used")
  min_fill: int = schema.field(1, low=1, doc="states (flat) or trajectories (episodic) stored before buffered starts")
  # flat buffer
  capacity: int = schema.field(20_000, **buffers.FLAT_ARGS["capacity"])
  prioritized: bool = schema.field(False)
  alpha: float = schema.field(0.4, **buffers.FLAT_ARGS["alpha"])
  eps: float = schema.field(1e-6, **buffers.FLAT_ARGS["eps"])
  store_every: int = schema.field(1, low=1, doc="keep every k-th step of a rollout's visited states")
  refresh_priorities: bool = schema.field(
    True,
    doc="prioritized flat buffer: write the TD error of an episode's first step back as its start "
    "state's priority (false: a state keeps the priority it was stored with)",
  )
  # episodic buffer
  num_main: int = schema.field(100, **buffers.EPISODIC_ARGS["num_main"])
  num_sub: int = schema.field(10, **buffers.EPISODIC_ARGS["num_sub"])
  episodic_eps: float = schema.field(1e-8, **buffers.EPISODIC_ARGS["eps"])
  admission: str = schema.field(
    "beats_lowest",
    doc="replace the lowest-return trajectory when full: on a strictly greater return, also on ties, or never",
    **buffers.EPISODIC_ARGS["admission"],
  )
  # start pools
  pool_size: Optional[int] = schema.field(None, low=1, doc="ready starts per pool (null: num_envs)")
  refresh: Optional[int] = schema.field(None, low=1, doc="pool rows redrawn per step (null: ceil(pool_size / 8))")

  def __post_init__(self):
    schema.check(self, "starts")


@chex.dataclass(frozen=True)
class State:
  """Batched env states [num_envs, ...] with their episode bookkeeping and the start pools."""

  env: Any
  t: jax.Array  # [N] episodic step of the current state, counted from the original start
  steps: jax.Array  # [N] steps since this episode's start
  horizon: jax.Array  # [N] steps this episode may run before it is truncated
  from_buffer: jax.Array  # [N] bool: this episode started from a restored buffered state
  origin: Origin  # [N]
  ep_return: jax.Array  # [N] undiscounted return so far
  traj: Any  # episodic buffer only: {'states': Snapshot [N, T], 'rewards': [N, T]}, else None
  originals: Pool
  buffered: Pool
  key: jax.Array


@chex.dataclass(frozen=True)
class Starts:
  """The starts of one step's restarts [N]: for every env, the state it restarts from if it is done.

  `env` holds, row by row, a buffered start where `from_buffer`, else an original start; `t` and
  `horizon` are that start's episodic step and the steps it may run. Rows of envs that are not done
  are filler: merge with `jnp.where(done, ...)`.
  """

  env: Any
  t: jax.Array
  horizon: jax.Array
  from_buffer: jax.Array


class Restarter:
  """Binds an env, a `Config`, a buffer namespace (from `mjx_starts.buffers`) and `num_envs`.

  Pure functions over `State`: `init(key, buffer_state)` and
  `step(state, action, buffer_state, ratio, train_steps) -> (state, transition, buffer_state)`.
  `step` is built from three pieces that a trainer with its own step (Brax's wrappers:
  `mjx_starts.brax_starts`) calls the same way: `record` (episode returns and the episodic buffer's
  trajectories), `restart` (which start each done env takes, and the pools' refresh) and `merge`.
  `episode_length` is the time limit T (default: `env.episode_length`).
  """

  def __init__(self, env, cfg: Config, num_envs: int, buffer=None, episode_length: Optional[int] = None):
    if cfg.buffer != "none" and buffer is None:
      raise ValueError(f"restarts.buffer is {cfg.buffer!r} but no buffer namespace was given")
    if not isinstance(num_envs, int) or num_envs < 1:
      raise ValueError(f"num_envs: got {num_envs!r}; allowed: a positive integer")
    self.env, self.cfg, self.num_envs, self.buffer = env, cfg, num_envs, buffer
    self.T = int(env.episode_length if episode_length is None else episode_length)
    self.pool_size = cfg.pool_size or num_envs
    self.refresh = min(self.pool_size, cfg.refresh or -(-self.pool_size // 8))
    self.horizon = cfg.horizon or self.T

  # ----------------------------------------------------------------------------------------------
  def example_item(self, key=None, env_state=None):
    """One unbatched buffer item of this env: {'snap': Snapshot, 't': int32} (flat) or a Snapshot.

    Taken from `env_state` (one unbatched env state) when given, else from a reset. The reset is
    jitted: called eagerly from a user's script, an MJX reset runs op by op, ~700 small compiles
    (inside a traced function the jit is inlined)."""
    if env_state is None:
      env_state = jax.jit(self.env.reset)(jax.random.PRNGKey(0) if key is None else key)
    snap = snapshot.take(self.env, env_state)
    if self.cfg.buffer == "flat":
      return {"snap": snap, "t": jnp.zeros((), jnp.int32)}
    return snap

  def _reset(self, key, n):
    return jax.vmap(self.env.reset)(jax.random.split(key, n))

  def init(self, key, buffer_state=None) -> State:
    k_env, k_pool, k_next = jax.random.split(key, 3)
    return self.init_from(self._reset(k_env, self.num_envs), k_pool, k_next)

  def init_from(self, env_state, pool_key, key) -> State:
    """The state of envs that start at `env_state` [N] (original starts); the pools drawn with `pool_key`.

    `env_state` may be None: a trainer that keeps the env states itself (`mjx_starts.brax_starts`)
    keeps only the bookkeeping here; `n` is then `num_envs`."""
    n, p = self.num_envs, self.pool_size
    pool_env = self._reset(pool_key, p)
    pool = pools.originals(pool_env, self.T)
    traj = None
    if self.cfg.buffer == "episodic":
      snap = snapshot.take(self.env, pool_env if env_state is None else env_state)
      traj = {
        "states": jax.tree.map(lambda x: jnp.zeros((n, self.T) + x.shape[1:], x.dtype), snap),
        "rewards": jnp.zeros((n, self.T), jnp.float32),
      }
    return State(
      env=env_state,
      t=jnp.zeros(n, jnp.int32),
      steps=jnp.zeros(n, jnp.int32),
      horizon=jnp.full(n, self.T, jnp.int32),
      from_buffer=jnp.zeros(n, bool),
      origin=Origin.original(n),
      ep_return=jnp.zeros(n, jnp.float32),
      traj=traj,
      originals=pool,
      buffered=pool,
      key=key,
    )

  # ----------------------------------------------------------------------------------------------
  def buffer_ready(self, buffer_state, train_steps):
    """Whether buffered starts may be used: enough stored and `start_after` steps passed."""
    if self.cfg.buffer == "none":
      return jnp.zeros((), bool)
    return (self.buffer.size(buffer_state) >= self.cfg.min_fill) & (train_steps >= self.cfg.start_after)

  def buffer_slots(self, key, ratio):
    """[N] bool: which done envs would restart from the buffer (mode `slots` or `episodes`)."""
    if self.cfg.mode == "slots" and isinstance(ratio, (int, float)):
      buffered_slots(ratio, self.num_envs)  # a concrete ratio is checked here; a traced one by the caller
    ratio = jnp.asarray(ratio, jnp.float32)
    if self.cfg.mode == "slots":
      return jnp.arange(self.num_envs) < jnp.round(ratio * self.num_envs)
    return jax.random.uniform(key, (self.num_envs,)) < ratio

  def _sample_buffered(self, key, buffer_state, template):
    """`refresh` starts restored from buffer samples into `template` (fresh original starts)."""
    k = self.refresh
    if self.cfg.buffer == "flat":
      items, idx, _ = self.buffer.sample(buffer_state, key, k)
      snap, t = items["snap"], items["t"]
      horizon = jnp.full(k, self.horizon, jnp.int32)
      origin = Origin.original(k).replace(
        index=idx.astype(jnp.int32), sampled_at=jnp.broadcast_to(buffer_state.writes, (k,))
      )
    else:
      snap, t, info = self.buffer.sample(buffer_state, key, k)
      t = t.astype(jnp.int32)
      horizon = info["h"].astype(jnp.int32)
      origin = Origin.original(k).replace(
        class_id=info["class_id"].astype(jnp.int32),
        traj_id=info["traj_id"].astype(jnp.int32),
        t0=t,
        version=info["version"].astype(jnp.int32),
      )
    return snapshot.restore(self.env, template, snap, batch_dims=1), t, horizon, origin

  def _refill(self, key, state: State, buffer_state, train_steps):
    """Redraw the next `refresh` rows of both pools."""
    k_orig, k_buf = jax.random.split(key)
    k = self.refresh
    fresh = self._reset(k_orig, k)
    zeros, full_T = jnp.zeros(k, jnp.int32), jnp.full(k, self.T, jnp.int32)
    originals = pools.redraw(state.originals, fresh, zeros, full_T, Origin.original(k))
    if self.cfg.buffer == "none":
      return originals, state.buffered
    restored, t, horizon, origin = self._sample_buffered(k_buf, buffer_state, fresh)
    # A buffer that is not ready yields meaningless samples: those rows stay original starts, marked so.
    ready = self.buffer_ready(buffer_state, train_steps)
    new = jax.tree.map(
      lambda r, f: jnp.where(_bcast(ready, r), r, f),
      (restored, t, horizon, origin),
      (fresh, zeros, full_T, Origin.original(k)),
    )
    return originals, pools.redraw(state.buffered, *new, jnp.broadcast_to(ready, (k,)))

  # ----------------------------------------------------------------------------------------------
  def step(self, state: State, action, buffer_state=None, ratio=0.0, train_steps=0):
    """One env step with auto-reset. Returns (state, transition, buffer_state).

    transition: obs, action, reward, next_obs (true final observation), terminated, truncated,
    done (float32 [N]), from_buffer (bool [N]: the episode began at a restored buffered state),
    episode_return / episode_length (valid where done), metrics (the env's, at the step), t [N] and,
    with the flat buffer, snap (Snapshot [N]) of the state acted in, start_index (int32 [N]: on an
    episode's first step, the flat-buffer slot its state was restored from; -1 elsewhere) and
    start_sampled_at (int32 [N]: the buffer's `writes` when that slot was sampled).
    """
    pre = state.env
    nxt = jax.vmap(self.env.step)(pre, action)
    terminated = nxt.done > 0
    truncated = (state.steps + 1 >= state.horizon) & ~terminated
    done = terminated | truncated

    transition = {
      "obs": pre.obs,
      "action": action,
      "reward": nxt.reward,
      "next_obs": nxt.obs,
      "terminated": terminated.astype(jnp.float32),
      "truncated": truncated.astype(jnp.float32),
      "done": done.astype(jnp.float32),
      "from_buffer": state.from_buffer,
      "episode_return": state.ep_return + nxt.reward,
      "episode_length": state.steps + 1,
      "metrics": nxt.metrics,
      "t": state.t,
    }
    if self.cfg.buffer == "flat":
      transition["snap"] = snapshot.take(self.env, pre)
      first = (state.steps == 0) & state.from_buffer
      transition["start_index"] = jnp.where(first, state.origin.index, -1)
      transition["start_sampled_at"] = state.origin.sampled_at
    state, buffer_state = self.record(state, pre, nxt.reward, done, buffer_state)
    state, starts = self.restart(state, done, buffer_state, ratio, train_steps)
    return state.replace(env=merge(done, starts.env, nxt)), transition, buffer_state

  def record(self, state: State, pre, reward, done, buffer_state):
    """Account one step of the envs [N] in `state`, taken from `pre` (the env states acted in) with
    `reward` [N] and `done` [N] bool. Returns (state, buffer_state): the episode returns and steps so
    far (`ep_return`, `steps`: zeroed by `restart` where done) and, with the episodic buffer, the
    trajectories recorded and every finished one offered to the buffer (its admission rule decides)."""
    steps = state.steps + 1
    state = state.replace(steps=steps, ep_return=state.ep_return + reward)
    if self.cfg.buffer != "episodic":
      return state, buffer_state
    traj = state.traj
    idx = jnp.arange(self.num_envs)
    pos = jnp.minimum(state.steps - 1, self.T - 1)
    traj = {
      "states": jax.tree.map(lambda a, v: a.at[idx, pos].set(v), traj["states"], snapshot.take(self.env, pre)),
      "rewards": traj["rewards"].at[idx, pos].set(reward),
    }
    o = state.origin
    buffer_state = self.buffer.add_trajectories(
      buffer_state,
      {
        "states": traj["states"],
        "rewards": traj["rewards"],
        "length": steps,
        "valid": done,
        "class_id": o.class_id,
        "traj_id": o.traj_id,
        "t0": o.t0,
        "version": o.version,
      },
    )
    return state.replace(traj=traj), buffer_state

  def restart(self, state: State, done, buffer_state, ratio, train_steps):
    """Which start each done env takes (`done` [N] bool), after `record`. Returns (state, starts).

    Buffer slots (`buffer_slots`) take marked rows of the buffered pool once the buffer is ready; with
    none marked yet (the step the buffer becomes ready), and in every other slot, an original start.
    The returned state has the done envs' episode bookkeeping (t, steps, horizon, from_buffer, origin,
    return) set to their starts' and both pools refreshed; `state.env` is left as it was: put
    `starts.env` in place with `merge` (or, in a wrapper that keeps more than the env's own state, by
    the same `jnp.where(done, ...)` over the fields it restarts).
    """
    k_slots, k_refill, k_next = jax.random.split(state.key, 3)
    ready = self.buffer_ready(buffer_state, train_steps)
    want_buf = done & self.buffer_slots(k_slots, ratio) & ready
    (b_env, b_t, b_h, b_origin, b_real), buffered = pools.take(state.buffered, want_buf, buffered_only=True)
    take_buf = want_buf & b_real
    take_orig = done & ~take_buf
    (o_env, o_t, o_h, o_origin, _), originals = pools.take(state.originals, take_orig)
    starts = Starts(
      env=merge(take_buf, b_env, o_env),
      t=jnp.where(take_buf, b_t, o_t),
      horizon=jnp.where(take_buf, b_h, o_h),
      from_buffer=take_buf,
    )

    new = state.replace(
      t=jnp.where(done, starts.t, state.t + 1),
      steps=jnp.where(done, 0, state.steps),
      horizon=jnp.where(done, starts.horizon, state.horizon),
      from_buffer=jnp.where(done, take_buf, state.from_buffer),
      origin=merge(take_orig, o_origin, merge(take_buf, b_origin, state.origin)),
      ep_return=jnp.where(done, 0.0, state.ep_return),
      originals=originals,
      buffered=buffered,
      key=k_next,
    )
    originals, buffered = self._refill(k_refill, new, buffer_state, train_steps)
    return new.replace(originals=originals, buffered=buffered), starts


def merge(mask, new, cur):
  """`new` where `mask` [N] (or a scalar) is true, else `cur`: pytrees of the same structure [N, ...]."""
  return jax.tree.map(lambda n, c: jnp.where(_bcast(mask, c), n, c), new, cur)


# ------------------------------------------------------------------------------------------------
# What agents call: the restarter and its start buffer from the `starts:` section, and the buffer's feed.


def make(cfg: Config, env, num_envs: int, episode_length: Optional[int] = None):
  """(restarter, buffer): the `Restarter` of `env` with `num_envs` envs and the start-buffer namespace
  `cfg.buffer` names (`buffers.flat` / `buffers.episodic`; None without a start buffer). The time limit
  T is `episode_length`, default `env.episode_length`."""
  T = int(env.episode_length if episode_length is None else episode_length)
  buffer = None
  if cfg.buffer == "flat":
    buffer = buffers.flat(cfg.capacity, prioritized=cfg.prioritized, alpha=cfg.alpha, eps=cfg.eps)
  elif cfg.buffer == "episodic":
    buffer = buffers.episodic(cfg.num_main, cfg.num_sub, T, eps=cfg.episodic_eps, admission=cfg.admission)
  return Restarter(env, cfg, num_envs, buffer, episode_length=T), buffer


def init_buffer(restarter, buffer):
  """An empty start-buffer state for `restarter`'s items (an empty placeholder without a buffer)."""
  if buffer is None:
    return jnp.zeros(())
  return buffer.init(restarter.example_item())


def feed_flat(cfg: Config, buffer, buf_state, transitions, td_errors):
  """Add the visited states of a rollout [L, N] to the flat buffer with their TD errors as priorities.

  Every `store_every`-th step is kept, so the buffer spans a longer window of training (paper 4.3.1
  stores the most recently visited states, with no selection).
  """
  if cfg.buffer != "flat":
    return buf_state

  def keep(x):
    x = x[:: cfg.store_every]
    return x.reshape((x.shape[0] * x.shape[1],) + x.shape[2:])  # explicit: leaves may have empty axes

  items = {"snap": jax.tree.map(keep, transitions["snap"]), "t": keep(transitions["t"])}
  return buffer.add(buf_state, items, keep(td_errors) if cfg.prioritized else None)


def refresh_priorities(cfg: Config, buffer, buf_state, transitions, td_errors):
  """Write back the TD errors of episodes' first steps from flat-buffer states as those states' priorities.

  PER's proportional scheme (Schaul et al. 2016; paper 4.3.1) recomputes a sampled item's priority
  when its TD error is next computed; for a start state that is the first transition of the episode
  it started, `td_errors` [L, N] of the rollout `transitions` [L, N]. Slots overwritten since they were
  sampled are left alone (`sampled_at`). A no-op unless the flat buffer is prioritized and
  `refresh_priorities` is on. Returns (buffer state, metrics): `priority_refreshes`, the number of
  priorities written back, when it applies.
  """
  if cfg.buffer != "flat" or not cfg.prioritized or not cfg.refresh_priorities:
    return buf_state, {}
  idx, at = transitions["start_index"].reshape(-1), transitions["start_sampled_at"].reshape(-1)
  new = buffer.update_priorities(buf_state, idx, td_errors.reshape(-1), sampled_at=at)
  written = jnp.sum((idx >= 0) & buffer.current(buf_state, idx, at)).astype(jnp.float32)
  return new, {"priority_refreshes": written}


def feed(cfg: Config, buffer, buf_state, transitions, td_errors):
  """What a start buffer takes from a rollout [L, N] and its TD errors [L, N]: first the refreshed
  priorities of the buffered starts (`refresh_priorities`), then the visited states (`feed_flat`).
  Returns (buffer state, metrics of `refresh_priorities`)."""
  buf_state, metrics = refresh_priorities(cfg, buffer, buf_state, transitions, td_errors)
  return feed_flat(cfg, buffer, buf_state, transitions, td_errors), metrics


def buffer_metrics(cfg: Config, buffer, buf_state) -> dict:
  """Fill and, for prioritized flat buffers, priority statistics."""
  if buffer is None:
    return {}
  out = {"buffer_fill": buffer.size(buf_state).astype(jnp.float32)}
  if cfg.buffer == "flat" and cfg.prioritized:
    size = jnp.maximum(buffer.size(buf_state), 1)
    out["priority_mean"] = sum_tree.total(buf_state.tree) / size
    out["priority_max"] = buf_state.max_priority
  return out


def _bcast(mask, x):
  """`mask` [N] (or a scalar) broadcast against `x` [N, ...]."""
  mask = jnp.asarray(mask)
  return mask.reshape(mask.shape + (1,) * (jnp.ndim(x) - mask.ndim))
