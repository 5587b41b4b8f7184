"""PPO: partial-episode bootstrapping, seed sweeps as one program, exact resume, config errors, learning,
the tanh-normal distribution and the Brax-parity options."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from tiny import PPO as TINY

import envs
from mjx_starts import checkpoint, config, distributions, normalize, ppo, runner


def test_gae_bootstraps_truncations_and_cuts_terminations():
  g, lam = 0.9, 0.5
  # One env, three steps: step 0 continues, step 1 is truncated (time limit), step 2 terminates.
  r = jnp.array([[1.0], [2.0], [3.0]])
  term = jnp.array([[0.0], [0.0], [1.0]])
  done = jnp.array([[0.0], [1.0], [1.0]])
  v = jnp.array([[0.5], [0.25], [0.75]])
  v_next = jnp.array([[0.25], [4.0], [8.0]])  # V of the true final obs at the truncation is 4
  delta, adv, target = ppo.gae(r, term, done, v, v_next, g, lam)
  d = np.array([1 + g * 0.25 - 0.5, 2 + g * 4.0 - 0.25, 3 - 0.75])
  np.testing.assert_allclose(delta[:, 0], d, rtol=1e-6)
  np.testing.assert_allclose(adv[:, 0], [d[0] + g * lam * d[1], d[1], d[2]], rtol=1e-6)
  np.testing.assert_allclose(target[:, 0], np.asarray(adv[:, 0]) + np.asarray(v[:, 0]), rtol=1e-6)


@pytest.fixture(scope="module")
def sweep_run(tmp_path_factory):
  """Two seeds as one vmapped program: 2 chunks, stop, resume 2 chunks; and 4 chunks straight."""
  out = tmp_path_factory.mktemp("runs")
  cfg = config.load(None, TINY + ("num_seeds=2", "name=resumed"))
  runner.run(cfg, str(out), max_chunks=2, progress=False)
  runner.run(cfg, str(out), resume=True, max_chunks=2, progress=False)
  straight = config.load(None, TINY + ("num_seeds=2", "name=straight"))
  runner.run(straight, str(out), progress=False)
  return out, cfg


def _rows(path):
  return [json.loads(l) for l in open(path)]


def test_value_loss_clips_around_the_rollout_value_as_baselines_ppo2():
  v_old = jnp.array([0.0, 0.0, 0.0, 1.0])
  v = jnp.array([0.5, -0.1, 0.5, 0.0])
  target = jnp.array([1.0, 1.0, -1.0, 0.0])
  # per sample: plain (v - R)^2 = .25, 1.21, 2.25, 0; clipped v = .2, -.1, .2, .8 -> (.64, 1.21, 1.44, .64)
  np.testing.assert_allclose(float(ppo.value_loss(v, target)), 0.5 * (0.25 + 1.21 + 2.25 + 0.0) / 4, rtol=1e-6)
  np.testing.assert_allclose(
    float(ppo.value_loss(v, target, v_old, 0.2)), 0.5 * (0.64 + 1.21 + 2.25 + 0.64) / 4, rtol=1e-6
  )


@pytest.mark.slow  # end-to-end: CI runs it (make test-all), make test does not
def test_resume_equals_straight_run_bit_for_bit(sweep_run):
  out, cfg = sweep_run
  resumed, straight = _rows(out / "resumed" / "metrics.jsonl"), _rows(out / "straight" / "metrics.jsonl")
  assert [r["chunk"] for r in resumed] == [1, 1, 2, 2, 3, 3, 4, 4]
  for a, b in zip(resumed, straight):
    assert a == b
  _, init, _, _ = runner.build(cfg)
  template = init()
  s1, step1 = checkpoint.restore(str(out / "resumed" / "checkpoints"), template)
  s2, step2 = checkpoint.restore(str(out / "straight" / "checkpoints"), template)
  assert step1 == step2 == 4
  for a, b in zip(jax.tree.leaves(s1), jax.tree.leaves(s2)):
    np.testing.assert_array_equal(a, b)


@pytest.mark.slow  # end-to-end: CI runs it (make test-all), make test does not
def test_vmapped_seeds_equal_runs_made_one_by_one(sweep_run):
  out, _ = sweep_run
  swept = _rows(out / "straight" / "metrics.jsonl")
  for seed in (0, 1):
    single = config.load(None, TINY + (f"seed={seed}", "num_seeds=1", f"name=single{seed}", "checkpoint_every=0"))
    runner.run(single, str(out), progress=False)
    rows = _rows(out / f"single{seed}" / "metrics.jsonl")
    mine = [r for r in swept if r["seed"] == seed]
    assert len(rows) == len(mine) == 4
    for a, b in zip(rows, mine):
      assert a.keys() == b.keys()
      for k in a:
        np.testing.assert_allclose(a[k], b[k], rtol=1e-5, atol=1e-6, err_msg=k)


@pytest.mark.slow  # end-to-end: CI runs it (make test-all), make test does not
def test_tiny_run_learns_and_keeps_the_ratio(sweep_run):
  out, _ = sweep_run
  rows = _rows(out / "straight" / "metrics.jsonl")
  first = np.mean([r["eval_return"] for r in rows if r["chunk"] == 1])
  last = np.mean([r["eval_return"] for r in rows if r["chunk"] == 4])
  assert last > first + 2.0
  # slots mode: 2 of 8 slots restart from the buffer once it has min_fill states; once both run
  # buffered episodes (within the first chunk), the logged share is the ratio exactly.
  assert all(r["buffered_step_share"] < 0.25 for r in rows if r["chunk"] == 1)
  assert [r["buffered_step_share"] for r in rows if r["chunk"] > 1] == [0.25] * 6
  assert rows[-1]["buffer_fill"] == 256
  # Start priorities are refreshed: at most one first step per buffer slot and step (2 x 32 an iteration).
  assert all(0 < r["priority_refreshes"] <= 64 for r in rows if r["chunk"] > 1)


@pytest.mark.parametrize(
  "override, message",
  [
    ("ppo.learning_rate=-1", "ppo.learning_rate: got -1.0; allowed: >= 0.0"),
    ("starts.buffer=fifo", "starts.buffer: got 'fifo'; allowed: none, flat, episodic"),
    ("ppo.num_env=3", "ppo.num_env: unknown key; allowed: "),
    ("ppo.num_envs=2.5", "ppo.num_envs: got 2.5; allowed: an integer"),
    ("env=cartpole", "env: got 'cartpole'; allowed: "),
    ("starts.ratio=1.5", "starts.ratio: got 1.5; allowed: >= 0.0 and <= 1.0"),
    ("starts.ratio=0.2", "starts.ratio: a ratio > 0 needs starts.buffer"),
    ("ppo.distribution=beta", "ppo.distribution: got 'beta'; allowed: gaussian, gaussian_raw, tanh_normal"),
    ("ppo.activation=gelu", "ppo.activation: got 'gelu'; allowed: tanh, swish, relu"),
    ("ppo.gae_segment=7", "ppo.gae_segment: got 7; allowed: a divisor of ppo.unroll_length (128)"),
    ("ppo.value_hidden=[64,0]", "ppo.value_hidden: got [64, 0]; allowed: a list of positive integers"),
    ("ppo.max_grad_norm=-1", "ppo.max_grad_norm: got -1.0; allowed: >= 0.0"),
  ],
)
def test_bad_config_values_name_the_key_and_allowed_values(override, message):
  with pytest.raises(config.ConfigError) as e:
    config.load(None, (override,))
  assert message in str(e.value)


def test_shipped_configs_load_and_validate():
  import glob

  paths = sorted(glob.glob("configs/**/*.yaml", recursive=True))
  assert paths
  for path in paths:
    config.load(path)


def test_tanh_normal_log_prob_is_the_change_of_variables_density():
  """exp(log_prob) of a = tanh(raw) against P(a in [a - h, a + h]) / 2h from the normal's CDF."""
  from scipy.stats import norm

  loc, scale = np.array([0.3, -1.2, 0.0]), np.array([0.5, 1.5, 0.05])
  raw = np.array([0.1, -2.0, 0.02])
  a, h = np.tanh(raw), 1e-4
  dens = (norm.cdf((np.arctanh(a + h) - loc) / scale) - norm.cdf((np.arctanh(a - h) - loc) / scale)) / (2 * h)
  logp = distributions.tanh_normal.log_prob(jnp.asarray(loc), jnp.asarray(scale), jnp.asarray(raw))
  np.testing.assert_allclose(float(logp), np.log(dens).sum(), rtol=1e-4)
  # Large |raw|, where 1 - tanh(raw)^2 underflows in float32: the stable form stays finite.
  assert np.isfinite(float(distributions.tanh_normal.log_prob(jnp.zeros(1), jnp.ones(1), jnp.full(1, 30.0))))


def test_gaussian_raw_is_the_gaussian_with_the_raw_action_handed_to_the_env():
  loc, scale = jnp.array([[0.3, -2.5, 4.0]]), jnp.array([[0.5, 1.5, 3.0]])
  raw = distributions.gaussian_raw.sample(loc, scale, jax.random.PRNGKey(0))
  np.testing.assert_array_equal(
    np.asarray(raw), np.asarray(distributions.gaussian.sample(loc, scale, jax.random.PRNGKey(0)))
  )
  np.testing.assert_array_equal(np.asarray(distributions.gaussian_raw.squash(raw)), np.asarray(raw))
  np.testing.assert_array_equal(np.asarray(distributions.gaussian_raw.mode(loc)), np.asarray(loc))
  np.testing.assert_array_equal(np.asarray(distributions.gaussian.mode(loc)), np.float32([[0.3, -1.0, 1.0]]))
  for f in ("log_prob", "entropy"):
    arg = raw if f == "log_prob" else jax.random.PRNGKey(1)
    a = getattr(distributions.gaussian_raw, f)(loc, scale, arg)
    np.testing.assert_array_equal(np.asarray(a), np.asarray(getattr(distributions.gaussian, f)(loc, scale, arg)))


@pytest.mark.parametrize("scale", [1e-3, 0.5, 3.0, 1e3])
def test_tanh_normal_entropy_estimate_is_finite_bounded_and_unbiased(scale):
  loc, sc = jnp.zeros((4096, 2)) + 0.5, jnp.full((4096, 2), scale)
  k1, k2 = jax.random.split(jax.random.PRNGKey(0))
  est = distributions.tanh_normal.entropy(loc, sc, k1)
  assert est.shape == (4096,) and bool(jnp.isfinite(est).all())
  # The entropy of a law on [-1, 1]^2 is at most 2 log 2; Monte Carlo -E[log p(a)] is the truth.
  assert float(est.mean()) <= 2 * np.log(2) + 0.05
  truth = -distributions.tanh_normal.log_prob(loc, sc, distributions.tanh_normal.sample(loc, sc, k2)).mean()
  np.testing.assert_allclose(float(est.mean()), float(truth), atol=0.1 + 0.05 * abs(float(truth)))
  # The clipped Gaussian's entropy ignores the clipping: it grows with log(scale) without bound.
  np.testing.assert_allclose(
    float(distributions.gaussian.entropy(loc, sc, k1).mean()),
    2 * (np.log(scale) + 0.5 * np.log(2 * np.pi * np.e)),
    rtol=1e-5,
  )


def test_masked_td_lambda_advantages_match_brax_compute_gae():
  from brax.training.agents.ppo import losses as brax_losses

  L, N, g, lam = 12, 5, 0.95, 0.9
  ks = jax.random.split(jax.random.PRNGKey(3), 5)
  r, v = jax.random.normal(ks[0], (L, N)), jax.random.normal(ks[1], (L, N))
  boot = jax.random.normal(ks[2], (N,))
  ends = jax.random.uniform(ks[3], (L, N)) < 0.2
  trunc = (ends & (jax.random.uniform(ks[4], (L, N)) < 0.5)).astype(jnp.float32)
  term = ends.astype(jnp.float32) * (1 - trunc)
  done = jnp.maximum(term, trunc)
  # Where an episode ended, V(s') is unused under masking: give it garbage to show it.
  v_next = jnp.where(done > 0, 1e3, jnp.concatenate([v[1:], boot[None]], 0))
  _, adv, target = ppo.gae(r, term, done, v, v_next, g, lam, truncated=trunc, advantage="td_lambda")
  vs, brax_adv = brax_losses.compute_gae(trunc, term, r, v, boot, lam, g)
  np.testing.assert_allclose(adv, brax_adv, rtol=1e-5, atol=1e-5)
  np.testing.assert_allclose(target, vs, rtol=1e-5, atol=1e-5)


@pytest.mark.slow  # ~30-60 s (a PPO chunk compiles): CI runs it (make test-all), make test does not
def test_brax_parity_options_train_one_chunk():
  """The fast preset's path (tanh-normal, GAE segments recomputed per minibatch across truncations, stats
  before the update; with the value loss clipped) runs a chunk with finite metrics; point_mass's 50-step
  episodes truncate in it."""
  cfg = config.load(
    None,
    (
      "env=point_mass",
      "total_steps=256",
      "eval.every=256",
      "eval.episodes=2",
      "ppo.num_envs=4",
      "ppo.unroll_length=16",
      "ppo.num_minibatches=2",
      "ppo.update_epochs=2",
      "ppo.policy_hidden=[8,8]",
      "ppo.value_hidden=[16]",
      "ppo.activation=swish",
      "ppo.kernel_init=lecun_uniform",
      "ppo.distribution=tanh_normal",
      "ppo.max_grad_norm=null",
      "ppo.adam_eps=1e-8",
      "ppo.obs_stats_update=before",
      "ppo.gae_segment=4",
      "ppo.truncation=bootstrap",
      "ppo.advantage=td_lambda",
      "ppo.recompute_advantages=true",
      "ppo.value_clip=true",
    ),
  )
  algo = ppo.make(cfg, envs.make(cfg.env))
  ts, m = jax.jit(lambda k: algo.chunk(algo.init(k)))(jax.random.PRNGKey(0))  # eager init: ~700 compiles
  assert int(m["steps"]) == 256
  for k, v in m.items():
    assert np.isfinite(np.asarray(v)).all(), k
  assert 1e-3 < float(m["policy_scale"]) < 2.0


def test_obs_clip_bounds_the_normalised_observations():
  """`ppo.obs_clip` (default 10, as Baselines) clips what the networks see; a huge one is Brax's unclipped
  normalisation. The config refuses a bound that is not positive, naming the field."""
  env = envs.make("point_mass")
  stats = normalize.update(normalize.init(env.observation_size), jnp.zeros((4, env.observation_size)))
  far = jnp.full((1, env.observation_size), 1e3)
  for clip, want in ((10.0, 10.0), (2.5, 2.5), (1e6, None)):
    p = config.load(None, (f"ppo.obs_clip={clip}",)).ppo
    got = np.asarray(ppo._networks(p, env).obs_norm.apply(stats, far))
    if want is None:
      assert got.min() > 1e5  # 1e3 / sqrt(1e-8) = 1e7, bounded only at 1e6
    else:
      np.testing.assert_array_equal(got, np.full_like(got, want))
  with pytest.raises(config.ConfigError, match="ppo.obs_clip"):
    config.load(None, ("ppo.obs_clip=0",))
