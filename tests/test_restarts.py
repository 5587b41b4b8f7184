"""Reset-by-scatter: ratios, horizons, truncation flags, final observations, fresh original starts,
buffered starts that are buffered states, and start priorities written back."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from mjx_starts import buffers, config, restarts, rollout, sum_tree

N, STEPS, HORIZON = 16, 160, 4
PUSHED = slice(12, 16)  # these slots always push +x, so they leave the arena and terminate


def _run(cfg, ratios, steps=STEPS, env_name="point_mass", buffer=None, key=0, n_envs=N, offsets=None):
  """Scan `steps` steps with random actions, vmapped over `ratios` (and `offsets`, added to the training
  step count that gates `start_after`); flat buffers get every visited state (and the final buffer
  state comes back as `final_buffer`)."""
  env = envs.make(env_name)
  buffer = buffer or buffers.flat(512)
  r = restarts.Restarter(env, cfg, n_envs, buffer)

  def one(ratio, key, offset):
    buf = buffer.init(r.example_item())
    rs = r.init(key, buf)

    def body(carry, k):
      rs, buf, n = carry
      a = jax.random.uniform(k, (n_envs, 2), minval=-1, maxval=1)
      a = a.at[PUSHED, 0].set(1.0)
      obs_before = rs.env.obs
      rs, tr, buf = r.step(rs, a, buf, ratio, n)
      if cfg.buffer == "flat":
        buf = buffer.add(buf, {"snap": tr["snap"], "t": tr["t"]})
      out = dict(
        tr,
        reset_obs=rs.env.obs,
        obs_before=obs_before,
        horizon=rs.horizon,
        t_next=rs.t,
        started_from_buffer=rs.from_buffer,
      )
      out.pop("metrics")
      out.pop("snap", None)
      return (rs, buf, n + n_envs), out

    (_, buf, _), out = jax.lax.scan(body, (rs, buf, offset), jax.random.split(key, steps))
    if cfg.buffer == "flat":
      out["final_buffer"] = buf
    return out

  keys = jax.random.split(jax.random.PRNGKey(key), len(ratios))
  offsets = jnp.zeros(len(ratios), jnp.int32) if offsets is None else jnp.asarray(offsets, jnp.int32)
  return jax.tree.map(np.asarray, jax.jit(jax.vmap(one))(jnp.asarray(ratios, jnp.float32), keys, offsets))


@pytest.fixture(scope="module")
def flat_slots():
  return _run(restarts.Config(buffer="flat", horizon=HORIZON, min_fill=8), [0.25, 0.5])


def test_slots_mode_restarts_exactly_round_ratio_n_slots_from_the_buffer(flat_slots):
  for i, ratio in enumerate([0.25, 0.5]):
    done = flat_slots["done"][i] > 0
    started = flat_slots["started_from_buffer"][i]
    # Every reset after the buffer filled: exactly the first round(ratio * N) slots come from it.
    late = np.arange(STEPS) >= 60
    k = round(ratio * N)
    resets = done & late[:, None]
    assert resets.any()
    np.testing.assert_array_equal(started[resets], (np.arange(N)[None, :] < k).repeat(STEPS, 0)[resets])
    assert started[-1][:k].all() and not started[-1][k:].any()


def test_horizons_are_truncations_and_terminations_are_not(flat_slots):
  tr = flat_slots
  done, trunc, term = tr["done"] > 0, tr["truncated"] > 0, tr["terminated"] > 0
  np.testing.assert_array_equal(done, trunc | term)
  assert not (trunc & term).any()
  buffered_ends = done & tr["from_buffer"]
  # Buffered starts run exactly HORIZON steps unless they terminate first.
  assert buffered_ends.any()
  assert (tr["episode_length"][buffered_ends & trunc] == HORIZON).all()
  assert (tr["episode_length"][buffered_ends & term] <= HORIZON).all()
  # Original starts run the env's time limit T = 50 unless they terminate first.
  original_trunc = done & ~tr["from_buffer"] & trunc
  assert original_trunc.any() and (tr["episode_length"][original_trunc] == 50).all()
  # Terminations are exactly the env's rule (the mass left the arena); the pushed slots do so.
  outside = np.abs(tr["next_obs"][..., :2]).max(-1) > 1.0
  np.testing.assert_array_equal(term, outside)
  assert term[:, :, PUSHED].any()


def test_transitions_keep_the_true_final_observation(flat_slots):
  tr = flat_slots
  done = tr["done"] > 0
  # next_obs is the stepped observation; after a reset the env holds a different, fresh start.
  assert not np.isclose(tr["next_obs"][done], tr["reset_obs"][done]).all(axis=-1).any()
  np.testing.assert_array_equal(tr["next_obs"][~done], tr["reset_obs"][~done])
  np.testing.assert_array_equal(tr["obs"], tr["obs_before"])


def test_original_starts_are_fresh_draws(flat_slots):
  tr = flat_slots
  orig = (tr["done"] > 0) & ~tr["started_from_buffer"]
  starts = tr["reset_obs"][orig]
  assert len(starts) > 20
  # Positions and goals of original starts never repeat.
  assert len(np.unique(np.round(starts[:, [0, 1, 4, 5]], 6), axis=0)) == len(starts)


@pytest.mark.slow  # its own 64-env program compiles (~20 s): CI runs it (make test-all), make test does not
def test_episodes_mode_share_of_buffered_restarts_converges_to_ratio():
  ratio = 0.3
  tr = _run(restarts.Config(buffer="flat", mode="episodes", horizon=1, min_fill=8), [ratio], steps=240, n_envs=64)
  done = (tr["done"][0] > 0)[40:]
  share = tr["started_from_buffer"][0][40:][done].mean()
  n = done.sum()
  assert n > 300
  assert abs(share - ratio) < 4 * np.sqrt(ratio * (1 - ratio) / n)


def test_episodic_buffer_starts_run_for_T_minus_t():
  epi = buffers.episodic(num_main=4, num_sub=2, max_len=50)
  tr = _run(restarts.Config(buffer="episodic", min_fill=1), [0.5], steps=200, env_name="point_mass_sparse", buffer=epi)
  done = tr["done"][0] > 0
  started = tr["started_from_buffer"][0]
  # At each reset into a buffered state at step t, the new horizon is T - t; original starts get T.
  new_b = done & started
  assert new_b.any()
  np.testing.assert_array_equal(tr["horizon"][0][new_b], 50 - tr["t_next"][0][new_b])
  np.testing.assert_array_equal(tr["horizon"][0][done & ~started], 50)
  assert (tr["t_next"][0][new_b] > 0).any()
  # Buffered episodes truncate when their augmented length reaches T.
  ends = done & tr["from_buffer"][0] & (tr["truncated"][0] > 0)
  np.testing.assert_array_equal((tr["t"][0] + 1)[ends], 50)


def test_config_errors_name_the_field():
  # restarts.Config is the starts: section; built in code it is checked as from YAML, keys named so.
  with pytest.raises(ValueError, match="^starts.mode: got 'sometimes'; allowed: slots, episodes$"):
    restarts.Config(mode="sometimes")
  with pytest.raises(
    ValueError, match="^starts.buffer: got 'fifo'; allowed: none, flat, episodic, learnability, novelty$"
  ):
    restarts.Config(buffer="fifo")
  with pytest.raises(ValueError, match="^starts.horizon: got 0; allowed: >= 1$"):
    restarts.Config(horizon=0)
  with pytest.raises(ValueError, match="^starts.pool_size: got 2.5; allowed: an integer$"):
    restarts.Config(pool_size=2.5)


def test_concrete_inexact_slot_ratio_is_refused_on_the_host():
  r = restarts.Restarter(envs.make("point_mass"), restarts.Config(buffer="flat"), 16, buffers.flat(8))
  with pytest.raises(ValueError, match=r"got 0.1 with num_envs = 16.*nearest: 0.0625, 0.125.*multiple of 10"):
    r.buffer_slots(jax.random.PRNGKey(0), 0.1)
  assert restarts.buffered_slots(0.1, 20) == 2 and restarts.buffered_slots(0.6, 10) == 6
  np.testing.assert_array_equal(r.buffer_slots(jax.random.PRNGKey(0), 0.125), np.arange(16) < 2)


def test_buffered_share_is_exactly_the_ratio_once_every_buffer_slot_restarted(flat_slots):
  for i, ratio in enumerate([0.25, 0.5]):
    k = round(ratio * N)
    started = flat_slots["started_from_buffer"][i]
    first = np.argmax(started[:, :k].all(-1))  # the step after which every buffer slot runs a buffered episode
    assert 0 < first < STEPS - 50
    share = flat_slots["from_buffer"][i][first + 1 :].mean(-1)
    np.testing.assert_array_equal(share, np.full_like(share, ratio))


@pytest.fixture(scope="module")
def becomes_ready_before_resets():
  """10 envs, ratio 0.5 (5 buffer slots), every original episode ending at step 49 (T = 50). Buffered
  starts begin (`start_after`) at step 48 in run 0, two steps before, when 2 of the 10 rows of the
  buffered start pool (2 redrawn a step) hold buffered states and the others the original starts
  they were filled with; in run 1 at step 49 itself, before any row holds one."""
  cfg = restarts.Config(buffer="flat", horizon=HORIZON, start_after=480)
  return _run(cfg, [0.5, 0.5], steps=110, buffer=buffers.flat(2048), n_envs=10, offsets=[0, -10])


@pytest.mark.parametrize("run", [0, 1])
def test_every_start_flagged_buffered_is_a_restored_buffered_state(becomes_ready_before_resets, run):
  tr = jax.tree.map(lambda x: x[run], becomes_ready_before_resets)
  done, started = tr["done"] > 0, tr["started_from_buffer"]
  slot = np.arange(10)[None, :] < 5
  assert done[49].all()
  if run == 0:  # 5 buffer slots restart from the 2 buffered rows (reused, as sampling with replacement)
    assert started[49, :5].all()
    assert len(np.unique(tr["obs"][50, :5], axis=0)) == 2
  else:  # no buffered row yet: the buffer slots run one more original episode (horizon T), not flagged
    assert not started[49].any() and started[99, :5].all()
  # Every start flagged as buffered has the flat buffer's horizon; the others the time limit T.
  np.testing.assert_array_equal(tr["horizon"][done & started], HORIZON)
  np.testing.assert_array_equal(tr["horizon"][done & ~started], 50)
  assert not (started & ~slot).any()
  # Its first step names the buffer slot it was restored from: state and t are that item's.
  first = tr["start_index"] >= 0
  np.testing.assert_array_equal(first[1:], (done & started)[:-1])
  assert first.sum() >= 10
  buf = tr["final_buffer"]  # capacity 2048 > 1100 states: nothing was overwritten
  idx = tr["start_index"][first]
  np.testing.assert_array_equal(tr["obs"][first], np.asarray(buf.items["snap"].obs)[idx])
  np.testing.assert_array_equal(tr["t"][first], np.asarray(buf.items["t"])[idx])
  # buffered_step_share counts only those.
  np.testing.assert_array_equal(tr["from_buffer"][1:], started[:-1])


@pytest.mark.slow  # a PPO iteration of its own compiles (~16 s on 2 cores): CI runs it (make test-all)
def test_first_step_td_errors_become_the_start_states_priorities(xla_opt_level):
  """Rollouts as PPO runs them: the TD error of each episode's first step from a flat-buffer state is
  written back at the buffer slot it was sampled from (last occurrence wins), except where that slot
  has been overwritten since; with refresh_priorities off nothing is written back."""
  cfg = config.load(
    None,
    (
      "ppo.num_envs=8",
      "starts.buffer=flat",
      "starts.ratio=0.5",
      "starts.horizon=2",
      "starts.prioritized=true",
      "starts.capacity=48",
      "starts.min_fill=8",
    ),
  ).starts
  env = envs.make("point_mass")
  r = restarts.make(cfg, env, 8)
  buffer, rule = r.buffer, r.rule
  rule_off = restarts.make(dataclasses.replace(cfg, refresh_priorities=False), env, 8).rule

  def act(obs, k):
    return jax.random.uniform(k, (8, 2), minval=-1, maxval=1), {}

  @jax.jit
  def iteration(rs, buf, n, key):
    rs, buf, n, tr = rollout.collect(r, act, rs, buf, n, 0.5, key, 8)
    td = jnp.arange(64, dtype=jnp.float32).reshape(8, 8) + 100.0 * jax.random.uniform(key)
    before = buf
    buf, m = rule.refresh_priorities(buf, tr, td)
    off, m_off = rule_off.refresh_priorities(before, tr, td)
    return rs, rule.add_visited(buf, tr, td), n, (tr, td, before, buf, off, m, m_off)

  buf = jax.jit(r.init_buffer)()  # jitted: MJX run eagerly compiles op by op
  rs, n, written, stale = jax.jit(r.init)(jax.random.PRNGKey(0), buf), 0, 0, 0
  for i in range(10):  # 80 steps: original episodes end at step 49, then buffered ones every 2 steps
    rs, buf, n, (tr, td, before, after, off, m, m_off) = iteration(rs, buf, n, jax.random.PRNGKey(i + 1))
    idx, at = np.asarray(tr["start_index"]).ravel(), np.asarray(tr["start_sampled_at"]).ravel()
    cur = np.asarray(buffer.current(before, idx, at)) & (idx >= 0)
    expect = np.asarray(sum_tree.leaves(before.tree)).copy()
    for j in np.nonzero(cur)[0]:  # in batch order: the last occurrence wins
      expect[idx[j]] = float(buffer.priority(np.asarray(td).ravel()[j]))
    # The written priorities come out of the compiled program and `expect`'s from eager calls: at XLA's
    # optimisation level 0 (the quick suite's) they round up to 1 ulp apart, far below the gaps between the
    # TDs; at XLA's default level (make test-all) they are equal.
    got = np.asarray(sum_tree.leaves(after.tree))
    if xla_opt_level == "0":
      np.testing.assert_allclose(got, expect, rtol=1e-6, atol=0)
    else:
      np.testing.assert_array_equal(got, expect)
    np.testing.assert_array_equal(np.asarray(off.tree.nodes), np.asarray(before.tree.nodes))
    assert float(m["priority_refreshes"]) == cur.sum() and m_off == {}
    written, stale = written + cur.sum(), stale + ((idx >= 0) & ~cur).sum()
  assert written >= 10 and stale > 0  # 64 states an iteration > capacity 48: older samples go stale


def test_episode_metrics_separate_original_starts_from_buffered():
  """`*_original` averages only the episodes that began at an original start; the plain fields mix in the
  buffered ones (shorter, so less negative returns and more successes). Hand-made rollout, 3 steps x 4 envs."""
  done = np.array([[0, 1, 0, 1], [1, 0, 0, 0], [0, 1, 1, 1]], np.float32)
  from_buffer = np.array([[0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1]], bool)
  ret = np.array([[0, -2, 0, -50], [-50, 0, 0, 0], [0, -9, -3, -5]], np.float32)
  success = np.array([[0, 1, 0, 0], [0, 0, 0, 0], [0, 1, 1, 1]], np.float32)
  tr = {"done": done, "from_buffer": from_buffer, "episode_return": ret, "metrics": {"success": success}}
  m = jax.tree.map(float, rollout.episode_metrics(tr))
  # Finished: (0,1) buffered -2 hit; (0,3) original -50; (1,0) original -50; (2,1) original -9 hit;
  # (2,2) buffered -3 hit; (2,3) buffered -5 hit.
  assert m["train_episodes"] == 6 and m["train_episodes_original"] == 3
  assert m["train_episode_return"] == pytest.approx(-119 / 6)
  assert m["train_episode_return_original"] == pytest.approx(-109 / 3)
  assert m["train_success"] == pytest.approx(4 / 6)
  assert m["train_success_original"] == pytest.approx(1 / 3)
  assert m["train_hits_original"] == 1.0
  # No episode from an original start finished: 0, and the count says so.
  m = rollout.episode_metrics({**tr, "from_buffer": np.ones_like(from_buffer)})
  assert float(m["train_episodes_original"]) == 0 and float(m["train_success_original"]) == 0
