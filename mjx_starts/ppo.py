"""PPO with start-state buffers, as one compiled program (paper 5).

Clipped PPO (Schulman et al. 2017) with GAE and partial-episode bootstrapping (Pardo et al. 2018):
time limits and buffer horizons are truncations, so the TD target bootstraps from V of the true final
observation; only terminations cut the bootstrap. The state-value TD errors of the rollout,
``delta = r + gamma * (1 - terminated) * V(s') - V(s)``, are also the priorities of the visited
states in a TD-prioritized flat start buffer (paper 4.3.1), and the TD error of an episode's first
step from a buffered state is written back as that state's new priority (`restarter.feed`: the flat
rule's `refresh_priorities`, `mjx_starts.rules.flat`).

Two families of settings share this file (see `mjx_starts.config.PPO`): the paper's Baselines-style
PPO (2 x 64 tanh nets, a clipped Gaussian with a free log-std, advantages computed once per rollout)
and Brax PPO's (4 x 32 / 5 x 256 swish nets, a tanh-squashed normal with a state-dependent scale,
observation statistics updated before the update, GAE over 20-step segments recomputed with the
current value net in every minibatch, truncated TD errors masked, no gradient clipping).

`make(cfg, env)` returns a `PPO` namespace of pure functions: this file's networks, loss and
iteration, run by the loop both agents share (`mjx_starts.loop`): ``init(key) -> TrainState``,
``chunk(state) -> (state, metrics)`` (`iters_per_chunk` iterations, then an evaluation from the
original starts), and ``train(key) -> (state, metrics)`` (every chunk in one `lax.scan`).
`jax.vmap(train)` over keys is a seed sweep; `train` also takes the start ratio, so a sweep can vmap
over ratios.
"""

from __future__ import annotations

import functools
from typing import Any, Callable, NamedTuple, Optional

import chex
import jax
import jax.numpy as jnp
import optax

from mjx_starts import distributions, gradients, loop, normalize, restarts, rollout
from mjx_starts.config import Config
from mjx_starts.networks import GaussianPolicy, StateDependentPolicy, Value


@chex.dataclass(frozen=True)
class TrainState(loop.TrainState):
  """`loop.TrainState` (obs_stats, restarts, start_buffer, key, steps, ratio) and PPO's own fields."""

  params: Any  # {'policy': ..., 'value': ...}
  opt_state: Any


def gae(reward, terminated, done, v, v_next, gamma, lam, truncated=None, advantage="gae"):
  """TD errors, advantages and value targets over a rollout [L, N], with partial-episode bootstrapping.

  `v_next` is V of the true next observation (the final one at an episode's end). Terminations cut
  the bootstrap; truncations (time limits, buffer horizons) keep it. Any episode end (`done`) cuts
  the advantage recursion, since the next row belongs to a new episode; so does the last row, which
  bootstraps from its `v_next`.

  With `truncated` given, the TD errors of truncated steps are zeroed instead (Brax's rule, made for
  rollouts that lose the final observation). `advantage` ``gae`` is GAE(lambda); ``td_lambda`` is
  ``r + gamma * G_lambda(s') - V(s)``, the one-step error against the next state's lambda-return
  (Brax's advantage). The target is the lambda-return either way. The returned TD errors are the
  unmasked ones (the priorities of a flat start buffer).
  """
  delta = reward + gamma * (1.0 - terminated) * v_next - v
  masked = delta if truncated is None else delta * (1.0 - truncated)

  def back(acc, x):
    d, end = x
    lam_adv = d + gamma * lam * (1.0 - end) * acc
    return lam_adv, (lam_adv, d + gamma * (1.0 - end) * acc)

  _, (lam_adv, td_adv) = jax.lax.scan(back, jnp.zeros_like(delta[0]), (masked, done), reverse=True)
  return delta, (lam_adv if advantage == "gae" else td_adv), lam_adv + v


def value_loss(v, target, v_old=None, clip_eps=0.2):
  """``0.5 * mean((v - target)^2)``; given the rollout's values `v_old`, Baselines' ppo2 clipped form:
  the larger of that error and the one of ``v_old + clip(v - v_old, -clip_eps, clip_eps)``, per sample."""
  if v_old is None:
    return 0.5 * jnp.square(v - target).mean()
  v_clipped = v_old + jnp.clip(v - v_old, -clip_eps, clip_eps)
  return 0.5 * jnp.maximum(jnp.square(v - target), jnp.square(v_clipped - target)).mean()


class PPO(NamedTuple):
  init: Any
  chunk: Any
  train: Any
  iterate: Any  # iterate(state) -> (state, metrics): `iters_per_chunk` iterations, no evaluation
  act: Any  # act(params, obs_stats, obs, key, deterministic) -> action
  steps_per_iter: int
  iters_per_chunk: int
  num_chunks: int


def make(cfg: Config, env) -> PPO:
  """PPO on `env` as the shared loop's pure functions. The pieces, in the order the data flows: the
  networks, the rollout's advantages, the loss, the update (epochs of minibatches) and one iteration."""
  p = cfg.ppo
  restarter = restarts.make(cfg.starts, env, p.num_envs)
  nets = _networks(p, env)
  layout = _Layout.of(p)
  advantages = _advantages(p)
  loss = _loss(p, nets, advantages)
  update = _update(p, nets, layout, loss)
  iteration = _iteration(cfg, nets, layout, advantages, update, restarter)
  act = lambda ts, obs, k: nets.act(ts.params, ts.obs_stats, obs, k, p.deterministic_eval)
  run = loop.make(cfg, env, restarter, loop.Spec(layout.batch, TrainState, nets.init, iteration, act))
  return PPO(
    init=run.init,
    chunk=run.chunk,
    train=run.train,
    iterate=run.iterate,
    act=nets.act,
    steps_per_iter=layout.batch,
    iters_per_chunk=run.iters_per_chunk,
    num_chunks=run.num_chunks,
  )


class _Nets(NamedTuple):
  policy: Any
  value: Any
  dist: Any  # distributions.get(ppo.distribution)
  optimizer: Any
  obs_norm: Any  # normalize.make(ppo.normalize_obs, clip=ppo.obs_clip)
  act: Any  # act(params, obs_stats, obs, key, deterministic=False) -> action
  init: Any  # init(k_policy, k_value) -> {'params', 'opt_state'}


def _networks(p, env) -> _Nets:
  """The policy (paper: 2 x 64 tanh, Gaussian with a free log-std; or Brax's state-dependent scale),
  the value net, Adam (optionally after global-norm clipping) and the observation normaliser."""
  dist = distributions.get(p.distribution)
  policy_hidden = p.hidden if p.policy_hidden is None else p.policy_hidden
  value_hidden = p.hidden if p.value_hidden is None else p.value_hidden
  if p.distribution in ("gaussian", "gaussian_raw"):
    policy = GaussianPolicy(policy_hidden, env.action_size, p.init_log_std, p.activation, p.kernel_init)
  else:
    policy = StateDependentPolicy(policy_hidden, env.action_size, p.activation, p.kernel_init)
  value = Value(value_hidden, p.activation, p.kernel_init)
  clip = [] if p.max_grad_norm is None else [optax.clip_by_global_norm(p.max_grad_norm)]
  optimizer = optax.chain(*clip, optax.adam(p.learning_rate, eps=p.adam_eps))
  obs_norm = normalize.make(p.normalize_obs, clip=p.obs_clip)

  def act(params, stats, obs, key, deterministic=False):
    loc, scale = policy.apply(params["policy"], obs_norm.apply(stats, obs))
    if deterministic:
      return dist.mode(loc)
    return dist.squash(dist.sample(loc, scale, key))

  def init(k_policy, k_value) -> dict:
    dummy = jnp.zeros((1, env.observation_size))
    params = {"policy": policy.init(k_policy, dummy), "value": value.init(k_value, dummy)}
    return {"params": params, "opt_state": optimizer.init(params)}

  return _Nets(policy, value, dist, optimizer, obs_norm, act, init)


class _Layout(NamedTuple):
  """How a rollout [L, N] is cut: into `num_segments` GAE segments of `seg` consecutive steps of one env,
  and into minibatches drawn from `units` (whole segments when advantages are recomputed, else steps)."""

  unroll_length: int
  num_envs: int
  seg: int
  num_segments: int
  batch: int  # steps per iteration, all envs
  units: int

  @staticmethod
  def of(p) -> _Layout:
    seg = p.unroll_length if p.gae_segment is None else p.gae_segment
    num_segments = p.num_envs * (p.unroll_length // seg)
    batch = p.num_envs * p.unroll_length
    units = num_segments if p.recompute_advantages else batch  # config.PPO checks the minibatch split
    return _Layout(p.unroll_length, p.num_envs, seg, num_segments, batch, units)

  def segments(self, x):
    """[L, N, ...] -> [seg, L / seg * N, ...]: each column one segment of consecutive steps of one env."""
    x = x.reshape((self.unroll_length // self.seg, self.seg) + x.shape[1:])
    return jnp.swapaxes(x, 0, 1).reshape((self.seg, self.num_segments) + x.shape[3:])

  def unsegment(self, x):
    x = x.reshape((self.seg, self.unroll_length // self.seg, self.num_envs) + x.shape[2:])
    return jnp.swapaxes(x, 0, 1).reshape((self.unroll_length, self.num_envs) + x.shape[3:])


def _advantages(p):
  """advantages(d, v, v_next) -> (delta, adv, target) of segment-shaped data d [seg, M] (`gae` with
  this config's reward scaling, gamma, lambda, truncation rule and advantage)."""

  def advantages(d, v, v_next):
    return gae(
      p.reward_scaling * d["reward"],
      d["terminated"],
      d["done"],
      v,
      v_next,
      p.gamma,
      p.gae_lambda,
      truncated=d["truncated"] if p.truncation == "mask" else None,
      advantage=p.advantage,
    )

  return advantages


def ppo_loss(
  params,
  mb: dict,
  key: jax.Array,
  *,
  policy,
  value,
  dist,
  clip_eps: float = 0.2,
  value_coef: float = 0.5,
  entropy_coef: float = 0.0,
  normalize_advantage: bool = True,
  value_clip: bool = False,
  advantages: Optional[Callable] = None,
):
  """PPO's loss on one minibatch: (total, info), the clipped surrogate + `value_coef` x the value loss -
  `entropy_coef` x the entropy (Schulman et al. 2017).

  Args:
    params: {'policy': ..., 'value': ...} of the networks `policy` (obs -> (loc, scale)) and `value`
      (obs -> V); `dist` a `distributions` family (log_prob, entropy).
    mb: normalised ``obs`` [B, obs_size], ``raw_action`` [B, action_size] (before squashing), ``logp`` [B]
      (the rollout's log-probabilities), ``v_old`` [B] with `value_clip`, and either ``adv``, ``target``
      [B] or, with `advantages`, whole segments [seg, m, ...] (B = seg x m) with the fields `advantages`
      reads, ``v_next`` [seg, m] (the rollout's V of the true next observation) and ``last_next_obs``
      [1, m, obs_size] (the segments' last next observations).
    key: the entropy's key (a sampled estimate for squashed families).
    advantages: ``advantages(mb, v, v_next) -> (delta, adv, target)``: recompute the advantages and targets
      with the current value net (Brax's rule); None: use ``mb['adv']`` and ``mb['target']``.

  Returns:
    (total, info): scalars policy_loss, value_loss, entropy, policy_scale, approx_kl, clip_frac.
  """
  loc, scale = policy.apply(params["policy"], mb["obs"])
  v = value.apply(params["value"], mb["obs"])
  if advantages is not None:  # mb holds whole segments [seg, m]
    # V(s') is the next row's V, except at the segment's end and where an episode ended (there the
    # rollout's V of the true final observation stands in: one forward pass instead of two).
    v_next = jnp.concatenate([v[1:], value.apply(params["value"], mb["last_next_obs"])], axis=0)
    v_next = jnp.where(mb["done"] > 0, mb["v_next"], v_next)
    _, adv, target = jax.lax.stop_gradient(advantages(mb, v, v_next))
  else:
    adv, target = mb["adv"], mb["target"]
  logp = dist.log_prob(loc, scale, mb["raw_action"])
  ratio = jnp.exp(logp - mb["logp"])
  if normalize_advantage:
    adv = (adv - adv.mean()) / (adv.std() + 1e-8)
  pg = -jnp.minimum(ratio * adv, jnp.clip(ratio, 1 - clip_eps, 1 + clip_eps) * adv).mean()
  v_loss = value_loss(v, target, mb["v_old"] if value_clip else None, clip_eps)
  entropy = dist.entropy(loc, scale, key).mean()
  total = pg + value_coef * v_loss - entropy_coef * entropy
  return total, {
    "policy_loss": pg,
    "value_loss": v_loss,
    "entropy": entropy,
    "policy_scale": scale.mean(),
    "approx_kl": (mb["logp"] - logp).mean(),
    "clip_frac": (jnp.abs(ratio - 1) > clip_eps).mean(),
  }


def _loss(p, nets: _Nets, advantages):
  """loss(params, mb, key) -> (total, info): `ppo_loss` with this config's options."""
  return functools.partial(
    ppo_loss,
    policy=nets.policy,
    value=nets.value,
    dist=nets.dist,
    clip_eps=p.clip_eps,
    value_coef=p.value_coef,
    entropy_coef=p.entropy_coef,
    normalize_advantage=p.normalize_advantage,
    value_clip=p.value_clip,
    advantages=advantages if p.recompute_advantages else None,
  )


def _update(p, nets: _Nets, layout: _Layout, loss_fn):
  """update(params, opt_state, d, adv, target, key) -> ((params, opt_state), info [epochs, minibatches]):
  `update_epochs` passes over the rollout's data `d` (segment-shaped), each in `num_minibatches` Adam
  steps on a fresh permutation of whole segments (advantages recomputed in the loss) or of steps."""

  def update(params, opt_state, d, adv, target, key):
    if p.recompute_advantages:  # minibatches of whole segments: [M, seg, ...]
      data = {k: v for k, v in d.items() if k != "next_obs"}
      data["last_next_obs"] = d["next_obs"][-1:]
      data = jax.tree.map(lambda x: jnp.swapaxes(x, 0, 1), data)
      shuffle = lambda x, perm: jnp.swapaxes(x[perm].reshape((p.num_minibatches, -1) + x.shape[1:]), 1, 2)
    else:  # minibatches of steps: [batch, ...]
      data = {"obs": d["obs"], "raw_action": d["raw_action"], "logp": d["logp"], "adv": adv, "target": target}
      if p.value_clip:
        data["v_old"] = d["v_old"]
      data = jax.tree.map(lambda x: x.reshape((layout.batch,) + x.shape[2:]), data)
      shuffle = lambda x, perm: x[perm].reshape((p.num_minibatches, -1) + x.shape[1:])

    def epoch(carry, k):
      params, opt_state = carry
      perm = jax.random.permutation(k, layout.units)
      mbs = jax.tree.map(lambda x: shuffle(x, perm), data)

      def minibatch(carry, x):
        params, opt_state = carry
        mb, k_mb = x
        params, opt_state, _, info = gradients.gradient_step(loss_fn, nets.optimizer, params, opt_state, mb, k_mb)
        return (params, opt_state), info

      k_mbs = jax.random.split(jax.random.fold_in(k, 1), p.num_minibatches)
      return jax.lax.scan(minibatch, (params, opt_state), (mbs, k_mbs))

    return jax.lax.scan(epoch, (params, opt_state), jax.random.split(key, p.update_epochs))

  return update


def _iteration(cfg: Config, nets: _Nets, layout: _Layout, advantages, update, restarter):
  """iteration(state, _) -> (state, metrics): a rollout of `unroll_length` steps from every env, its TD
  errors fed to the start buffer (paper 4.3.1), then the update."""
  p = cfg.ppo
  policy, value, dist, obs_norm = nets.policy, nets.value, nets.dist, nets.obs_norm
  norm = obs_norm.apply

  def iteration(ts: TrainState, _):
    key, k_roll, k_upd = jax.random.split(ts.key, 3)
    stats, params = ts.obs_stats, ts.params

    def act_raw(obs, k):
      loc, scale = policy.apply(params["policy"], norm(stats, obs))
      raw = dist.sample(loc, scale, k)
      return dist.squash(raw), {"raw_action": raw, "logp": dist.log_prob(loc, scale, raw)}

    rs, buf, steps, tr = rollout.collect(
      restarter, act_raw, ts.restarts, ts.start_buffer, ts.steps, ts.ratio, k_roll, p.unroll_length
    )
    if p.obs_stats_update == "before":
      stats = obs_norm.update(stats, tr["obs"])
    d = {k: tr[k] for k in ("reward", "terminated", "truncated", "done")}
    d.update(obs=norm(stats, tr["obs"]), next_obs=norm(stats, tr["next_obs"]), **tr["aux"])
    d = jax.tree.map(layout.segments, d)
    d["v_next"] = value.apply(params["value"], d["next_obs"])
    v_old = value.apply(params["value"], d["obs"])
    if p.value_clip:
      d["v_old"] = v_old
    delta, adv, target = advantages(d, v_old, d["v_next"])
    buf, refreshed = restarter.feed(buf, tr, layout.unsegment(delta))

    (params, opt_state), info = update(params, ts.opt_state, d, adv, target, k_upd)
    if p.obs_stats_update == "after":
      stats = obs_norm.update(stats, tr["obs"])
    metrics = {k: v.mean() for k, v in info.items()}
    metrics.update(rollout.episode_metrics(tr))
    metrics["td_abs_mean"] = jnp.abs(delta).mean()
    metrics.update(refreshed)
    ts = ts.replace(
      params=params, opt_state=opt_state, obs_stats=stats, restarts=rs, start_buffer=buf, key=key, steps=steps
    )
    return ts, metrics

  return iteration
