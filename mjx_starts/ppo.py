"""PPO with start-state buffers, as one compiled program (paper 5).

Clipped PPO (Schulman et al. 2017) with GAE and partial-episode bootstrapping (Pardo et al. 2018):
time limits and buffer horizons are truncations, so the TD target bootstraps from V of the true final
observation; only terminations cut the bootstrap. The state-value TD errors of the rollout,
``delta = r + gamma * (1 - terminated) * V(s') - V(s)``, are also the priorities of the visited
states in a TD-prioritized flat start buffer (paper 4.3.1), and the TD error of an episode's first
step from a buffered state is written back as that state's new priority (`starts.refresh_priorities`).

`make(cfg, env)` returns a `PPO` namespace of pure functions:
``init(key) -> TrainState``, ``chunk(state) -> (state, metrics)`` (`iters_per_chunk` iterations, then
an evaluation from the original starts), and ``train(key) -> (state, metrics)`` (every chunk in one
`lax.scan`). `jax.vmap(train)` over keys is a seed sweep; `train` also takes the start ratio, so a
sweep can vmap over ratios.
"""
from __future__ import annotations

from typing import Any, NamedTuple

import chex
import jax
import jax.numpy as jnp
import optax

from mjx_starts import evaluate, normalize, rollout, starts
from mjx_starts.config import Config
from mjx_starts.networks import GaussianPolicy, Value, gaussian_entropy, gaussian_log_prob


@chex.dataclass(frozen=True)
class TrainState:
  params: Any          # {'policy': ..., 'value': ...}
  opt_state: Any
  obs_stats: normalize.Stats
  restarts: Any        # restarts.State
  buffer: Any          # start-buffer state (a placeholder scalar without a buffer)
  key: jax.Array
  steps: jax.Array     # training env steps so far (all envs)
  ratio: jax.Array     # start ratio (traced, so sweeps can vmap over it)


def gae(reward, terminated, done, v, v_next, gamma, lam):
  """TD errors, GAE advantages and value targets over a rollout [L, N], with partial-episode bootstrapping.

  `v_next` is V of the true next observation (the final one at an episode's end). Terminations cut
  the bootstrap; truncations (time limits, buffer horizons) keep it. Any episode end (`done`) cuts
  the advantage recursion, since the next row belongs to a new episode.
  """
  delta = reward + gamma * (1.0 - terminated) * v_next - v

  def back(acc, x):
    d, end = x
    acc = d + gamma * lam * (1.0 - end) * acc
    return acc, acc
  _, adv = jax.lax.scan(back, jnp.zeros_like(delta[0]), (delta, done), reverse=True)
  return delta, adv, adv + v


class PPO(NamedTuple):
  init: Any
  chunk: Any
  train: Any
  iterate: Any         # iterate(state) -> (state, metrics): `iters_per_chunk` iterations, no evaluation
  act: Any             # act(params, obs_stats, obs, key, deterministic) -> action
  steps_per_iter: int
  iters_per_chunk: int
  num_chunks: int


def make(cfg: Config, env) -> PPO:
  p = cfg.ppo
  restarter, buffer = starts.make(cfg.starts, env, p.num_envs)
  policy = GaussianPolicy(p.hidden, env.action_size, p.init_log_std)
  value = Value(p.hidden)
  optimizer = optax.chain(optax.clip_by_global_norm(p.max_grad_norm), optax.adam(p.learning_rate, eps=1e-5))
  steps_per_iter = p.num_envs * p.unroll_length
  batch = steps_per_iter
  if batch % p.num_minibatches:
    raise ValueError(f"ppo.num_minibatches: {p.num_minibatches} must divide num_envs * unroll_length = {batch}")
  iters_per_chunk = max(1, cfg.eval.every // steps_per_iter)
  num_chunks = max(1, -(-cfg.total_steps // (steps_per_iter * iters_per_chunk)))

  def norm(stats, obs):
    return normalize.apply(stats, obs, p.normalize_obs)

  def act(params, stats, obs, key, deterministic=False):
    mean, log_std = policy.apply(params["policy"], norm(stats, obs))
    if deterministic:
      return jnp.clip(mean, -1.0, 1.0)
    return jnp.clip(mean + jnp.exp(log_std) * jax.random.normal(key, mean.shape), -1.0, 1.0)

  def init(key, ratio=None) -> TrainState:
    k_pi, k_v, k_env, k_next = jax.random.split(key, 4)
    dummy = jnp.zeros((1, env.observation_size))
    params = {"policy": policy.init(k_pi, dummy), "value": value.init(k_v, dummy)}
    buf = starts.init_buffer(restarter, buffer)
    return TrainState(params=params, opt_state=optimizer.init(params), obs_stats=normalize.init(env.observation_size),
                      restarts=restarter.init(k_env, buf), buffer=buf, key=k_next, steps=jnp.zeros((), jnp.int32),
                      ratio=jnp.asarray(cfg.starts.ratio if ratio is None else ratio, jnp.float32))

  # --- the loss -----------------------------------------------------------------------------------
  def loss_fn(params, mb):
    mean, log_std = policy.apply(params["policy"], mb["obs"])
    logp = gaussian_log_prob(mb["raw_action"], mean, log_std)
    ratio = jnp.exp(logp - mb["logp"])
    adv = (mb["adv"] - mb["adv"].mean()) / (mb["adv"].std() + 1e-8)
    pg = -jnp.minimum(ratio * adv, jnp.clip(ratio, 1 - p.clip_eps, 1 + p.clip_eps) * adv).mean()
    v = value.apply(params["value"], mb["obs"])
    v_loss = 0.5 * jnp.square(v - mb["target"]).mean()
    entropy = gaussian_entropy(log_std).mean()
    total = pg + p.value_coef * v_loss - p.entropy_coef * entropy
    return total, {"policy_loss": pg, "value_loss": v_loss, "entropy": entropy,
                   "approx_kl": (mb["logp"] - logp).mean(), "clip_frac": (jnp.abs(ratio - 1) > p.clip_eps).mean()}

  # --- one iteration: rollout, buffer insert, update ------------------------------------------------
  def iteration(ts: TrainState, _):
    key, k_roll, k_upd = jax.random.split(ts.key, 3)
    stats, params = ts.obs_stats, ts.params

    def act_raw(obs, k):
      nobs = norm(stats, obs)
      mean, log_std = policy.apply(params["policy"], nobs)
      raw = mean + jnp.exp(log_std) * jax.random.normal(k, mean.shape)
      return jnp.clip(raw, -1.0, 1.0), {"raw_action": raw, "logp": gaussian_log_prob(raw, mean, log_std)}

    rs, buf, steps, tr = rollout.collect(restarter, act_raw, ts.restarts, ts.buffer, ts.steps, ts.ratio,
                                         k_roll, p.unroll_length)
    obs, next_obs = norm(stats, tr["obs"]), norm(stats, tr["next_obs"])
    v = value.apply(params["value"], obs)
    v_next = value.apply(params["value"], next_obs)
    delta, adv, target = gae(tr["reward"], tr["terminated"], tr["done"], v, v_next, p.gamma, p.gae_lambda)
    buf, refreshed = starts.refresh_priorities(cfg.starts, buffer, buf, tr, delta)
    buf = starts.feed_flat(cfg.starts, buffer, buf, tr, delta)

    data = {"obs": obs, "raw_action": tr["aux"]["raw_action"], "logp": tr["aux"]["logp"], "adv": adv,
            "target": target}
    data = jax.tree.map(lambda x: x.reshape((batch,) + x.shape[2:]), data)

    def epoch(carry, k):
      params, opt_state = carry
      perm = jax.random.permutation(k, batch)
      mbs = jax.tree.map(lambda x: x[perm].reshape((p.num_minibatches, -1) + x.shape[1:]), data)

      def minibatch(carry, mb):
        params, opt_state = carry
        grads, info = jax.grad(loss_fn, has_aux=True)(params, mb)
        updates, opt_state = optimizer.update(grads, opt_state, params)
        return (optax.apply_updates(params, updates), opt_state), info
      return jax.lax.scan(minibatch, (params, opt_state), mbs)

    (params, opt_state), info = jax.lax.scan(epoch, (params, ts.opt_state), jax.random.split(k_upd, p.update_epochs))
    stats = normalize.update(stats, tr["obs"]) if p.normalize_obs else stats
    metrics = {k: v.mean() for k, v in info.items()}
    metrics.update(rollout.episode_metrics(tr))
    metrics["td_abs_mean"] = jnp.abs(delta).mean()
    metrics.update(refreshed)
    ts = ts.replace(params=params, opt_state=opt_state, obs_stats=stats, restarts=rs, buffer=buf, key=key, steps=steps)
    return ts, metrics

  def iterate(ts: TrainState):
    return jax.lax.scan(iteration, ts, None, iters_per_chunk)

  def chunk(ts: TrainState):
    """`iters_per_chunk` iterations, then one evaluation from the original starts."""
    ts, m = iterate(ts)
    metrics = jax.tree.map(jnp.mean, m)
    key, k_eval = jax.random.split(ts.key)
    metrics.update(evaluate.evaluate(
        env, lambda obs, k: act(ts.params, ts.obs_stats, obs, k, p.deterministic_eval), k_eval, cfg.eval.episodes))
    metrics.update(starts.buffer_metrics(cfg.starts, buffer, ts.buffer))
    metrics["steps"] = ts.steps
    return ts.replace(key=key), metrics

  def train(key, ratio=None):
    ts = init(key, ratio)
    return jax.lax.scan(lambda s, _: chunk(s), ts, None, num_chunks)

  return PPO(init=init, chunk=chunk, train=train, iterate=iterate, act=act, steps_per_iter=steps_per_iter,
             iters_per_chunk=iters_per_chunk, num_chunks=num_chunks)
