"""DDPG with Gaussian or adaptive parameter-space noise and start-state buffers, as one compiled program (paper 5.1).

Deterministic actor-critic (Lillicrap et al. 2016) with the paper's settings: actor and critic 3x64
(the action enters the critic at its second layer), Polyak 0.99, lr 1e-3 for both, batch 256,
gamma 0.99, observation normalisation, greedy evaluation. Exploration (`exploration`): Gaussian action
noise of std `action_noise_std`, clipped to [-1, 1], after `warmup_steps` of uniform-random actions
(`warmup_random`), as Stable-Baselines3; or adaptive parameter noise (Plappert et al. 2018, OpenAI
Baselines' settings: initial std 0.2, desired action std 0.2, coefficient 1.01, adaption every 50
updates). The defaults (`config.DDPG`) are the conditioning that learned the sparse FetchReach against
SB3 (docs/ddpg.md): PyTorch's fan-in initialisation, no layer norm, observations clipped to
+-5 and Baselines' HER action penalty ``action_l2 * mean(mu^2)`` in the actor loss, which keeps the
actor off tanh's saturated ends (where every failing seed got stuck: the `action_saturated` metric).

The critic's target is ``y = r + gamma * (1 - terminated) * Q'(s', mu'(s'))`` with `s'` the true final
observation: time limits and buffer horizons are truncations and bootstrap (Pardo et al. 2018); only
terminations cut the bootstrap. Options (`config.DDPG`): TD3's three changes (Fujimoto et al. 2018; on
by default): two critics, the target bootstrapping from the smaller target critic; target policy
smoothing, ``mu'(s')`` plus clipped Gaussian noise; and the actor and both targets stepping only with
every `policy_delay`-th critic step. And target clipping (``clip_target: reward_range``, as Baselines'
HER clips its return): with every reward in [low, high], y is clipped to [min(low, 0), max(high, 0)] /
(1 - gamma), outside of which no value lies (FetchReach's -1/0 rewards: [-100, 0]).

The TD errors ``y - Q(s, a)`` of the visited states are their
priorities in a TD-prioritized flat start buffer (paper 4.3.1), and the TD error of an episode's first
step from a buffered state, computed like the others from the rollout before this iteration's
updates, is written back as that state's new priority (`restarter.feed`: the flat rule's
`refresh_priorities`, `mjx_starts.rules.flat`); the episodic buffer lives in the restarter and needs
nothing from the agent (paper 5.1.1).

**Schedule.** One iteration collects `steps_per_update` steps from each of `num_envs` envs with the
exploring actors, adds them to the replay buffer (a uniform `buffers.flat` FIFO on device), then
takes `updates_per_step` gradient steps once `warmup_steps` training steps have passed and the replay
holds a batch (masked with `jnp.where`, so a vmapped sweep runs one program). A chunk is
`iters_per_chunk` iterations and one greedy evaluation from the original starts.

**Replay by origin** (`origin_share` > 0; beyond the paper). With a start buffer, the episodes begun at
buffered states crowd the original-start ones out of a uniform replay batch (docs/dial.md). Then every
stored transition also carries its episode's `from_buffer` flag, and each batch takes at least
`origin_share` of its rows (and the replay's own share where that is larger) from original-start
transitions, the rest from buffered ones (`mjx_starts.origin_replay`; logged: `batch_original` per
update, `replay_original` per chunk). At 0 (the default) the replay is the uniform FIFO, bit for bit.

**Parameter noise** (`exploration: param`). Each env acts with its own perturbed copy of the actor: the
current weights plus Gaussian noise of the current scale, layer-norm parameters untouched (as
Baselines). The perturbation is resampled at every iteration, i.e. every `steps_per_update` env steps
(Baselines resets it once per rollout cycle when it runs several envs, since their episodes end at
different times); so `steps_per_update` is the length over which exploration stays temporally consistent
(set it to the order of an episode). Every `adapt_every` updates a fresh perturbation is measured on the
update's replay batch, ``d = sqrt(mean((mu(s) - mu~(s))^2))``, and the scale is divided by
`adaption_coef` when ``d > desired_action_std``, multiplied otherwise.

`make(cfg, env)` returns a `DDPG` namespace of pure functions, run by the loop both agents share
(`mjx_starts.loop`), so with PPO's shape: ``init(key, ratio=None) -> TrainState``,
``iterate(state)``, ``chunk(state) -> (state, metrics)``, ``train(key, ratio=None) -> (state, metrics)``;
`jax.vmap(train)` is a seed (and ratio) sweep.
"""

from __future__ import annotations

import functools
from typing import Any, NamedTuple, Optional

import chex
import jax
import jax.flatten_util
import jax.numpy as jnp
import optax

from mjx_starts import buffers, gradients, loop, normalize, origin_replay, restarts, rollout
from mjx_starts.config import Config
from mjx_starts.networks import Actor, Critic


@chex.dataclass(frozen=True)
class TrainState(loop.TrainState):
  """`loop.TrainState` (obs_stats, restarts, start_buffer, key, steps, ratio) and DDPG's own fields."""

  params: Any  # {'actor': ..., 'critic': ...}
  target: Any  # target networks, same structure as params
  actor_opt: Any
  critic_opt: Any
  noise_scale: jax.Array  # adaptive parameter-noise std
  noise_distance: jax.Array  # the last measured action-space distance
  replay: Any  # transitions: obs, action, reward, next_obs, terminated (a buffers.FlatState); with
  # `origin_share` > 0 also from_buffer, in an origin_replay.OriginState
  updates: jax.Array  # gradient steps taken


class DDPG(NamedTuple):
  init: Any
  chunk: Any
  train: Any
  iterate: Any  # iterate(state) -> (state, metrics): `iters_per_chunk` iterations, no evaluation
  learn: Any  # learn(state, key) -> (state, info): one iteration's `updates_per_step` gradient steps
  update: Any  # update(state, key, actor_step=True) -> (learner fields, info): one gradient step
  act: Any  # act(params, obs_stats, obs) -> greedy action
  value: Any  # value(params, obs_stats, obs, action) -> Q(s, a) [B] of the (first) critic, raw observations
  td_target: Any  # td_target(target, reward, terminated, next_obs_normalised, key=None) -> y
  q_values: Any  # q_values(critic_params, obs_normalised, action) -> [num_critics, B]
  polyak: Any  # polyak(target, online) -> target
  perturb: Any  # perturb(actor_params, key, scale) -> actor_params
  action_distance: Any  # action_distance(actor_params, key, scale, obs_normalised) -> d
  adapt_scale: Any  # adapt_scale(scale, d) -> scale
  replay: Any  # buffers.FlatBuffer, or with `origin_share` > 0 an origin_replay.OriginReplay
  steps_per_iter: int
  iters_per_chunk: int
  num_chunks: int


# DDPG without what TD3 and HER added: one critic, no target smoothing, no delay, no target clipping.
TD3_OFF = ("ddpg.twin_critics=false", "ddpg.target_noise=0", "ddpg.policy_delay=1", "ddpg.clip_target=none")

# The DDPG before the SB3-style defaults (adaptive parameter noise on a layer-normed, orthogonally
# initialised actor, no warm-up, no action penalty, the action at the critic's second layer), as config
# overrides: `config.load(path, overrides + PARAM_NOISE_OVERRIDES)`. The tests pin it bit for bit and the
# ablation starts from it.
PARAM_NOISE_OVERRIDES = (
  "ddpg.exploration=param",
  "ddpg.warmup_random=false",
  "ddpg.layer_norm=actor",
  "ddpg.kernel_init=orthogonal",
  "ddpg.action_l2=0",
  "ddpg.obs_clip=10",
  "ddpg.critic_action_layer=1",
) + TD3_OFF


def make(cfg: Config, env) -> DDPG:
  """The DDPG of `cfg.ddpg` on `env`, with `cfg.starts`' start buffer; read top-down: the networks, the
  target and losses, parameter noise, the gradient steps, exploration, one iteration, the loop."""
  d = cfg.ddpg
  restarter = restarts.make(cfg.starts, env, d.num_envs)
  nets = _networks(d, env)
  obs_norm = normalize.make(d.normalize_obs, d.obs_clip, d.obs_std_floor)
  replay = _replay(d)
  rules = _rules(d, nets)
  noise = _param_noise(d, nets.actor)
  update, learn = _learner(d, nets, rules, noise, replay, obs_norm.apply)
  explorer = _explorer(d, nets, noise, obs_norm.apply, env.action_size)
  iteration = _iteration(cfg, restarter, nets, rules, replay, obs_norm, explorer, learn)

  def act(params, stats, obs):
    return nets.actor.apply(params["actor"], obs_norm.apply(stats, obs))

  init_agent, chunk_metrics = _state_fields(d, env, nets, rules, replay)
  evaluated = lambda ts, obs, k: act(ts.params, ts.obs_stats, obs)
  spec = loop.Spec(d.num_envs * d.steps_per_update, TrainState, init_agent, iteration, evaluated, chunk_metrics)
  run = loop.make(cfg, env, restarter, spec)
  return DDPG(
    init=run.init,
    chunk=run.chunk,
    train=run.train,
    iterate=run.iterate,
    learn=learn,
    update=update,
    act=act,
    value=lambda params, stats, obs, a: nets.q(params["critic"], obs_norm.apply(stats, obs), a),
    td_target=rules.td_target,
    q_values=nets.q_all,
    polyak=rules.polyak,
    perturb=noise.perturb,
    action_distance=noise.action_distance,
    adapt_scale=noise.adapt_scale,
    replay=replay,
    steps_per_iter=d.num_envs * d.steps_per_update,
    iters_per_chunk=run.iters_per_chunk,
    num_chunks=run.num_chunks,
  )


def _replay(d):
  """The replay: a uniform FIFO (`buffers.flat`), or with `origin_share` > 0 the replay by origin, which keeps
  at least that share of each batch from transitions of episodes begun at an original start
  (`mjx_starts.origin_replay`)."""
  if d.origin_share > 0:
    return origin_replay.make_origin(d.replay_capacity, d.origin_share)
  return buffers.flat(d.replay_capacity)


def _state_fields(d, env, nets, rules, replay):
  """``(init_agent, chunk_metrics)``: DDPG's own fields of the training state from two keys, and what a chunk
  reports of them."""

  def init_agent(k_actor, k_critic) -> dict:
    params = nets.init(k_actor, k_critic)
    example = {
      "obs": jnp.zeros(env.observation_size),
      "action": jnp.zeros(env.action_size),
      "reward": jnp.zeros(()),
      "next_obs": jnp.zeros(env.observation_size),
      "terminated": jnp.zeros(()),
    }
    if d.origin_share > 0:
      example[origin_replay.ORIGIN_FIELD] = jnp.zeros(())
    return {
      "params": params,
      "target": params,
      "actor_opt": rules.actor_optim.init(params["actor"]),
      "critic_opt": rules.critic_optim.init(params["critic"]),
      "noise_scale": jnp.asarray(d.param_noise_std, jnp.float32),
      "noise_distance": jnp.zeros(()),
      "replay": replay.init(example),
      "updates": jnp.zeros((), jnp.int32),
    }

  def chunk_metrics(ts: TrainState) -> dict:
    """At a chunk's end: the current noise scale and distance (not their chunk means), counters; with
    `origin_share`, the replay's share of original-start transitions."""
    out = {
      "noise_scale": ts.noise_scale,
      "noise_distance": ts.noise_distance,
      "updates": ts.updates,
      "replay_fill": replay.size(ts.replay).astype(jnp.float32),
    }
    if d.origin_share > 0:
      n_original, n_buffered = replay.counts(ts.replay)
      out["replay_original"] = n_original / jnp.maximum(n_original + n_buffered, 1).astype(jnp.float32)
    return out

  return init_agent, chunk_metrics


# --- the networks -----------------------------------------------------------------------------------
class _Nets(NamedTuple):
  actor: Actor
  critic: Critic
  init: Any  # init(k_actor, k_critic) -> {'actor': ..., 'critic': ...}
  q: Any  # q(critic_params, obs, action) -> [B]: the (first) critic, which the actor follows
  q_all: Any  # q_all(critic_params, obs, action) -> [num_critics, B]
  q_target: Any  # q_target(critic_params, obs, action) -> [B]: the value a target bootstraps from


def _networks(d, env) -> _Nets:
  """The actor and one critic, or two (`twin_critics`, TD3): their parameters stacked on a leading axis
  [2, ...], one Adam over both; a target bootstraps from the smaller of the two."""
  actor = Actor(d.hidden, env.action_size, d.layer_norm != "none", d.out_init, d.kernel_init)
  critic = Critic(d.hidden, d.layer_norm == "both", d.out_init, d.kernel_init, d.critic_action_layer)
  obs, action = jnp.zeros((1, env.observation_size)), jnp.zeros((1, env.action_size))

  if not d.twin_critics:
    return _Nets(
      actor=actor,
      critic=critic,
      init=lambda ka, kc: {"actor": actor.init(ka, obs), "critic": critic.init(kc, obs, action)},
      q=critic.apply,
      q_all=lambda p, o, a: critic.apply(p, o, a)[None],
      q_target=critic.apply,
    )
  both = jax.vmap(critic.apply, in_axes=(0, None, None))
  return _Nets(
    actor=actor,
    critic=critic,
    init=lambda ka, kc: {
      "actor": actor.init(ka, obs),
      "critic": jax.vmap(lambda k: critic.init(k, obs, action))(jax.random.split(kc)),
    },
    q=lambda p, o, a: critic.apply(jax.tree.map(lambda x: x[0], p), o, a),
    q_all=both,
    q_target=lambda p, o, a: jnp.min(both(p, o, a), axis=0),
  )


# --- the target, the losses, Polyak averaging -----------------------------------------------------
class _Rules(NamedTuple):
  td_target: Any
  critic_loss: Any
  actor_loss: Any
  polyak: Any
  actor_optim: Any
  critic_optim: Any


def target_bounds(d) -> tuple[float, float]:
  """The values a discounted return can take when every reward lies in `d.reward_range` [low, high]:
  [min(low, 0), max(high, 0)] / (1 - gamma) (an episode may end at any step, so 0 is always reachable)."""
  low, high = d.reward_range
  horizon = 1.0 / (1.0 - d.gamma) if d.gamma < 1 else float("inf")
  return min(low, 0.0) * horizon, max(high, 0.0) * horizon


def td_target(
  target,
  reward,
  terminated,
  next_obs,
  key=None,
  *,
  actor,
  q_target,
  gamma: float,
  target_noise: float = 0.0,
  target_noise_clip: float = 0.5,
  bounds: Optional[tuple] = None,
):
  """The critic's target ``y = r + gamma (1 - terminated) Q'(s', a')`` [B], ``a' = mu'(s')``.

  Args:
    target: the target networks {'actor': ..., 'critic': ...}; `actor` applies the first, ``q_target(critic,
      obs, action) -> [B]`` the second (with twin critics the smaller of the two).
    reward, terminated: [B]; next_obs: [B, obs_size], normalised, the true final one at an episode's end.
    key: given with `target_noise` > 0, ``a' = clip(mu'(s') + clip(eps, +-target_noise_clip), -1, 1)``,
      ``eps ~ N(0, target_noise^2)`` (TD3's target policy smoothing).
    bounds: (low, high) to clip y to (`target_bounds`), or None.
  """
  a_next = actor.apply(target["actor"], next_obs)
  if key is not None and target_noise > 0:
    eps = target_noise * jax.random.normal(key, a_next.shape, a_next.dtype)
    a_next = jnp.clip(a_next + jnp.clip(eps, -target_noise_clip, target_noise_clip), -1.0, 1.0)
  y = reward + gamma * (1.0 - terminated) * q_target(target["critic"], next_obs, a_next)
  return y if bounds is None else jnp.clip(y, *bounds)


def critic_loss(critic_params, obs, action, y, *, critic, q_all=None, l2: float = 0.0):
  """The mean squared TD error of Q(obs [B, obs_size], action [B, action_size]) against y [B] (summed over
  the critics when ``q_all(params, obs, action) -> [num_critics, B]`` is given, as TD3), + `l2` x 0.5 x the
  sum of squares of the critic's hidden kernels (Baselines' `critic_l2_reg`). Returns (loss, Q [B] of the
  first critic)."""
  if q_all is not None:
    qs = q_all(critic_params, obs, action)
    loss, q = jnp.sum(jnp.mean(jnp.square(qs - y), axis=-1)), qs[0]
  else:
    q = critic.apply(critic_params, obs, action)
    loss = jnp.mean(jnp.square(q - y))
  if l2 > 0:
    loss = loss + l2 * sum(0.5 * jnp.sum(jnp.square(w)) for w in critic.hidden_kernels(critic_params))
  return loss, q


def actor_loss(actor_params, critic_params, obs, *, actor, q, action_l2: float = 0.0):
  """``-mean Q(s, mu(s))`` over obs [B, obs_size] of the (first) critic ``q(params, obs, action) -> [B]``, +
  Baselines' HER action penalty ``action_l2 * mean(mu^2)`` (keeps the actor off tanh's saturated ends).
  Returns (loss, mu [B, action_size])."""
  mu = actor.apply(actor_params, obs)
  loss = -jnp.mean(q(critic_params, obs, mu))
  if action_l2 > 0:
    loss = loss + action_l2 * jnp.mean(jnp.square(mu))
  return loss, mu


def polyak_average(target, online, polyak: float):
  """target <- polyak * target + (1 - polyak) * online."""
  return jax.tree.map(lambda t, o: polyak * t + (1.0 - polyak) * o, target, online)


def _rules(d, nets: _Nets) -> _Rules:
  """The target, the losses and Polyak averaging with `d`'s options bound, and the two Adams."""
  bounds = target_bounds(d) if d.clip_target == "reward_range" else None
  return _Rules(
    td_target=functools.partial(
      td_target,
      actor=nets.actor,
      q_target=nets.q_target,
      gamma=d.gamma,
      target_noise=d.target_noise,
      target_noise_clip=d.target_noise_clip,
      bounds=bounds,
    ),
    critic_loss=functools.partial(
      critic_loss, critic=nets.critic, q_all=nets.q_all if d.twin_critics else None, l2=d.critic_l2
    ),
    actor_loss=functools.partial(actor_loss, actor=nets.actor, q=nets.q, action_l2=d.action_l2),
    polyak=functools.partial(polyak_average, polyak=d.polyak),
    actor_optim=optax.adam(d.actor_lr),
    critic_optim=optax.adam(d.critic_lr),
  )


# --- adaptive parameter noise (Plappert et al. 2018) -------------------------------------------------
class _ParamNoise(NamedTuple):
  perturb: Any  # perturb(actor_params, key, scale) -> actor_params
  action_distance: Any  # action_distance(actor_params, key, scale, obs_normalised) -> d
  adapt_scale: Any  # adapt_scale(scale, d) -> scale


def _is_layer_norm(path) -> bool:
  return any("LayerNorm" in str(getattr(k, "key", k)) for k in path)


def _param_noise(d, actor: Actor) -> _ParamNoise:
  def perturb(actor_params, key, scale):
    """The actor's weights plus N(0, scale^2) noise; layer-norm parameters are not perturbed."""
    flat, unravel = jax.flatten_util.ravel_pytree(actor_params)
    mask, _ = jax.flatten_util.ravel_pytree(
      jax.tree_util.tree_map_with_path(
        lambda path, x: jnp.full(x.shape, 0.0 if _is_layer_norm(path) else 1.0, x.dtype), actor_params
      )
    )
    return unravel(flat + scale * mask * jax.random.normal(key, flat.shape, flat.dtype))

  def action_distance(actor_params, key, scale, obs):
    """sqrt(mean((mu(s) - mu~(s))^2)) over a batch of normalised observations, for a fresh perturbation."""
    noisy = perturb(actor_params, key, scale)
    return jnp.sqrt(jnp.mean(jnp.square(actor.apply(actor_params, obs) - actor.apply(noisy, obs))))

  def adapt_scale(scale, distance):
    return jnp.where(distance > d.desired_action_std, scale / d.adaption_coef, scale * d.adaption_coef)

  return _ParamNoise(perturb, action_distance, adapt_scale)


# --- the gradient steps -------------------------------------------------------------------------------
LEARNER = ("params", "target", "actor_opt", "critic_opt", "noise_scale", "noise_distance", "updates")
ACTOR_METRICS = ("actor_loss", "action_abs_mean", "action_saturated")


def _critic_step(rules: _Rules, ts: TrainState, obs, action, y):
  """The critic's gradient step on a batch (normalised obs [B, obs_size], action [B, action_size], targets
  y [B]): (critic params, critic_opt, info)."""
  critic, critic_opt, loss, q = gradients.gradient_step(
    rules.critic_loss, rules.critic_optim, ts.params["critic"], ts.critic_opt, obs, action, y
  )
  return critic, critic_opt, {"critic_loss": loss, "q_mean": q.mean()}


def _actor_step(rules: _Rules, ts: TrainState, critic, obs, actor_step):
  """The actor's gradient step (against the critic before this step's own update, on the same batch) and
  the targets' Polyak step towards the new actor and `critic`: (fields, info). A traced `actor_step` keeps
  them where it is set; elsewhere the actor, its optimizer and the targets stay."""
  actor, actor_opt, loss, mu = gradients.gradient_step(
    rules.actor_loss, rules.actor_optim, ts.params["actor"], ts.actor_opt, ts.params["critic"], obs
  )
  params = {"actor": actor, "critic": critic}
  stepped = dict(params=params, target=rules.polyak(ts.target, params), actor_opt=actor_opt)
  if actor_step is not True:  # a traced flag: the actor's and targets' step taken where it is set
    kept = dict(params={**ts.params, "critic": critic}, target=ts.target, actor_opt=ts.actor_opt)
    stepped = jax.tree.map(lambda n, o: jnp.where(actor_step, n, o), stepped, kept)
  # How saturated the actor is on the replay batch: mean |mu(s)| and the share of |mu| > 0.99.
  info = dict(actor_loss=loss, action_abs_mean=jnp.abs(mu).mean(), action_saturated=(jnp.abs(mu) > 0.99).mean())
  return stepped, info


def _adapt_noise(d, noise: _ParamNoise, ts: TrainState, key, obs, i=None) -> dict:
  """The parameter-noise scale and distance after this update: every `adapt_every`-th update, the action
  distance of a fresh perturbation on the batch's normalised obs moves the scale (Plappert et al. 2018).
  With `i` (the step's index in `learn`'s scan) the distance is computed only where ``i % adapt_every ==
  0``, under a `lax.cond`; Gaussian action noise keeps both as they are."""
  param_noise = d.exploration == "param"
  adapt = (ts.updates % d.adapt_every == 0) & param_noise
  measure = lambda: noise.action_distance(ts.params["actor"], key, ts.noise_scale, obs)
  if not param_noise:  # Gaussian action noise: no perturbation to measure
    dist = ts.noise_distance
  elif i is None:
    dist = measure()
  else:
    dist = jax.lax.cond(i % d.adapt_every == 0, measure, lambda: ts.noise_distance)
  return dict(
    noise_scale=jnp.where(adapt, noise.adapt_scale(ts.noise_scale, dist), ts.noise_scale),
    noise_distance=jnp.where(adapt, dist, ts.noise_distance),
  )


def _learner(d, nets: _Nets, rules: _Rules, noise: _ParamNoise, replay, norm):
  """``(update, learn)``: one gradient step, and ``learn(ts, key) -> (ts, info)``, `updates_per_step` gradient
  steps of the critic(s), the actor and the targets stepping with every `policy_delay`-th (TD3's delayed
  updates; 1: with every one)."""

  def update(ts: TrainState, key, i=None, actor_step: bool = True):
    """One gradient step from a replay batch (a no-op before warmup); returns (learner fields, info).

    The critic's step always; with `actor_step`, also the actor's (its gradient taken against the critic
    before this step's own critic update, both from one batch) and the targets' Polyak step: True or
    False (static), or a traced boolean (both computed, the step kept where it is true). `i`
    (optional, unbatched): the step's index in `learn`'s scan. Given, the action distance (a fresh
    perturbation and two actor passes) is computed only at steps with ``i % adapt_every == 0``, under a
    `lax.cond` that stays a real branch under the seed vmap; elsewhere it is unused anyway."""
    k_batch, k_noise = jax.random.split(key)
    k_smooth = None
    if d.target_noise > 0:
      k_batch, k_smooth = jax.random.split(k_batch)
    batch = replay.sample(ts.replay, k_batch, d.batch_size)[0]
    obs, next_obs = norm(ts.obs_stats, batch["obs"]), norm(ts.obs_stats, batch["next_obs"])
    y = jax.lax.stop_gradient(rules.td_target(ts.target, batch["reward"], batch["terminated"], next_obs, k_smooth))
    critic, critic_opt, info = _critic_step(rules, ts, obs, batch["action"], y)
    new = dict(critic_opt=critic_opt, updates=ts.updates + 1)
    if actor_step is False:
      new.update(params={**ts.params, "critic": critic})
    else:
      stepped, actor_info = _actor_step(rules, ts, critic, obs, actor_step)
      new.update(stepped)
      info.update(actor_info)
    if d.clip_target != "none":
      info["target_mean"] = y.mean()
    if d.origin_share > 0:
      info["batch_original"] = 1.0 - batch[origin_replay.ORIGIN_FIELD].mean()
    new.update(_adapt_noise(d, noise, ts, k_noise, obs, i))
    active = (ts.steps >= d.warmup_steps) & (replay.size(ts.replay) >= d.batch_size)
    old = {k: getattr(ts, k) for k in LEARNER}
    new = jax.tree.map(lambda n, o: jnp.where(active, n, o), {**old, **new}, old)
    info["active"] = active.astype(jnp.float32)
    return new, info

  return update, _learn(d, update)


def _learn(d, update):
  """``learn(ts, key) -> (ts, info)``: `updates_per_step` calls of ``update`` (one gradient step each)."""

  def learn(ts: TrainState, key):
    """`updates_per_step` gradient steps; the replay, statistics and step count stay fixed meanwhile.

    All or none of them are active (`active` depends only on fields fixed here), so `updates` is a
    multiple of `updates_per_step` on entry. When `policy_delay` divides `updates_per_step`, the steps
    run in groups of `policy_delay` with the actor's step in each group's last (no actor work in the
    others); otherwise every step computes the actor's step and keeps it at every `policy_delay`-th
    update. When `updates_per_step` is a multiple of `adapt_every`, the noise adaptions are at the scan
    indices ``i % adapt_every == 0`` (`update` skips the distance elsewhere)."""
    k, n = d.policy_delay, d.updates_per_step
    aligned = n % d.adapt_every == 0
    keys, idx = jax.random.split(key, n), jnp.arange(n)
    learner = {name: getattr(ts, name) for name in LEARNER}

    if n % k:

      def step(learner, x):
        key, i = x
        due = (learner["updates"] + 1) % k == 0
        return update(ts.replace(**learner), key, i if aligned else None, actor_step=due)

      learner, info = jax.lax.scan(step, learner, (keys, idx))
      return ts.replace(**learner), info

    def group(learner, x):
      keys, idx = x
      infos = []
      for j in range(k):
        learner, info = update(ts.replace(**learner), keys[j], idx[j] if aligned else None, actor_step=j == k - 1)
        infos.append(info)
      critic_info = {name: v for name, v in infos[-1].items() if name not in ACTOR_METRICS}
      if k > 1:  # the critic's metrics averaged over the group, the actor's from its one step
        critic_info = jax.tree.map(lambda *v: jnp.mean(jnp.stack(v)), *[{n: i[n] for n in critic_info} for i in infos])
      return learner, {**critic_info, **{n: infos[-1][n] for n in ACTOR_METRICS}}

    xs = (keys.reshape((n // k, k) + keys.shape[1:]), idx.reshape(n // k, k))
    learner, info = jax.lax.scan(group, learner, xs)
    return ts.replace(**learner), info

  return learn


# --- exploration -------------------------------------------------------------------------------------
def _explorer(d, nets: _Nets, noise: _ParamNoise, norm, action_size: int):
  """``explorer(ts, key) -> act(obs, key) -> (action, {})``, the policy of one iteration's rollout: per-env
  perturbed actors (parameter noise, drawn once per iteration) or the actor plus clipped Gaussian action
  noise; with `warmup_random`, uniform actions while fewer than `warmup_steps` steps have passed."""
  actor = nets.actor

  def explorer(ts: TrainState, key):
    stats = ts.obs_stats
    if d.exploration == "param":
      keys = jax.random.split(key, d.num_envs)
      noisy = jax.vmap(lambda k: noise.perturb(ts.params["actor"], k, ts.noise_scale))(keys)
      policy = lambda obs, k: jax.vmap(actor.apply)(noisy, norm(stats, obs))
    else:

      def policy(obs, k):
        mu = actor.apply(ts.params["actor"], norm(stats, obs))
        return jnp.clip(mu + d.action_noise_std * jax.random.normal(k, mu.shape, mu.dtype), -1.0, 1.0)

    if not d.warmup_random:
      return lambda obs, k: (policy(obs, k), {})
    random = ts.steps < d.warmup_steps

    def act(obs, k):
      k_pol, k_uni = jax.random.split(k)
      uniform = jax.random.uniform(k_uni, (obs.shape[0], action_size), obs.dtype, -1.0, 1.0)
      return jnp.where(random, uniform, policy(obs, k_pol)), {}

    return act

  return explorer


# --- one iteration: rollout with the exploring actors, replay insert, updates --------------------------
def _iteration(cfg: Config, restarter, nets: _Nets, rules: _Rules, replay, obs_norm, explorer, learn):
  d = cfg.ddpg
  norm = obs_norm.apply

  def iteration(ts: TrainState, _):
    key, k_noise, k_roll, k_upd = jax.random.split(ts.key, 4)
    stats = ts.obs_stats
    rs, buf, steps, tr = rollout.collect(
      restarter, explorer(ts, k_noise), ts.restarts, ts.start_buffer, ts.steps, ts.ratio, k_roll, d.steps_per_update
    )
    # The bootstrap is cut at terminations, and with `time_limit: terminal` at truncations too.
    cut = tr["terminated"] if d.time_limit == "bootstrap" else jnp.maximum(tr["terminated"], tr["truncated"])
    obs, next_obs = norm(stats, tr["obs"]), norm(stats, tr["next_obs"])
    delta = rules.td_target(ts.target, tr["reward"], cut, next_obs) - nets.q(ts.params["critic"], obs, tr["action"])
    buf, refreshed = restarter.feed(buf, tr, delta)

    flat = lambda x: x.reshape((-1,) + x.shape[2:])
    items = {k: flat(tr[k]) for k in ("obs", "action", "reward", "next_obs")}
    items["terminated"] = flat(cut)
    if d.origin_share > 0:  # the replay by origin: which transitions began at a buffered start
      items[origin_replay.ORIGIN_FIELD] = flat(tr["from_buffer"]).astype(jnp.float32)
    stats = obs_norm.update(stats, tr["obs"])
    ts = ts.replace(replay=replay.add(ts.replay, items), obs_stats=stats, restarts=rs, start_buffer=buf, steps=steps)
    ts, info = learn(ts, k_upd)

    metrics = {k: v.mean() for k, v in info.items()}
    metrics.update(rollout.episode_metrics(tr))
    metrics.update(td_abs_mean=jnp.abs(delta).mean(), noise_scale=ts.noise_scale, noise_distance=ts.noise_distance)
    metrics.update(refreshed)
    return ts.replace(key=key), metrics

  return iteration
