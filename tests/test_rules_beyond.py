"""Start rules beyond the paper (`mjx_starts.rules.learnability`, `mjx_starts.rules.success_gate`): the
learnability draw (rank of p(1-p), dropped always/never-solved slots, staleness), its counts of each
episode's success at the state it began from (under `brax_starts.wrap_env_fn` too), and the success gate,
which takes the ratio to 0 on a task solved from its original starts."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import rollouts

import envs
from envs.point_mass import PointMass
from mjx_starts import brax_starts, config, ppo, restarts
from mjx_starts.rules import learnability, novelty, success_gate

PROBS = dict(min_tries=4, temperature=0.5, staleness=0.0)


def test_learnability_ranks_p_one_minus_p_and_drops_the_always_and_never_solved():
  # slots: always solved, never solved, p = 1/2, untried, p = 1/4, tried 2 of min 4 and always solved, empty
  tries = jnp.array([8.0, 8.0, 8.0, 0.0, 8.0, 2.0, 0.0])
  wins = jnp.array([8.0, 0.0, 4.0, 0.0, 2.0, 2.0, 0.0])
  p = np.asarray(learnability.learnability_probabilities(tries, wins, jnp.zeros(7, jnp.int32), 0, 6, **PROBS))
  # scores: -, -, 1/4, 1/4, 3/16, 0 (eligible: 2 tries < 4), - ; ranks 1, 1, 3, 4 -> weights r^-2
  w = np.array([0.0, 0.0, 1.0, 1.0, 3.0**-2, 4.0**-2, 0.0])
  np.testing.assert_allclose(p, w / w.sum(), rtol=1e-6)


def test_learnability_staleness_mixes_in_the_longest_unscored():
  tries, wins = jnp.array([2.0, 2.0, 2.0]), jnp.array([1.0, 1.0, 1.0])  # equal scores: uniform by rank
  stamp = jnp.array([10, 7, 4], jnp.int32)
  p = learnability.learnability_probabilities(tries, wins, stamp, 10, 3, min_tries=4, temperature=0.3, staleness=0.4)
  stale = np.array([0.0, 3.0, 6.0]) / 9.0
  np.testing.assert_allclose(np.asarray(p), 0.6 / 3 + 0.4 * stale, rtol=1e-6)


def test_learnability_is_uniform_over_the_stored_while_every_one_is_dropped():
  tries, wins = jnp.array([5.0, 5.0, 0.0, 0.0]), jnp.array([5.0, 0.0, 0.0, 0.0])
  p = learnability.learnability_probabilities(tries, wins, jnp.zeros(4, jnp.int32), 0, 2, **PROBS)
  np.testing.assert_array_equal(np.asarray(p), [0.5, 0.5, 0.0, 0.0])


def _learn_wrapped(capacity):
  cfg = restarts.Config(
    buffer="learnability", ratio=0.5, horizon=3, capacity=capacity, pool_size=4, refresh=4, learn_min_tries=2
  )
  return brax_starts.wrap_env_fn(cfg)(envs.make("point_mass_far"), episode_length=6)


@pytest.mark.slow  # a wrapped scan of its own compiles (~10 s on 2 cores): CI runs it (make test-all)
def test_learnability_counts_every_buffered_episode_under_brax_wrap_env_fn():
  """Through Brax's env interface (no TD errors): every episode that began at a buffered state and ended
  adds one try to its slot (the buffer never wraps here, so every slot is still current), and a win where
  it ended in success; the rule then samples only stored, not dropped slots."""
  wrapped = _learn_wrapped(256)

  out = lambda _, s: (s.done, s.metrics["starts_buffered_per_step"], s.metrics["success"])
  last, (done, buffered, success) = rollouts.wrapped_random(wrapped, jax.random.PRNGKey(2), 4, 40, out)
  buf = last.info["starts_buffer"]
  ended = np.asarray(done) * np.asarray(buffered)
  assert ended.sum() >= 8  # buffered episodes of 3 steps ran and ended
  assert float(buf["tries"].sum()) == ended.sum()
  assert float(buf["wins"].sum()) == (ended * np.asarray(success)).sum()
  assert int(buf["flat"].count) == 160  # the 4 states acted in, every step


def test_learnability_never_draws_a_slot_that_is_always_solved():
  rule = restarts.make(
    restarts.Config(buffer="learnability", ratio=0.5, capacity=8, learn_min_tries=3, learn_rescore="step"),
    envs.make("point_mass"),
    4,
  ).rule
  buf = rule.init_buffer({"snap": {"x": jnp.zeros(2)}, "t": jnp.zeros((), jnp.int32)})
  buf = rule.store(buf, {"snap": {"x": jnp.arange(16.0).reshape(8, 2)}, "t": jnp.zeros(8, jnp.int32)})
  buf = {**buf, "tries": jnp.array([3.0, 3, 3, 3, 0, 0, 0, 0]), "wins": jnp.array([3.0, 0, 1, 2, 0, 0, 0, 0])}
  draws = np.asarray(jax.vmap(lambda k: rule.sample(buf, k, 64)[3].index)(jax.random.split(jax.random.PRNGKey(0), 50)))
  counts = np.bincount(draws.ravel(), minlength=8)
  assert counts[0] == counts[1] == 0  # always and never solved: dropped
  # the rest as the draw's probabilities say: the 4 untried (score 1/4) at rank 1, p = 1/3 and 2/3 (2/9) at
  # rank 5, weight 5^(-1/0.3) each; 3,200 draws, within 4 standard deviations
  w = np.array([0, 0, 5 ** (-1 / 0.3), 5 ** (-1 / 0.3), 1, 1, 1, 1])
  np.testing.assert_allclose(np.asarray(rule.probabilities(buf)), w / w.sum(), rtol=1e-5)
  sd = np.sqrt(3200 * w / w.sum() * (1 - w / w.sum()))
  assert (np.abs(counts - 3200 * w / w.sum()) <= 4 * sd + 1).all(), counts


def test_learnability_per_rollout_draws_by_the_ranks_of_the_last_write():
  """With ``learn_rescore: rollout`` (the default) the draw's probabilities are those of the buffer at its
  last write: counts that change after it (episodes ending within a rollout) move the draw only at the
  next write, which ranks them exactly as the per-step rule would."""
  rule = restarts.make(
    restarts.Config(buffer="learnability", ratio=0.5, capacity=8, learn_min_tries=3), envs.make("point_mass"), 4
  ).rule
  buf = rule.init_buffer({"snap": {"x": jnp.zeros(2)}, "t": jnp.zeros((), jnp.int32)})
  write = {"snap": {"x": jnp.arange(8.0).reshape(4, 2)}, "t": jnp.zeros(4, jnp.int32)}
  buf = rule.store(buf, write)
  np.testing.assert_array_equal(np.asarray(buf["probs"]), [0.25] * 4 + [0.0] * 4)  # 4 stored, untried
  buf = {**buf, "tries": jnp.array([3.0, 3, 3, 0, 0, 0, 0, 0]), "wins": jnp.array([3.0, 0, 1, 0, 0, 0, 0, 0])}
  draws = np.asarray(jax.vmap(lambda k: rule.sample(buf, k, 64)[3].index)(jax.random.split(jax.random.PRNGKey(0), 8)))
  assert set(np.unique(draws)) == {0, 1, 2, 3}  # still the last write's draw: slots 0 and 1 not yet dropped
  buf = rule.store(buf, write)  # slots 4-7: the next write ranks the counts
  np.testing.assert_array_equal(np.asarray(buf["probs"]), np.asarray(rule.probabilities(buf)))
  draws = np.asarray(jax.vmap(lambda k: rule.sample(buf, k, 64)[3].index)(jax.random.split(jax.random.PRNGKey(1), 8)))
  assert not {0, 1} & set(np.unique(draws))  # always and never solved: dropped now


def test_kept_slots_fill_the_empty_then_the_oldest_and_spare_the_most_learnable_solved():
  tries = jnp.array([4.0, 4, 2, 4, 0, 3, 0, 0])
  wins = jnp.array([2.0, 4, 2, 0, 0, 1, 0, 0])  # p: 1/2, always (dropped), 1 in 2 tries, never (dropped), -, 1/3
  age = 4 - jnp.array([3, 1, 2, 1, 2, 1, 0, 0], jnp.int32)  # writes since each slot's own write
  slots = lambda b, keep, count=6, age=age: np.asarray(  # noqa: E731
    learnability.kept_slots(tries, wins, age, count, b, keep=keep, min_tries=4)
  ).tolist()
  assert slots(2, keep=2) == [6, 7]  # the empty slots first, in order
  # Candidates (solved once, not dropped): 0 (p 1/2), 5 (p 1/3), 2 (p 1, 2 tries); keep 2 spares 0 and 5.
  assert slots(5, keep=2) == [6, 7, 1, 3, 2]  # then the oldest unprotected (written_at 1, 1, 2)
  assert slots(6, keep=2, count=8) == [6, 7, 1, 3, 2, 4]
  assert slots(6, keep=1, count=8) == [6, 7, 1, 3, 5, 2]  # keep 1 spares slot 0 alone: 5 goes by its age
  assert slots(8, keep=0, count=8) == [6, 7, 1, 3, 5, 2, 4, 0]  # keep 0: every slot by age
  # p(1-p) ties (1/3 and 2/3): the higher p is kept
  tie = learnability.kept_slots(
    jnp.array([3.0, 3]), jnp.array([1.0, 2]), jnp.array([5, 1], jnp.int32), 2, 1, keep=1, min_tries=4
  )
  assert np.asarray(tie).tolist() == [0]  # slot 1 (p 2/3) kept although slot 0 is older and protected second


def test_learnability_keeps_a_solved_state_a_fifo_would_overwrite():
  """With learn_keep a state solved once outlives writes that overwrite a FIFO's every slot, stays current
  for the episodes drawn from it, and is still drawn; without it the FIFO overwrites it."""
  example = {"snap": {"x": jnp.zeros(2)}, "t": jnp.zeros((), jnp.int32)}
  write = lambda i: {"snap": {"x": jnp.full((4, 2), float(i))}, "t": jnp.zeros(4, jnp.int32)}  # noqa: E731
  kept = {}
  for keep in (0.0, 0.25):
    cfg = restarts.Config(buffer="learnability", ratio=0.5, capacity=8, learn_min_tries=3, learn_keep=keep)
    rule = restarts.make(cfg, envs.make("point_mass"), 4).rule
    buf = rule.store(rule.store(rule.init_buffer(example), write(1)), write(2))  # full: slots 0-3 hold 1s
    sampled_at = buf["flat"].writes
    buf = {**buf, "tries": buf["tries"].at[2].set(2.0), "wins": buf["wins"].at[2].set(1.0)}  # slot 2: p = 1/2
    for i in range(3, 9):  # 24 more states: three times the capacity
      buf = rule.store(buf, write(i))
    kept[keep] = float(buf["flat"].items["snap"]["x"][2, 0]), bool(rule._current(buf, jnp.int32(2), sampled_at))
    if keep:
      assert int(buf["flat"].count) == 8 and int(buf["flat"].writes) == 32
      assert float(buf["tries"][2]) == 2.0 and float(buf["probs"][2]) > 0  # its counts kept, still drawn
  assert kept == {0.0: (7.0, False), 0.25: (1.0, True)}  # the FIFO: slots 0-3 took writes 3, 5 and 7


def test_learn_keep_stamps_slots_so_a_draw_from_an_overwritten_one_is_not_counted_also_across_the_wrap():
  """learn_keep's write stamps: a slot drawn and then overwritten is no longer current, so the episode begun there
  is not counted; one drawn after its write (or not overwritten since) is. The same when the write counter wraps
  past int32's end (stamps are compared as differences)."""
  cfg = restarts.Config(buffer="learnability", ratio=0.5, capacity=8, learn_min_tries=3, learn_keep=0.25)
  rule = restarts.make(cfg, envs.make("point_mass"), 4).rule
  example = {"snap": {"x": jnp.zeros(2)}, "t": jnp.zeros((), jnp.int32)}
  write = lambda i: {"snap": {"x": jnp.full((4, 2), float(i))}, "t": jnp.zeros(4, jnp.int32)}  # noqa: E731
  for offset in (0, 2**31 - 9):  # 8 writes after the first two, the counter passes 2**31 - 1
    buf = rule.store(rule.store(rule.init_buffer(example), write(1)), write(2))
    shift = jnp.int32(offset)  # int32 sums wrap: the next write takes the counter past 2**31 - 1
    buf = {
      **buf,
      "written_at": buf["written_at"] + shift,
      "flat": buf["flat"].replace(writes=buf["flat"].writes + shift),
    }
    drawn_at = buf["flat"].writes  # every slot drawn now
    buf = rule.store(buf, write(3))  # overwrites slots 0-3 (the oldest; none protected)
    current = [bool(rule._current(buf, jnp.int32(i), drawn_at)) for i in range(8)]
    assert current == [False] * 4 + [True] * 4, offset
    assert [bool(rule._current(buf, jnp.int32(i), buf["flat"].writes)) for i in range(8)] == [True] * 8
    assert np.asarray(buf["flat"].items["snap"]["x"][:, 0]).tolist() == [3.0] * 4 + [2.0] * 4


def test_learn_keep_counts_writes_of_a_batch_larger_than_the_buffer_as_the_fifo_does():
  cfgs = [restarts.Config(buffer="learnability", ratio=0.5, capacity=8, learn_keep=k) for k in (0.0, 0.25)]
  example = {"snap": {"x": jnp.zeros(2)}, "t": jnp.zeros((), jnp.int32)}
  big = {"snap": {"x": jnp.arange(40.0).reshape(20, 2)}, "t": jnp.zeros(20, jnp.int32)}
  out = []
  for cfg in cfgs:
    rule = restarts.make(cfg, envs.make("point_mass"), 4).rule
    flat = rule.store(rule.init_buffer(example), big)["flat"]
    out.append((int(flat.writes), int(flat.count), sorted(np.asarray(flat.items["snap"]["x"][:, 0]).tolist())))
  assert out[0] == out[1] == (20, 8, [24.0, 26.0, 28.0, 30.0, 32.0, 34.0, 36.0, 38.0])  # the last 8 survive


def test_learn_keep_is_refused_for_rules_that_do_not_keep():
  with pytest.raises(ValueError, match="starts.learn_keep: got 0.25 with starts.buffer 'flat'; allowed"):
    restarts.Config(buffer="flat", ratio=0.5, learn_keep=0.25)


def test_learnability_under_brax_ranks_at_every_step():
  wrapped = _learn_wrapped(capacity=64)
  assert restarts.Config().learn_rescore == "rollout" and not wrapped.restarter(4).rule.per_rollout


# --- the success gate -------------------------------------------------------------------------------
def test_gate_falls_to_zero_as_original_success_reaches_the_target():
  g, n = success_gate.init(), 4
  done, from_buffer, success = jnp.ones(n, bool), jnp.zeros(n, bool), jnp.ones(n)
  values = []
  for _ in range(40):
    g = success_gate.update(g, done, from_buffer, success, target=0.9, rate=0.05)
    values.append(float(success_gate.value(g, target=0.9)))
  k = np.arange(1, 41)
  original = 1 - 0.95 ** (4 * k)  # 4 successful original episodes per step
  np.testing.assert_allclose(values, np.clip(1 - original / 0.9, 0, 1), atol=1e-6)
  assert values[-1] == 0.0 and values[0] > 0.75


def test_gate_shrinks_while_buffered_starts_are_mastered_and_original_success_is_flat():
  g = success_gate.init().replace(buffered=jnp.float32(1.0))
  done, from_buffer, success = jnp.ones(4, bool), jnp.array([True, True, False, False]), jnp.array([1.0, 1, 0, 0])
  for _ in range(10):
    g = success_gate.update(g, done, from_buffer, success, target=0.9, rate=0.05)
  np.testing.assert_allclose(float(g.factor), 0.95**20, rtol=1e-5)  # 2 mastered buffered episodes per step
  assert float(g.original) == 0.0
  # once original-start success rises, the factor grows back toward 1
  for _ in range(10):
    g = success_gate.update(g, done, from_buffer, jnp.ones(4), target=0.9, rate=0.05)
  assert float(g.factor) > 0.95**20 + 0.1


SOLVED_PPO = (
  "env=point_mass",
  "total_steps=1536",
  "eval.every=512",
  "eval.episodes=1",
  "ppo.num_envs=4",
  "ppo.unroll_length=32",
  "ppo.num_minibatches=2",
  "ppo.update_epochs=1",
  "ppo.hidden=[8]",
  "starts.buffer=flat",
  "starts.ratio=0.5",
  "starts.horizon=4",
  "starts.capacity=64",
  "starts.ratio_gate=success",
  "starts.gate_rate=0.5",
)


@pytest.mark.slow  # two small PPO programs, ~1 min on 2 cores
def test_gate_takes_the_ratio_to_zero_on_a_task_solved_from_its_original_start():
  """PointMass with a 10 m goal radius, where every episode succeeds at once: with the gate no episode ever
  starts from the buffer (the first original-start episodes close it before the buffer is fed), while the
  same run without the gate spends about half its steps in buffered episodes."""
  env = PointMass(threshold=10.0)
  gated = ppo.make(config.load(None, SOLVED_PPO), env)
  _, m = jax.jit(gated.train)(jax.random.PRNGKey(0))
  assert np.asarray(m["start_ratio"]).tolist() == [0.0, 0.0, 0.0]
  assert float(m["gate_success_original"][0]) > 0.99 and np.asarray(m["gate_factor"]).tolist() == [1.0] * 3
  assert np.asarray(m["buffered_step_share"]).tolist() == [0.0, 0.0, 0.0]
  plain = ppo.make(config.load(None, SOLVED_PPO + ("starts.ratio_gate=none",)), env)
  _, m = jax.jit(plain.train)(jax.random.PRNGKey(0))
  assert "start_ratio" not in m and float(m["buffered_step_share"][-1]) > 0.3


def test_the_gate_and_learnability_need_a_success_metric():
  cfg = restarts.Config(buffer="flat", ratio=0.5, ratio_gate="success")
  for cfg in (cfg, restarts.Config(buffer="learnability", ratio=0.5)):
    r = restarts.make(cfg, envs.make("inverted_pendulum"), 2)  # an env with no success metric, cheap to load
    with pytest.raises(ValueError, match="reports no 'success' metric"):
      jax.eval_shape(r.init, jax.random.PRNGKey(0))


# --- novelty ----------------------------------------------------------------------------------------
def test_novelty_prefers_the_least_visited_cell():
  visits = jnp.array([0.0, 3.0, 15.0, 99.0])
  cells = jnp.array([3, 0, 1, 2, 0, 0], jnp.int32)  # slot -> cell; the last two slots are not filled
  p = np.asarray(novelty.novelty_probabilities(visits, cells, 4))
  w = np.array([1 / 10, 1, 1 / 2, 1 / 4, 0, 0])
  np.testing.assert_allclose(p, w / w.sum(), rtol=1e-6)
  assert p.argmax() == 1  # the slot in the unvisited cell


@pytest.mark.slow  # a wrapped scan of its own compiles (~12 s on 2 cores): CI runs it (make test-all)
def test_novelty_counts_visits_per_cell_under_brax_wrap_env_fn():
  """Each step adds one visit to the cell of every state acted in; stored states keep their cells."""
  cfg = restarts.Config(buffer="novelty", ratio=0.5, horizon=3, capacity=256, pool_size=4, refresh=4, novelty_cell=0.25)
  wrapped = brax_starts.wrap_env_fn(cfg)(envs.make("point_mass_far"), episode_length=6)

  last, qpos = rollouts.wrapped_random(wrapped, jax.random.PRNGKey(3), 4, 30, lambda s, _: s.pipeline_state.qpos)
  buf = last.info["starts_buffer"]
  ids = np.asarray(novelty.cell_ids(qpos, 0.25, 4096)).ravel()
  np.testing.assert_array_equal(np.asarray(buf["visits"]), np.bincount(ids, minlength=4096))
  np.testing.assert_array_equal(np.asarray(buf["cell"])[:120], ids)  # stored in step order, 4 per step
