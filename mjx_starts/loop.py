"""The training loop PPO and DDPG share: iterations grouped into chunks, each ended by an evaluation.

An agent supplies what is its own: its fields of the training state (networks, optimisers, replay),
one `iteration` (rollout and update) and the policy it is evaluated with. `make` returns the rest as
pure functions over the training state:

- ``init(key, ratio=None) -> state``: the agent's fields, the observation statistics, the restarter
  and start buffer, the RNG key, the step count and the start ratio (traced, so sweeps vmap over it).
- ``iterate(state) -> (state, metrics)``: `iters_per_chunk` iterations in one `lax.scan`; metrics
  stacked [iters_per_chunk].
- ``chunk(state) -> (state, metrics)``: `iterate`, then one evaluation from the original starts;
  metrics are chunk means plus the evaluation, the start-buffer statistics and the step count.
- ``train(key, ratio=None) -> (state, metrics)``: every chunk in one `lax.scan`, metrics
  [num_chunks]; `jax.vmap(train)` over keys (and ratios) is a sweep in one program.

Chunk arithmetic: a chunk is ``max(1, eval.every // steps_per_iter)`` iterations, and a run the
fewest chunks that reach `total_steps`.
"""

from __future__ import annotations

from typing import Any, Callable, NamedTuple, Optional

import chex
import jax
import jax.numpy as jnp

from mjx_starts import evaluate, normalize
from mjx_starts.config import Config


@chex.dataclass(frozen=True)
class TrainState:
  """The fields every agent's training state has; an agent's state subclasses it with its own."""

  obs_stats: normalize.Stats
  restarts: Any  # restarts.State
  start_buffer: Any  # start-buffer state (a placeholder scalar without a buffer); not DDPG's replay
  key: jax.Array
  steps: jax.Array  # training env steps so far (all envs)
  ratio: jax.Array  # start ratio (traced, so sweeps can vmap over it)


class Loop(NamedTuple):
  init: Callable[..., TrainState]
  iterate: Callable[[TrainState], tuple]
  chunk: Callable[[TrainState], tuple]
  train: Callable[..., tuple]
  iters_per_chunk: int
  num_chunks: int


def chunk_counts(cfg: Config, steps_per_iter: int) -> tuple[int, int]:
  """(iters_per_chunk, num_chunks): iterations between evaluations, and chunks to reach total_steps."""
  iters_per_chunk = max(1, cfg.eval.every // steps_per_iter)
  num_chunks = max(1, -(-cfg.total_steps // (steps_per_iter * iters_per_chunk)))
  return iters_per_chunk, num_chunks


class Spec(NamedTuple):
  """What an agent gives the loop.

  steps_per_iter: env steps one iteration collects over all envs.
  state_type: the agent's `TrainState` subclass.
  init_agent: ``init_agent(key_a, key_b) -> dict``, the agent's own state fields; two keys, one per
    network (policy and value, actor and critic).
  iteration: ``iteration(state, _) -> (state, metrics)``, one rollout and update.
  act: ``act(state, obs, key) -> action``, the evaluated policy.
  chunk_metrics: ``chunk_metrics(state) -> dict``, read from the state at a chunk's end; they replace the
    chunk means of metrics of the same name (None: none).
  """

  steps_per_iter: int
  state_type: type
  init_agent: Callable[[jax.Array, jax.Array], dict]
  iteration: Callable[[TrainState, Any], tuple]
  act: Callable[[TrainState, jax.Array, jax.Array], jax.Array]
  chunk_metrics: Optional[Callable[[TrainState], dict]] = None


def make(cfg: Config, env, restarter, agent: Spec) -> Loop:
  """The loop of one agent: `cfg` the run's config (eval schedule, total steps, start settings), `env` the
  environment (evaluation resets it from its own start distribution), `restarter` from `restarts.make`
  (its rule and start buffer) and `agent` the agent's `Spec`. Returns a `Loop` (see the module docstring)."""
  steps_per_iter, state_type, init_agent, iteration, act, chunk_metrics = agent
  iters_per_chunk, num_chunks = chunk_counts(cfg, steps_per_iter)

  def init(key, ratio=None) -> TrainState:
    k_a, k_b, k_env, k_next = jax.random.split(key, 4)
    buf = restarter.init_buffer()
    return state_type(
      **init_agent(k_a, k_b),
      obs_stats=normalize.init(env.observation_size),
      restarts=restarter.init(k_env, buf),
      start_buffer=buf,
      key=k_next,
      steps=jnp.zeros((), jnp.int32),
      ratio=jnp.asarray(cfg.starts.ratio if ratio is None else ratio, jnp.float32),
    )

  def iterate(ts: TrainState):
    return jax.lax.scan(iteration, ts, None, iters_per_chunk)

  def chunk(ts: TrainState):
    """`iters_per_chunk` iterations, then one evaluation from the original starts."""
    ts, per_iteration = iterate(ts)
    metrics = jax.tree.map(jnp.mean, per_iteration)
    if chunk_metrics is not None:
      metrics.update(chunk_metrics(ts))
    key, k_eval = jax.random.split(ts.key)
    metrics.update(evaluate.evaluate(env, lambda obs, k: act(ts, obs, k), k_eval, cfg.eval.episodes))
    metrics.update(restarter.buffer_metrics(ts.start_buffer))
    metrics.update(restarter.state_metrics(ts.restarts, ts.ratio))
    metrics["steps"] = ts.steps
    return ts.replace(key=key), metrics

  def train(key, ratio=None):
    ts = init(key, ratio)
    return jax.lax.scan(lambda s, _: chunk(s), ts, None, num_chunks)

  return Loop(
    init=init, iterate=iterate, chunk=chunk, train=train, iters_per_chunk=iters_per_chunk, num_chunks=num_chunks
  )
