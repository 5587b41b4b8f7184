"""DDPG: the critic target, Polyak averaging, parameter noise, replay sampling, learning, seed sweeps."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import tiny
from tiny import DDPG as TINY

import envs
from mjx_starts import config, ddpg, networks

# The DDPG before the SB3-style defaults: what the parameter-noise tests exercise.
PARAM_NOISE = ddpg.PARAM_NOISE_OVERRIDES


@pytest.fixture(scope="module")
def algo():
  cfg = config.load(None, TINY + PARAM_NOISE)
  return ddpg.make(cfg, envs.make(cfg.env))


@pytest.fixture(scope="module")
def nets():
  """Actor and critic params as `algo.init` makes them (without building envs and buffers)."""
  obs, act = jnp.zeros((1, 6)), jnp.zeros((1, 2))
  return {
    "actor": ddpg.Actor((32, 32, 32), 2).init(jax.random.PRNGKey(0), obs),
    "critic": ddpg.Critic((32, 32, 32)).init(jax.random.PRNGKey(1), obs, act),
  }


def _constant_critic(params, c):
  """Critic params whose output is `c` everywhere: zero weights, output bias c."""
  zero = jax.tree.map(jnp.zeros_like, params)
  out = zero["params"]["MLP_0"]["Dense_2"]
  out = {**out, "bias": jnp.full_like(out["bias"], c)}
  return {"params": {**zero["params"], "MLP_0": {**zero["params"]["MLP_0"], "Dense_2": out}}}


def test_critic_target_cuts_terminations_and_bootstraps_truncations(algo, nets):
  target = {"actor": nets["actor"], "critic": _constant_critic(nets["critic"], 5.0)}
  # Three transitions: a plain step, a truncation (time limit: terminated 0), a termination.
  reward = jnp.array([1.0, 2.0, 3.0])
  terminated = jnp.array([0.0, 0.0, 1.0])
  next_obs = jax.random.normal(jax.random.PRNGKey(1), (3, 6))
  y = algo.td_target(target, reward, terminated, next_obs)
  np.testing.assert_allclose(y, [1 + 0.99 * 5, 2 + 0.99 * 5, 3.0], rtol=1e-6)
  # With real nets, the bootstrap is Q'(s', mu'(s')) of the next observation given.
  y = algo.td_target(nets, reward, terminated, next_obs)
  a = ddpg.Actor((32, 32, 32), 2).apply(nets["actor"], next_obs)
  q = ddpg.Critic((32, 32, 32)).apply(nets["critic"], next_obs, a)
  np.testing.assert_allclose(y, reward + 0.99 * (1 - terminated) * q, rtol=1e-6)
  assert float(y[1]) != 2.0 and float(y[2]) == 3.0


def test_polyak_update_is_exact(algo):
  t = {"w": jnp.array([0.0, 1.0, -2.0], jnp.float32)}
  o = {"w": jnp.array([1.0, 1.0, 2.0], jnp.float32)}
  new = algo.polyak(t, o)
  expected = np.float32(0.99) * np.asarray(t["w"]) + np.float32(1.0 - 0.99) * np.asarray(o["w"])
  np.testing.assert_array_equal(new["w"], expected)
  np.testing.assert_allclose(new["w"], [0.01, 1.0, -1.96], rtol=1e-6)


def test_perturbation_leaves_layer_norm_alone(algo, nets):
  actor = nets["actor"]
  noisy = algo.perturb(actor, jax.random.PRNGKey(3), 0.2)
  moved = []
  for (path, a), b in zip(jax.tree_util.tree_flatten_with_path(actor)[0], jax.tree.leaves(noisy)):
    name = jax.tree_util.keystr(path)
    if "LayerNorm" in name:
      np.testing.assert_array_equal(a, b, err_msg=name)
    else:
      assert np.all(np.asarray(a) != np.asarray(b)), name
      moved.append((np.asarray(b) - np.asarray(a)).ravel())
  assert np.std(np.concatenate(moved)) == pytest.approx(0.2, rel=0.05)
  for a, b in zip(jax.tree.leaves(actor), jax.tree.leaves(algo.perturb(actor, jax.random.PRNGKey(3), 0.0))):
    np.testing.assert_array_equal(a, b)


def test_noise_adaption_moves_the_scale_towards_the_desired_distance(algo, nets):
  assert float(algo.adapt_scale(0.2, 0.5)) == pytest.approx(0.2 / 1.01)  # too far: shrink
  assert float(algo.adapt_scale(0.2, 0.05)) == pytest.approx(0.2 * 1.01)  # too close: grow
  actor = nets["actor"]
  obs = jax.random.normal(jax.random.PRNGKey(1), (256, 6))

  @jax.jit
  def adapt_many(scale, key):
    def body(s, k):
      return algo.adapt_scale(s, algo.action_distance(actor, k, s, obs)), s

    return jax.lax.scan(body, scale, jax.random.split(key, 400))

  for start in (2.0, 1e-3):
    end, path = adapt_many(jnp.float32(start), jax.random.PRNGKey(2))
    trend = np.diff(np.asarray(path))
    assert (trend < 0).mean() > 0.9 if start > 1 else (trend > 0).mean() > 0.9
    d = float(algo.action_distance(actor, jax.random.PRNGKey(9), end, obs))
    assert 0.05 < d < 0.8, (start, float(end), d)


def test_replay_sampling_never_returns_unwritten_slots(algo):
  item = {
    "obs": jnp.zeros(6),
    "action": jnp.zeros(2),
    "reward": jnp.zeros(()),
    "next_obs": jnp.zeros(6),
    "terminated": jnp.zeros(()),
  }
  rb = algo.replay
  add, sample = jax.jit(rb.add), jax.jit(rb.sample, static_argnums=2)
  for n_added, size in ((5, 5), (9_000, 1_000), (12_000, 1_000)):  # partly filled, nearly full, wrapped
    state = rb.init(item)
    written = np.arange(1, n_added + 1, dtype=np.float32)
    for chunk in written.reshape(-1, size):
      batch = jax.tree.map(lambda x: jnp.zeros((size,) + x.shape), item)
      state = add(state, {**batch, "reward": jnp.asarray(chunk)})
    items, idx, _ = sample(state, jax.random.PRNGKey(n_added), 4096)
    live = set(written[-10_000:].tolist())  # capacity 10,000: the oldest were overwritten
    assert set(np.asarray(items["reward"]).tolist()) <= live
    assert np.all(np.asarray(idx) < min(n_added, 10_000))


# --- whole runs -------------------------------------------------------------------------------------
LEARN = (
  "total_steps=16000",
  "eval.every=4000",
  "eval.episodes=16",
  "ddpg.updates_per_step=20",
  "ddpg.replay_capacity=20000",
)
SHORT = (
  "total_steps=400",
  "eval.every=200",
  "eval.episodes=2",
  "ddpg.warmup_steps=0",
  "ddpg.batch_size=32",
  "ddpg.adapt_every=5",
)


def _algo(extra):
  cfg = config.load(None, TINY + extra)
  return ddpg.make(cfg, envs.make(cfg.env))


@pytest.mark.slow  # end-to-end: CI runs it (make test-all), make test does not
def test_tiny_run_improves_its_greedy_return():
  ts, m = jax.jit(_algo(LEARN).train)(jax.random.PRNGKey(0))
  ret = np.asarray(m["eval_return"])
  # The initial actor (actions ~0) scores about -30 on PointMass; 4 seeds reached -16..-20 by 16k steps.
  assert ret[-1] > -24 and ret[-1] > ret[0] + 3, ret
  assert int(ts.updates) > 0 and np.all(np.asarray(m["active"])[1:] == 1.0)
  assert np.all(np.isfinite(np.asarray(m["critic_loss"])))


@pytest.mark.slow  # end-to-end: CI runs it (make test-all), make test does not
def test_vmapped_seeds_equal_single_runs():
  """`jax.vmap(train)` over 2 seeds equals `train` per seed, up to float reassociation.

  Batched and unbatched matmuls on XLA:CPU differ by ~1e-7 per iteration; training (and discrete
  events such as terminations) amplifies that, so the run is short (100 updates) and the tolerance
  1e-4 relative; counters and integer state must match exactly.
  """
  algo = _algo(SHORT)
  keys = jnp.stack([jax.random.PRNGKey(0), jax.random.PRNGKey(1)])
  swept_ts, swept_m = jax.jit(jax.vmap(algo.train))(keys)
  single = jax.jit(algo.train)
  for i, key in enumerate(keys):
    ts, m = single(key)
    assert int(ts.updates) == int(swept_ts.updates[i]) == 100
    for k in m:
      np.testing.assert_allclose(np.asarray(swept_m[k])[i], m[k], rtol=1e-4, atol=1e-5, err_msg=k)
    for a, b in zip(jax.tree.leaves(swept_ts), jax.tree.leaves(ts)):
      a = np.asarray(a)[i]
      if a.dtype.kind == "f":
        np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-5)
      else:
        np.testing.assert_array_equal(a, b)


@pytest.mark.slow  # end-to-end: CI runs it (make test-all), make test does not
def test_resume_restores_replay_noise_and_start_buffer_exactly(tmp_path):
  """2 chunks, stop, resume 2 chunks == 4 chunks straight: replay, noise scale, start buffer, RNG."""
  import json

  from mjx_starts import runner

  base = (
    tiny.DDPG_SMALL
    + (
      "eval.every=200",
      "starts.buffer=flat",
      "starts.ratio=0.25",
      "starts.horizon=4",
      "starts.capacity=64",
      "starts.prioritized=true",
    )
    + PARAM_NOISE
  )
  resumed = config.load(None, base + ("name=resumed",))
  runner.run(resumed, str(tmp_path), max_chunks=2, progress=False)
  runner.run(resumed, str(tmp_path), resume=True, max_chunks=2, progress=False)
  runner.run(config.load(None, base + ("name=straight",)), str(tmp_path), progress=False)
  rows = {n: [json.loads(l) for l in open(tmp_path / n / "metrics.jsonl")] for n in ("resumed", "straight")}
  assert [r["chunk"] for r in rows["resumed"]] == [1, 2, 3, 4]
  assert rows["resumed"] == rows["straight"]
  assert sum(r["priority_refreshes"] for r in rows["straight"]) > 0  # first-step TD errors written back
  assert rows["straight"][-1]["noise_scale"] != rows["straight"][0]["noise_scale"]


# --- Baselines' conditioning as settings -----------------------------------------------------------
def test_output_init_sets_the_initial_q_and_action_scale():
  """`out_init: uniform` (Lillicrap's +-3e-3) starts Q and mu near 0; the orthogonal default gives Q std ~0.5."""
  obs = jax.random.normal(jax.random.PRNGKey(0), (1024, 13))
  act = jax.random.uniform(jax.random.PRNGKey(1), (1024, 4), minval=-1.0, maxval=1.0)
  q_std, mu_abs = {}, {}
  for init in ("default", "uniform"):
    critic, actor = ddpg.Critic((64, 64, 64), out_init=init), ddpg.Actor((64, 64, 64), 4, out_init=init)

    @jax.jit
    @jax.vmap
    def scales(key):  # one compiled program for the 4 seeds (eager flax init is slow op by op)
      q = critic.apply(critic.init(key, obs, act), obs, act)
      return jnp.std(q), jnp.abs(actor.apply(actor.init(key, obs), obs)).mean()

    stds, mus = scales(jax.vmap(jax.random.PRNGKey)(jnp.arange(4)))
    q_std[init], mu_abs[init] = float(stds.mean()), float(mus.mean())
  assert q_std["default"] > 0.2 and q_std["uniform"] < 0.02, q_std
  assert mu_abs["uniform"] < 0.01, mu_abs


def test_layer_norm_setting_places_layer_norms():
  obs, act = jnp.zeros((1, 6)), jnp.zeros((1, 2))
  for where, in_actor, in_critic in (("none", 0, 0), ("actor", 3, 0), ("both", 3, 3)):
    cfg = config.load(None, TINY + (f"ddpg.layer_norm={where}",))
    a = ddpg.Actor(cfg.ddpg.hidden, 2, layer_norm=where != "none").init(jax.random.PRNGKey(0), obs)
    c = ddpg.Critic(cfg.ddpg.hidden, layer_norm=where == "both").init(jax.random.PRNGKey(0), obs, act)
    count = lambda p: sum(
      "LayerNorm" in jax.tree_util.keystr(k) and "scale" in jax.tree_util.keystr(k)
      for k, _ in jax.tree_util.tree_flatten_with_path(p)[0]
    )
    assert (count(a), count(c)) == (in_actor, in_critic), where


@pytest.mark.slow  # two DDPG programs compile (~40 s): CI runs it (make test-all), make test does not
def test_time_limit_terminal_cuts_the_bootstrap_at_truncations_and_bootstrap_does_not():
  """Replay `terminated` flags: every finished episode under `terminal`, only terminations under
  `bootstrap` (PointMass truncates at 50 steps and terminates when it leaves the arena)."""
  counts = {}
  for mode in ("bootstrap", "terminal"):
    cfg = config.load(None, TINY + (f"ddpg.time_limit={mode}", "ddpg.steps_per_update=100", "ddpg.updates_per_step=1"))
    algo = ddpg.make(cfg, envs.make(cfg.env))
    ts, m = jax.jit(lambda k: algo.iterate(algo.init(k)))(jax.random.PRNGKey(0))  # eager init: ~700 compiles
    flags = np.asarray(ts.replay.items["terminated"])[: int(ts.replay.count)]
    episodes = float(np.sum(m["train_episodes"]))
    counts[mode] = (flags.sum(), episodes)
  term, episodes = counts["terminal"]
  assert episodes >= 8 and term == episodes, counts  # every episode end is cut
  boot, episodes_b = counts["bootstrap"]
  assert episodes_b == episodes and boot < episodes, counts  # truncations bootstrap


@pytest.mark.slow  # a DDPG program of its own compiles (~18 s): CI runs it (make test-all), make test does not
def test_gaussian_exploration_is_clipped_mean_plus_noise_and_uniform_in_warmup():
  """The rollout's actions: uniform in [-1, 1] during a `warmup_random` warm-up, then mu(s) + N(0, 0.2^2)
  clipped; the noise scale is not adapted."""
  extra = (
    "ddpg.exploration=gaussian",
    "ddpg.warmup_random=true",
    "ddpg.warmup_steps=400",
    "ddpg.steps_per_update=100",
    "ddpg.updates_per_step=1",
  )
  cfg = config.load(None, TINY + extra)
  algo = ddpg.make(cfg, envs.make(cfg.env))
  ts0 = jax.jit(algo.init)(jax.random.PRNGKey(0))  # eagerly, MJX's reset is ~700 op-by-op compiles
  ts1, _ = jax.jit(algo.iterate)(ts0)  # iterations at 0, 400, ... steps: the first is all warm-up
  acts = np.asarray(ts1.replay.items["action"])
  warm, after = acts[:400], acts[400 : int(ts1.replay.count)]
  assert np.abs(warm).max() <= 1.0 and np.std(warm) == pytest.approx(1 / np.sqrt(3), rel=0.05)
  assert np.abs(warm).mean() > 0.45  # uniform, not mu(s) (~0 at the start) plus noise
  assert 0.1 < np.std(after) < 0.35 and np.abs(after).max() <= 1.0
  assert float(ts1.noise_scale) == pytest.approx(0.2)


@pytest.mark.slow  # end-to-end: CI runs it (make test-all), make test does not
def test_fetch_reach_learns_with_the_paper_config_and_not_with_the_earlier_parameter_noise():
  """Within 24k steps on FetchReach, the Figure 2 DDPG config without TD3's changes and the clip (`TD3_OFF`:
  the config as measured here) reaches 100 % greedy success in one of two seeds (0.3 and 1.0 measured) and
  the earlier DDPG (Baselines' parameter noise on an orthogonal,
  layer-normed actor) at most 20 % in either (0/3 seeds learned it in 88k steps, benchmarks/README.md
  "DDPG ablation")."""
  import os

  path = os.path.join(os.path.dirname(__file__), "..", "configs", "paper", "fig2_fetch_reach_ddpg_baseline.yaml")
  keys = jnp.stack([jax.random.PRNGKey(1), jax.random.PRNGKey(2)])
  best = {}
  paper = ddpg.TD3_OFF + ("ddpg.critic_action_layer=1",)  # as measured: the action at the critic's second layer
  for name, extra in (("paper", paper), ("earlier", PARAM_NOISE)):
    cfg = config.load(path, ("total_steps=24000", "eval.episodes=10") + extra)
    algo = ddpg.make(cfg, envs.make(cfg.env))
    _, m = jax.jit(jax.vmap(algo.train))(keys)
    best[name] = np.asarray(m["eval_success"]).max(axis=1)
  assert best["paper"].max() >= 0.8 and best["paper"].mean() >= 0.5 and np.all(best["earlier"] <= 0.2), best


# --- target clipping and TD3's three changes ----------------------------------------------------------
# A tiny TD3 (twin critics, target smoothing, an actor and targets that step every 3rd of 6 gradient steps),
# targets clipped to what rewards in [-10, 0] allow; one iteration per chunk, so `iterate` is one iteration.
TD3_TINY = TINY + (
  "ddpg.hidden=[8,8,8]",
  "ddpg.batch_size=16",
  "ddpg.warmup_steps=0",
  "ddpg.updates_per_step=6",
  "eval.every=40",
  "ddpg.twin_critics=true",
  "ddpg.target_noise=0.2",
  "ddpg.policy_delay=3",
  "ddpg.clip_target=reward_range",
  "ddpg.reward_range=[-10, 0]",
)


def _with_output_bias(critic_params, hidden, c):
  """`critic_params` with every weight zero and the output bias `c`: Q = c everywhere."""
  zero = jax.tree.map(jnp.zeros_like, critic_params)
  out = networks.layer_name(len(hidden) - 1)  # the critic's MLP over the layers after the action joins
  mlp = zero["params"]["MLP_0"]
  return {"params": {**zero["params"], "MLP_0": {**mlp, out: {**mlp[out], "bias": jnp.full_like(mlp[out]["bias"], c)}}}}


def test_clipped_targets_never_leave_the_range_the_rewards_allow(nets):
  # One critic (the `nets` fixture's), so the clip is all that differs from the unclipped DDPG below.
  cfg = config.load(None, TINY + ddpg.TD3_OFF + ("ddpg.clip_target=reward_range", "ddpg.reward_range=[-1, 0]"))
  algo = ddpg.make(cfg, envs.make(cfg.env))
  low, high = ddpg.target_bounds(cfg.ddpg)
  assert (low, high) == (pytest.approx(-100.0), 0.0)
  reward = jnp.array([-1.0, 0.0, -1.0, 0.0])
  terminated = jnp.zeros(4)
  next_obs = jax.random.normal(jax.random.PRNGKey(1), (4, 6))
  for c, expect in ((50.0, [0.0, 0.0, 0.0, 0.0]), (-500.0, [low] * 4), (-3.0, [-1 - 2.97, -2.97, -1 - 2.97, -2.97])):
    target = {"actor": nets["actor"], "critic": _with_output_bias(nets["critic"], (32, 32, 32), c)}
    np.testing.assert_allclose(algo.td_target(target, reward, terminated, next_obs), expect, rtol=1e-6)
  # Critics far out of range either way: every target inside [low, high], and the unclipped DDPG's are not.
  unclipped = _algo(ddpg.TD3_OFF)
  big = jax.random.normal(jax.random.PRNGKey(2), (512, 6)) * 3
  r = -jnp.round(jax.random.uniform(jax.random.PRNGKey(3), (512,)))
  out = networks.layer_name(2)
  for scale in (300.0, -300.0):  # Q x 300: values of +-100s
    mlp = nets["critic"]["params"]["MLP_0"]
    critic = {
      "params": {**nets["critic"]["params"], "MLP_0": {**mlp, out: jax.tree.map(lambda w: w * scale, mlp[out])}}
    }
    target = {"actor": nets["actor"], "critic": critic}
    y, y_raw = algo.td_target(target, r, jnp.zeros(512), big), unclipped.td_target(target, r, jnp.zeros(512), big)
    assert float(y.min()) >= np.float32(low) and float(y.max()) <= high  # float32 targets, float32 bounds
    assert float(y_raw.min()) < low or float(y_raw.max()) > high  # the clip was needed
    inside = (y_raw >= low) & (y_raw <= high)
    np.testing.assert_array_equal(np.asarray(y)[np.asarray(inside)], np.asarray(y_raw)[np.asarray(inside)])


@pytest.fixture(scope="module")
def td3():
  """The tiny TD3 and its state after one iteration (40 env steps, 6 gradient steps, 2 of them the actor's)."""
  algo = _algo(TD3_TINY)
  return algo, jax.jit(lambda k: algo.iterate(algo.init(k))[0])(jax.random.PRNGKey(0))


def test_twin_critics_bootstrap_from_the_smaller_one(td3):
  algo, ts = td3
  critics = ts.params["critic"]
  assert all(w.shape[0] == 2 for w in jax.tree.leaves(critics))  # two critics, stacked
  assert any(np.any(np.asarray(w[0]) != np.asarray(w[1])) for w in jax.tree.leaves(critics))  # drawn apart
  reward, terminated = jnp.array([-1.0, -2.0, 0.0]), jnp.array([0.0, 0.0, 1.0])
  next_obs = jax.random.normal(jax.random.PRNGKey(1), (3, 6))
  for c0, c1 in ((-3.0, -7.0), (-7.0, -3.0)):
    const = jax.tree.map(
      lambda *w: jnp.stack(w),
      *(_with_output_bias(jax.tree.map(lambda x: x[i], critics), (8, 8, 8), c) for i, c in ((0, c0), (1, c1))),
    )
    y = algo.td_target({"actor": ts.params["actor"], "critic": const}, reward, terminated, next_obs)
    np.testing.assert_allclose(y, [-1 + 0.99 * -7, -2 + 0.99 * -7, 0.0], rtol=1e-6)
  # Real critics: the target is r + gamma min(Q1', Q2') at mu'(s'), and the two disagree.
  a = ddpg.Actor((8, 8, 8), 2, layer_norm=False, kernel_init="fan_in_uniform").apply(ts.target["actor"], next_obs)
  qs = algo.q_values(ts.target["critic"], next_obs, a)
  assert qs.shape == (2, 3) and np.all(np.asarray(qs[0]) != np.asarray(qs[1]))
  y = algo.td_target(ts.target, reward, terminated, next_obs)
  np.testing.assert_allclose(y, np.clip(reward + 0.99 * (1 - terminated) * qs.min(axis=0), -1000, 0), rtol=1e-6)


def test_delayed_actor_steps_every_third_update_and_is_bit_identical_between(td3):
  algo, ts = td3
  adam_count = lambda opt: int(opt[0].count)
  assert int(ts.updates) == 6 and adam_count(ts.critic_opt) == 6 and adam_count(ts.actor_opt) == 2
  step = jax.jit(algo.update, static_argnames="actor_step")
  key = jax.random.PRNGKey(5)
  critic_only, _ = step(ts, key, actor_step=False)
  for name in ("target", "actor_opt"):
    for a, b in zip(jax.tree.leaves(critic_only[name]), jax.tree.leaves(getattr(ts, name))):
      np.testing.assert_array_equal(a, b, err_msg=name)
  for a, b in zip(jax.tree.leaves(critic_only["params"]["actor"]), jax.tree.leaves(ts.params["actor"])):
    np.testing.assert_array_equal(a, b)
  assert all(
    np.any(np.asarray(a) != np.asarray(b))
    for a, b in zip(*map(jax.tree.leaves, (critic_only["params"]["critic"], ts.params["critic"])))
  )
  both, _ = step(ts, key, actor_step=True)
  assert adam_count(both["actor_opt"]) == 3
  for name, new, old in (("actor", both["params"]["actor"], ts.params["actor"]), ("target", both["target"], ts.target)):
    assert all(np.any(np.asarray(a) != np.asarray(b)) for a, b in zip(jax.tree.leaves(new), jax.tree.leaves(old))), name
  # `learn`'s 6 steps are update, update, update+actor, update, update, update+actor with its keys.
  learned, _ = jax.jit(algo.learn)(ts, key)
  manual = ts
  for j, k in enumerate(jax.random.split(key, 6)):
    manual = manual.replace(**step(manual, k, actor_step=j % 3 == 2)[0])
  assert adam_count(learned.actor_opt) == 4 and int(learned.updates) == 12
  for a, b in zip(jax.tree.leaves(learned.params), jax.tree.leaves(manual.params)):
    np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)
  # 4 steps a call, a delay of 3 that does not divide them: the actor steps at updates 9, 12, 15, 18, ...
  uneven = _algo(TD3_TINY + ("ddpg.updates_per_step=4",))
  learn4, counts = jax.jit(uneven.learn), []
  state = ts
  for _ in range(3):
    state, _ = learn4(state, key)
    counts.append((int(state.updates), adam_count(state.actor_opt)))
  assert counts == [(10, 3), (14, 4), (18, 6)], counts


@pytest.mark.parametrize(
  "overrides, message",
  [
    (("ddpg.clip_target=reward_range",), "ddpg.reward_range: got null with ddpg.clip_target reward_range"),
    (("ddpg.reward_range=[0, -1]",), "ddpg.reward_range: got [0, -1]; allowed: [low, high]"),
    (("ddpg.reward_range=[-1]",), "ddpg.reward_range: got [-1]; allowed: [low, high]"),
    (("ddpg.policy_delay=0",), "ddpg.policy_delay: got 0; allowed: >= 1"),
    (("ddpg.target_noise=-0.1",), "ddpg.target_noise: got -0.1; allowed: >= 0.0"),
    (("ddpg.clip_target=always",), "ddpg.clip_target: got 'always'; allowed: none, reward_range"),
    (("ddpg.twin_critics=2",), "ddpg.twin_critics: got 2; allowed: true or false"),
  ],
)
def test_bad_td3_and_clipping_settings_name_the_field(overrides, message):
  with pytest.raises(config.ConfigError) as e:
    config.load(None, TINY + overrides)
  assert message in str(e.value)


@pytest.mark.slow  # end-to-end on FetchReach (4 seeds x 24k steps): CI runs it (make test-all), make test does not
def test_fetch_reach_defaults_learn_on_every_seed_with_values_in_the_reward_range():
  """The Figure 2 DDPG config (TD3's three changes, targets clipped to [-100, 0], the action at the critic's
  input) on 4 of the tuning seeds (1000-1003): every seed reaches >= 80 % greedy success within 24k steps
  (these seeds were at 90 % by 8k-16k in the 10-seed tuning run, docs/ddpg.md), and the replay-batch Q of
  every chunk stays within [-100, 0] (the DDPG before, without the clip or TD3, drifted to Q of +10 to +29 on
  the seeds that learned: issue 31)."""
  import os

  path = os.path.join(os.path.dirname(__file__), "..", "configs", "paper", "fig2_fetch_reach_ddpg_baseline.yaml")
  cfg = config.load(path, ("total_steps=24000", "eval.episodes=20"))
  assert (cfg.ddpg.twin_critics, cfg.ddpg.policy_delay, cfg.ddpg.clip_target) == (True, 2, "reward_range")
  algo = ddpg.make(cfg, envs.make(cfg.env))
  keys = jnp.stack([jax.random.PRNGKey(s) for s in range(1000, 1004)])
  _, m = jax.jit(jax.vmap(algo.train))(keys)
  best = np.asarray(m["eval_success"]).max(axis=1)
  q = np.asarray(m["q_mean"])
  assert np.all(best >= 0.8), best
  assert q.max() <= 0.0 and q.min() >= -100.0, (q.min(), q.max())
