"""Start buffers for Brax's trainers: a drop-in for Brax's `AutoResetWrapper` (paper 4.3).

Brax's ``ppo.train`` and ``sac.train`` take ``wrap_env_fn``; `wrap_env_fn(cfg)` returns one that
builds Brax's own ``VmapWrapper`` and ``EpisodeWrapper`` and, in the place of ``AutoResetWrapper``,
`StartsWrapper`: at every auto-reset, each done env restarts from an original start or from a
start-state buffer of states its device's envs visited, by `cfg.ratio` (the ``starts:`` section,
`restarts.Config`). The restart itself is our agents' (`restarts.Restarter.record` / `restart`: the
same start pools, slots, buffers and snapshots), so the two cannot drift apart::

    from brax.training.agents.ppo import train as ppo
    from mjx_starts import brax_starts, restarts

    wrap = brax_starts.wrap_env_fn(restarts.Config(buffer="flat", ratio=0.25))
    make_policy, params, metrics = ppo.train(env, ..., episode_length=50, wrap_env_fn=wrap)

What the wrapper does, and decides where Brax and the paper leave it open:

- **One buffer per device.** The buffer lives in the env state (``state.info['starts_buffer']``),
  unbatched; under Brax's ``pmap`` each device's envs share their own (`start_after` and `min_fill`
  count that device's env steps and stored states). Slots mode (the default) needs
  ``ratio * envs per device`` to be whole: checked when the reset is traced, with the nearest exact
  values in the error.
- **Feeding.** Flat: every `store_every`-th step, the states acted in (FIFO, uniform sampling).
  Episodic: every finished episode is offered with its return (Eq. 1 by the return, which the wrapper
  sees). A flat *prioritized* buffer needs the agent's TD errors, which a Brax trainer does not hand to
  its env: refused with an error (our own PPO and DDPG have it).
- **Horizons through Brax's step counter.** A buffered start's episode runs for `horizon` steps
  (flat) or ``h = T - t`` (episodic): its ``info['steps']`` starts at ``T - h``, so Brax's
  ``EpisodeWrapper`` cuts it with ``truncation = 1``, which Brax's PPO and SAC treat as a time limit
  (the step is masked from the value targets), not a termination.
- **Original starts** (`originals`): ``"fresh"`` (default) draws them anew from ``env.reset`` (from
  start pools, as our agents do); ``"first"`` is Brax's own rule, the episode's first state again
  (``info['first_pipeline_state']``, ``info['first_obs']``; like Brax, ``info`` is not restored). With
  ``"first"``, ratio 0 and no buffer, training is bit-exact with Brax's own wrapper (tested).
- **Evaluation from the original starts.** Brax wraps its evaluation env with the same function, but
  its ``Evaluator`` resets the env at each evaluation and counts each env's first episode only, which
  begins at a reset: an original start. The metric ``starts_buffered_per_step`` shows it:
  ``eval/episode_starts_buffered_per_step`` is 0 (tested), while in training it is the share of steps
  in episodes from buffered starts (``episode/...`` with ``log_training_metrics=True``);
  ``starts_fill_per_step`` is the buffer's fill. For envs with a ``success`` metric, ``success_at_end``
  is its value at an episode's last step, so Brax's per-episode sum of it
  (``eval/episode_success_at_end``) is the share of episodes that end in success, as our own
  evaluation reports it (Brax's ``eval/episode_success`` sums ``success`` over the episode's steps).
- **Resets during training.** Brax PPO's ``num_resets_per_eval > 0`` resets the training envs between
  epochs through ``env.reset``, which would start an empty buffer each time: a reset traced inside
  Brax's ``pmap`` after a step was traced there is refused (``refuse_late_reset=False`` allows it,
  buffers emptied). Brax's evaluation resets run under ``jit``, not ``pmap``, and are not affected.
  Not caught: ``use_pmap_on_reset=False`` on one device (the resets then run under ``jit``).
- Not supported, with an error: ``action_repeat != 1`` and ``randomization_fn`` (a restored start
  would need its own randomized model).

Brax 0.14 calls ``jax.device_put_replicated``, which JAX 0.10 removed; importing `envs` or `mjx_starts`
installs a replacement that places one copy per device (`envs.brax_compat`).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from brax.envs.base import State, Wrapper
from brax.envs.wrappers import training as brax_training

from mjx_starts import restarts, rules

ORIGINALS = ("fresh", "first")
_OURS_INFO = ("starts", "starts_buffer", "starts_steps", "starts_next_steps")
_BRAX_AXIS = "i"  # brax.training.agents.{ppo,sac}.train._PMAP_AXIS_NAME
_OURS_METRICS = ("starts_buffered_per_step", "starts_fill_per_step", "success_at_end")


def check(cfg: restarts.Config, originals: str = "fresh") -> None:
  """Raise a `ValueError` naming the field if the wrapper cannot realise `cfg` and `originals`."""
  if not isinstance(cfg, restarts.Config):
    raise ValueError(f"starts: got {type(cfg).__name__}; allowed: a mjx_starts.restarts.Config")
  refusal = rules.get(cfg.buffer).refusal(cfg)
  if refusal is not None:
    raise ValueError(refusal)
  if originals not in ORIGINALS:
    raise ValueError(f"originals: got {originals!r}; allowed: {', '.join(ORIGINALS)}")


def wrap_env_fn(cfg: restarts.Config, originals: str = "fresh", refuse_late_reset: bool = True):
  """A ``wrap_env_fn`` for Brax's ``ppo.train`` / ``sac.train``: Brax's ``VmapWrapper`` and
  ``EpisodeWrapper``, then `StartsWrapper` with `cfg` in the place of ``AutoResetWrapper``."""
  check(cfg, originals)

  def wrap(env, episode_length: int = 1000, action_repeat: int = 1, randomization_fn=None):
    if action_repeat != 1:
      raise ValueError(f"action_repeat: got {action_repeat}; allowed: 1 (with start buffers)")
    if randomization_fn is not None:
      raise ValueError("randomization_fn: got a function; allowed: None (with start buffers)")
    inner = brax_training.EpisodeWrapper(brax_training.VmapWrapper(env), episode_length, action_repeat)
    return StartsWrapper(inner, cfg, episode_length, originals, refuse_late_reset)

  return wrap


def _in_brax_pmap() -> bool:
  """Whether this is traced inside the ``pmap`` of Brax's trainers (their axis name is ``'i'``)."""
  try:
    jax.lax.axis_size(_BRAX_AXIS)
  except NameError:
    return False
  return True


class StartsWrapper(Wrapper):
  """Auto-resets a batched, episode-wrapped Brax env [N] from original or buffered starts.

  `env` is Brax's ``EpisodeWrapper`` over a batched env (it counts ``info['steps']`` and sets
  ``truncation``); `episode_length` is its time limit T.
  """

  def __init__(
    self, env, cfg: restarts.Config, episode_length: int, originals: str = "fresh", refuse_late_reset: bool = True
  ):
    check(cfg, originals)
    super().__init__(env)
    # Brax's trainers feed no rollout: the learnability rule ranks its draw at every step (rules/learnability.py)
    cfg = dataclasses.replace(cfg, learn_rescore="step")
    self.cfg, self.T, self.originals, self.refuse_late_reset = cfg, int(episode_length), originals, refuse_late_reset
    raw = jax.eval_shape(self.unwrapped.reset, jax.random.PRNGKey(0))
    self._raw_info, self._raw_metrics = tuple(raw.info), tuple(raw.metrics)
    self._restarters = {}
    self._stepped = False

  def restarter(self, num_envs: int) -> restarts.Restarter:
    """The `restarts.Restarter` (its rule and buffer) of `num_envs` envs, the envs on one device."""
    if num_envs not in self._restarters:
      if self.cfg.mode == "slots":
        try:
          restarts.buffered_slots(self.cfg.ratio, num_envs, envs_key="envs per device")
        except ValueError as e:
          raise ValueError(f"starts.ratio: {e}") from None
      self._restarters[num_envs] = restarts.make(self.cfg, self.unwrapped, num_envs, episode_length=self.T)
    return self._restarters[num_envs]

  def _raw(self, state: State) -> State:
    """The env's own view of a wrapped state: its `info` and `metrics` keys only (what a snapshot stores)."""
    return state.replace(
      info={k: state.info[k] for k in self._raw_info}, metrics={k: state.metrics[k] for k in self._raw_metrics}
    )

  def reset(self, rng: jax.Array) -> State:
    if self._stepped and self.refuse_late_reset and _in_brax_pmap():
      raise ValueError(
        "StartsWrapper.reset: a reset of envs that have stepped would empty the start buffer (Brax PPO's "
        "num_resets_per_eval > 0 does this); allowed: num_resets_per_eval 0, or wrap_env_fn(..., "
        "refuse_late_reset=False) to accept an empty buffer after each reset"
      )
    state = self.env.reset(rng)
    n = rng.shape[0]
    restarter = self.restarter(n)
    k_pool, k_book = jax.random.split(jax.random.fold_in(rng[0], 0x57A27))
    info = dict(state.info)
    info["starts"] = restarter.init_from(None, k_pool, k_book)
    row = jax.tree.map(lambda x: x[0], self._raw(state))
    info["starts_buffer"] = restarter.init_buffer(env_state=row)
    info["starts_steps"] = jnp.zeros((), jnp.int32)
    info["starts_next_steps"] = jnp.zeros(n, jnp.float32)
    if self.originals == "first":
      info["first_pipeline_state"], info["first_obs"] = state.pipeline_state, state.obs
    zero = {k: jnp.zeros(n, jnp.float32) for k in self._metric_names()}
    info["episode_metrics"] = {**info["episode_metrics"], **zero}
    return state.replace(info=info, metrics={**state.metrics, **zero})

  def _metric_names(self):
    return _OURS_METRICS if "success" in self._raw_metrics else _OURS_METRICS[:2]

  def step(self, state: State, action: jax.Array) -> State:
    self._stepped = self._stepped or _in_brax_pmap()
    info = dict(state.info)
    book, buf, count, next_steps = (info.pop(k) for k in _OURS_INFO)
    metrics = {k: v for k, v in state.metrics.items() if k not in _OURS_METRICS}
    restarter = self.restarter(book.t.shape[0])
    # As Brax's AutoResetWrapper: the step counter of an env that was done starts its new episode now.
    info["steps"] = jnp.where(state.done > 0, next_steps, info["steps"])
    state = state.replace(info=info, metrics=metrics, done=jnp.zeros_like(state.done))
    pre = self._raw(state)
    nstate = self.env.step(state, action)
    done = nstate.done > 0

    buf = restarter.rule.feed_step(buf, pre, book.t, count)
    buffered = book.from_buffer.astype(jnp.float32)  # of the episode this step belongs to
    book, buf = restarter.record(book, pre, nstate.reward, done, buf, nstate.metrics.get("success"))
    count = count + book.t.shape[0]
    book, starts = restarter.restart(book, done, buf, self.cfg.ratio, count)

    # What a done env restarts with: the start's simulator state, observation and env info.
    start = {"pipeline_state": starts.env.pipeline_state, "obs": starts.env.obs}
    start["info"] = {k: starts.env.info[k] for k in self._raw_info}
    current = {"pipeline_state": nstate.pipeline_state, "obs": nstate.obs}
    current["info"] = {k: nstate.info[k] for k in self._raw_info}
    if self.originals == "first":  # Brax's rule for original starts: the first state again, info kept
      first = {"pipeline_state": info["first_pipeline_state"], "obs": info["first_obs"], "info": current["info"]}
      start = restarts.merge(starts.from_buffer, start, first)
    new = restarts.merge(done, start, current)
    info = {**nstate.info, **new["info"]}
    size = restarter.rule.size(buf).astype(jnp.float32) if restarter.rule.has_buffer else 0.0
    fill = jnp.broadcast_to(size, buffered.shape)
    ours = {"starts_buffered_per_step": buffered, "starts_fill_per_step": fill}
    if "success" in self._raw_metrics:  # an episode's sum of it is 1 when its last step succeeded
      ours["success_at_end"] = nstate.metrics["success"] * done
    prev_done = state.info["episode_done"]
    episode = dict(info["episode_metrics"])
    for k, v in ours.items():
      episode[k] = state.info["episode_metrics"][k] * (1 - prev_done) + v
    info.update(
      episode_metrics=episode,
      starts=book,
      starts_buffer=buf,
      starts_steps=count,
      starts_next_steps=jnp.where(done, (self.T - starts.horizon).astype(jnp.float32), next_steps),
    )
    return nstate.replace(
      pipeline_state=new["pipeline_state"],
      obs=new["obs"],
      info=info,
      metrics={**nstate.metrics, **ours},
    )
