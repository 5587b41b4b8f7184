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

**Start rules** (`mjx_starts.rules`, one file each). What a start-buffer kind stores, how it picks the
starts of the buffered pool, what it records at each step and what it is fed is its rule's; the
restarter holds the rule (`Restarter.rule`, from the registry by ``starts.buffer``) and its buffer. The
episodic rule records each env's episode and offers finished ones to its buffer; the flat rule is fed by
the agent, since its priorities are the agent's TD errors: transitions carry the snapshot (`snap`) and
episodic step (`t`) of each visited state and, on the first step of an episode restored from the flat
buffer, the slot it came from (`start_index`, `start_sampled_at`), so that state's new TD error is written
back as its priority.

**What agents call.** `Config` is the run config's ``starts:`` section; `make` builds the `Restarter`
(its rule and buffer) from it; its methods `init_buffer` (the empty start buffer), `feed` (what the rule
takes from a rollout and its TD errors) and `buffer_metrics` (its statistics).
"""

from __future__ import annotations

import dataclasses
import fractions
from typing import Any, Optional

import chex
import jax
import jax.numpy as jnp

from mjx_starts import buffers, pools, rules, schema, snapshot
from mjx_starts.pools import Origin, Pool
from mjx_starts.rules import success_gate

BUFFERS = rules.RULES  # the start rules by their config name: a live mapping, so a registered rule is allowed
MODES = ("slots", "episodes")
GATES = ("none", "success")
RESCORES = ("rollout", "step")  # the learnability rule's ranking: per rollout or per step (rules/learnability.py)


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
  priority: str = schema.field(
    "td", doc="prioritized flat buffer: the priority formula", **buffers.FLAT_ARGS["priority"]
  )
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
  # learnability rule (rules/learnability.py)
  learn_min_tries: int = schema.field(
    4, low=1, doc="learnability: tries before an always- or never-solved start is dropped"
  )
  learn_temperature: float = schema.field(0.3, low=1e-3, doc="learnability: rank weight rank^(-1/temperature)")
  learn_staleness: float = schema.field(0.1, low=0.0, high=1.0, doc="learnability: share of draws by staleness")
  learn_rescore: str = schema.field(
    "rollout",
    choices=RESCORES,
    doc="learnability: when the draw is re-ranked: at each rollout's store, or at every step (under Brax: always)",
  )
  learn_keep: float = schema.field(
    0.0,
    low=0.0,
    high=0.9,
    doc="learnability: share of the slots a write never overwrites, held by the most learnable stored states that "
    "were solved at least once (0: a plain FIFO)",
  )
  # novelty rule (rules/novelty.py)
  novelty_cell: float = schema.field(0.1, low=1e-6, doc="novelty: side of a cell, in qpos units")
  novelty_dims: int = schema.field(2, low=1, high=6, doc="novelty: the first qpos coordinates cells are made of")
  novelty_buckets: int = schema.field(4096, low=1, doc="novelty: visit counters (cells are hashed into them)")
  # the success-gated ratio (rules/success_gate.py)
  ratio_gate: str = schema.field(
    "none", choices=GATES, doc="success: scale the ratio down as original-start success nears gate_target"
  )
  gate_target: float = schema.field(0.9, low=1e-3, high=1.0, doc="success gate: original-start success at ratio 0")
  gate_rate: float = schema.field(0.02, low=1e-6, high=1.0, doc="success gate: running-average weight per episode")
  # start pools
  pool_size: Optional[int] = schema.field(None, low=1, doc="ready starts per pool (null: num_envs)")
  refresh: Optional[int] = schema.field(None, low=1, doc="pool rows redrawn per step (null: ceil(pool_size / 8))")

  def __post_init__(self):
    schema.check(self, "starts")
    if self.learn_keep and self.buffer != "learnability":
      raise ValueError(
        f"starts.learn_keep: got {self.learn_keep:g} with starts.buffer {self.buffer!r}; allowed: 0, or any share "
        "in [0, 0.9] with starts.buffer 'learnability' (the only rule that keeps solved states)"
      )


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
  gate: Any  # success_gate.GateState with starts.ratio_gate 'success', else None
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
  """Binds an env, a `Config`, `num_envs`, the time limit T (`episode_length`, default `env.episode_length`)
  and the start rule `cfg.buffer` names (`rule`, from `mjx_starts.rules`) with its buffer namespace
  (`buffer`, default: the one `cfg` configures; None without a start buffer).

  Pure functions over `State`: `init`, and `step(state, action, buffer_state, ratio, train_steps) ->
  (state, transition, buffer_state)`, built from three pieces that a trainer with its own step
  (`mjx_starts.brax_starts`) calls the same way: `record`, `restart` and `merge`. What agents call:
  `init_buffer`, `feed` (a rollout and its TD errors, to the rule) and `buffer_metrics`.
  """

  def __init__(self, env, cfg: Config, num_envs: int, buffer=None, episode_length: Optional[int] = None):
    if not isinstance(num_envs, int) or num_envs < 1:
      raise ValueError(f"num_envs: got {num_envs!r}; allowed: a positive integer")
    self.env, self.cfg, self.num_envs = env, cfg, num_envs
    self.T = int(env.episode_length if episode_length is None else episode_length)
    kind = rules.get(cfg.buffer)
    self.rule = kind(cfg, env, self.T, kind.make_buffer(cfg, self.T) if buffer is None else buffer)
    self.buffer = self.rule.buffer
    self.pool_size = cfg.pool_size or num_envs
    self.refresh = min(self.pool_size, cfg.refresh or -(-self.pool_size // 8))
    self.horizon = cfg.horizon or self.T
    self.needs_success = kind.needs_success or cfg.ratio_gate == "success"

  def example_item(self, key=None, env_state=None):
    """One unbatched buffer item (the rule's `item`) of `env_state`, or of a reset: jitted, since an MJX
    reset run eagerly compiles op by op, ~700 small compiles (a traced caller inlines the jit)."""
    if env_state is None:
      env_state = jax.jit(self.env.reset)(jax.random.PRNGKey(0) if key is None else key)
    return self.rule.item(snapshot.take(self.env, env_state))

  def init_buffer(self, env_state=None):
    """An empty start-buffer state (a placeholder scalar without a buffer); items like `example_item`'s."""
    if self.buffer is None:
      return jnp.zeros(())
    return self.rule.init_buffer(self.example_item(env_state=env_state))

  def feed(self, buffer_state, transitions, td_errors):
    """What the rule takes from a rollout [L, N] and its TD errors [L, N]: (buffer state, metrics)."""
    return self.rule.feed(buffer_state, transitions, td_errors)

  def buffer_metrics(self, buffer_state) -> dict:
    return self.rule.metrics(buffer_state)

  def _reset(self, key, n):
    return jax.vmap(self.env.reset)(jax.random.split(key, n))

  def init(self, key, buffer_state=None) -> State:
    k_env, k_pool, k_next = jax.random.split(key, 3)
    return self.init_from(self._reset(k_env, self.num_envs), k_pool, k_next)

  def init_from(self, env_state, pool_key, key) -> State:
    """The state of envs that start at `env_state` [N] (original starts); the pools drawn with `pool_key`.
    `env_state` None: a trainer that keeps the env states itself keeps only the bookkeeping here."""
    return initial_state(self, env_state, pool_key, key)

  def buffer_ready(self, buffer_state, train_steps):
    """Whether buffered starts may be used: enough stored (the rule's `ready`) and `start_after` steps passed."""
    if not self.rule.has_buffer:
      return jnp.zeros((), bool)
    return self.rule.ready(buffer_state) & (train_steps >= self.cfg.start_after)

  def buffer_slots(self, key, ratio):
    """[N] bool: which done envs would restart from the buffer (`slot_mask` in mode `cfg.mode`)."""
    return slot_mask(self.cfg.mode, self.num_envs, key, ratio)

  def step(self, state: State, action, buffer_state=None, ratio=0.0, train_steps=0):
    """One env step with auto-reset. Returns (state, transition, buffer_state).

    transition: obs, action, reward, next_obs (true final observation), terminated, truncated,
    done (float32 [N]), from_buffer (bool [N]: the episode began at a restored buffered state),
    episode_return / episode_length (valid where done), metrics (the env's, at the step), t [N] and
    the rule's fields (`Rule.transition`; flat: snap, start_index, start_sampled_at).
    """
    pre = state.env
    nxt = jax.vmap(self.env.step)(pre, action)
    terminated = nxt.done > 0
    truncated = (state.steps + 1 >= state.horizon) & ~terminated
    done = terminated | truncated
    transition = {**_transition(state, action, nxt, terminated, truncated), **self.rule.transition(state, pre)}
    state, buffer_state = self.record(state, pre, nxt.reward, done, buffer_state, nxt.metrics.get("success"))
    state, starts = self.restart(state, done, buffer_state, ratio, train_steps)
    return state.replace(env=merge(done, starts.env, nxt)), transition, buffer_state

  def record(self, state: State, pre, reward, done, buffer_state, success=None):
    """Account one step taken from `pre` (the env states acted in) with `reward` [N] and `done` [N] bool:
    (state, buffer_state), the episode returns and steps so far (`restart` zeroes them where done), then
    the rule's `record` (episodic: the trajectories, every finished one offered to the buffer). Where the
    env reports `success` [N] (its metric at the step), the rule's `outcome` and the success gate see it."""
    state = state.replace(steps=state.steps + 1, ep_return=state.ep_return + reward)
    state, buffer_state = self.rule.record(state, pre, reward, done, buffer_state)
    if success is None:
      return state, buffer_state
    buffer_state = self.rule.outcome(state, done, success, buffer_state)
    cfg = self.cfg
    gate = success_gate.step(state.gate, done, state.from_buffer, success, target=cfg.gate_target, rate=cfg.gate_rate)
    return state.replace(gate=gate), buffer_state

  def ratio(self, state: State, ratio):
    """The ratio in effect: `ratio`, scaled by the success gate with ``starts.ratio_gate`` 'success'."""
    return success_gate.scaled(state.gate, ratio, target=self.cfg.gate_target)

  def state_metrics(self, state: State, ratio) -> dict:
    """Chunk-end metrics of the restart state: the gated ratio (`start_ratio`) and the gate's success rates."""
    return success_gate.metrics(state.gate, ratio, target=self.cfg.gate_target)

  def restart(self, state: State, done, buffer_state, ratio, train_steps):
    """Which start each done env takes (`done` [N] bool), after `record`: (state, starts). Buffer slots
    (`buffer_slots`) take marked rows of the buffered pool once the buffer is ready, others an original
    start (`take_starts`); both pools are refreshed (`refill`). `state.env` is left as it was: put
    `starts.env` in place with `merge` (a wrapper: the same `jnp.where(done, ...)` over its fields)."""
    k_slots, k_refill, k_next = jax.random.split(state.key, 3)
    want_buf = (
      done & self.buffer_slots(k_slots, self.ratio(state, ratio)) & self.buffer_ready(buffer_state, train_steps)
    )
    new, starts = take_starts(state.replace(key=k_next), done, want_buf)
    originals, buffered = refill(self, k_refill, new, buffer_state, train_steps)
    return new.replace(originals=originals, buffered=buffered), starts


def slot_mask(mode: str, num_envs: int, key, ratio):
  """[num_envs] bool: the slots whose done envs restart from the buffer at `ratio`: the first
  ``ratio * num_envs`` in mode ``slots`` (a concrete ratio checked by `buffered_slots`; a traced one by the
  caller), a Bernoulli(`ratio`) draw each with `key` in mode ``episodes``."""
  if mode == "slots" and isinstance(ratio, (int, float)):
    buffered_slots(ratio, num_envs)
  ratio = jnp.asarray(ratio, jnp.float32)
  if mode == "slots":
    return jnp.arange(num_envs) < jnp.round(ratio * num_envs)
  return jax.random.uniform(key, (num_envs,)) < ratio


def _transition(state: State, action, nxt, terminated, truncated) -> dict:
  """A step's transition from the states acted in (`state.env`) to `nxt`, but the rule's fields."""
  f32 = lambda x: x.astype(jnp.float32)
  return dict(
    obs=state.env.obs, action=action, reward=nxt.reward, next_obs=nxt.obs, terminated=f32(terminated),
    truncated=f32(truncated), done=f32(terminated | truncated), from_buffer=state.from_buffer,
    episode_return=state.ep_return + nxt.reward, episode_length=state.steps + 1, metrics=nxt.metrics, t=state.t,
  )  # fmt: skip


def initial_state(r: Restarter, env_state, pool_key, key) -> State:
  """`Restarter.init_from` of restarter `r`: every env at an original start (t 0, horizon T), both pools
  of fresh draws, the rule's empty record and, with ``starts.ratio_gate`` 'success', a fresh gate."""
  n = r.num_envs
  pool_env = r._reset(pool_key, r.pool_size)
  pool = pools.originals(pool_env, r.T)
  traj = r.rule.init_record(pool_env if env_state is None else env_state, n)
  if r.needs_success and "success" not in pool_env.metrics:
    raise ValueError(_no_success(r.cfg))
  gate = success_gate.init() if r.cfg.ratio_gate == "success" else None
  z = jnp.zeros(n, jnp.int32)
  return State(
    env=env_state, t=z, steps=z, horizon=jnp.full(n, r.T, jnp.int32), from_buffer=jnp.zeros(n, bool),
    origin=Origin.original(n), ep_return=jnp.zeros(n, jnp.float32), traj=traj, gate=gate,
    originals=pool, buffered=pool, key=key,
  )  # fmt: skip


def _no_success(cfg: Config) -> str:
  return (
    f"starts: the env reports no 'success' metric, which starts.buffer {cfg.buffer!r} / "
    f"starts.ratio_gate {cfg.ratio_gate!r} read; allowed: an env with one, or ratio_gate 'none' and "
    f"a rule that needs none ({', '.join(k for k, r in rules.RULES.items() if not r.needs_success)})"
  )


def refill(r: Restarter, key, state: State, buffer_state, train_steps):
  """(originals, buffered): the pools of restarter `r` with their next `r.refresh` rows redrawn; buffered
  rows from the rule's `sample`, restored into fresh original starts (which they stay, marked so, while
  the buffer is not ready)."""
  k_orig, k_buf = jax.random.split(key)
  k = r.refresh
  fresh = r._reset(k_orig, k)
  zeros, full_T = jnp.zeros(k, jnp.int32), jnp.full(k, r.T, jnp.int32)
  originals = pools.redraw(state.originals, fresh, zeros, full_T, Origin.original(k))
  if not r.rule.has_buffer:
    return originals, state.buffered
  snap, t, horizon, origin = r.rule.sample(buffer_state, k_buf, k)
  restored = snapshot.restore(r.env, fresh, snap, batch_dims=1)
  ready = r.buffer_ready(buffer_state, train_steps)
  new = jax.tree.map(
    lambda x, f: jnp.where(_bcast(ready, x), x, f),
    (restored, t, horizon, origin),
    (fresh, zeros, full_T, Origin.original(k)),
  )
  return originals, pools.redraw(state.buffered, *new, jnp.broadcast_to(ready, (k,)))


def take_starts(state: State, done, want_buf):
  """(state, starts): the done envs' starts (`done` [N] bool) from the pools, buffered where `want_buf` [N]
  and the buffered pool has a marked row, else original; their bookkeeping set in `state`."""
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
  )
  return new, starts


def merge(mask, new, cur):
  """`new` where `mask` [N] (or a scalar) is true, else `cur`: pytrees of the same structure [N, ...]."""
  return jax.tree.map(lambda n, c: jnp.where(_bcast(mask, c), n, c), new, cur)


# ------------------------------------------------------------------------------------------------


def make(cfg: Config, env, num_envs: int, episode_length: Optional[int] = None) -> Restarter:
  """The `Restarter` of `env` with `num_envs` envs, the start rule `cfg.buffer` names and the buffer `cfg`
  configures (`restarter.buffer`; None without a start buffer). The time limit T is `episode_length`,
  default `env.episode_length`."""
  return Restarter(env, cfg, num_envs, episode_length=episode_length)


def _bcast(mask, x):
  """`mask` [N] (or a scalar) broadcast against `x` [N, ...]."""
  mask = jnp.asarray(mask)
  return mask.reshape(mask.shape + (1,) * (jnp.ndim(x) - mask.ndim))
