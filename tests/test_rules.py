"""Start rules (`mjx_starts.rules`): a new one is one file and one registry line, and it trains through our
PPO and through Brax's trainers (`brax_starts.wrap_env_fn`) with no other change. The rule here
(`tests/recent_rule.py`) starts buffered episodes uniformly from the 4 most recently stored states; the tests
check that every buffered start the pools hold came from exactly those slots."""

import functools

import jax
import numpy as np
import pytest
import rollouts
from brax.training.agents.ppo import networks as ppo_networks, train as brax_ppo
from recent_rule import RecentStarts, window

import envs
from mjx_starts import agents, brax_starts, config, ppo, restarts, rules, runner

RECENT_PPO = (
  "env=point_mass",
  "total_steps=384",
  "eval.every=128",
  "eval.episodes=1",
  "ppo.num_envs=4",
  "ppo.unroll_length=32",
  "ppo.num_minibatches=2",
  "ppo.update_epochs=1",
  "ppo.hidden=[8]",
  "starts.buffer=recent",
  "starts.ratio=0.5",
  "starts.horizon=3",
  "starts.capacity=64",
  "starts.min_fill=8",
  "starts.pool_size=4",
  "starts.refresh=4",  # every pool row is redrawn at every step: the last step's rows are all fresh samples
)


@pytest.fixture
def recent(monkeypatch):
  monkeypatch.setitem(rules.RULES, "recent", RecentStarts)  # the one registry line


def _buffered_rows(rs):
  """(slot, sampled_at) of the pool rows that hold buffered starts, as numpy arrays."""
  marked = np.asarray(rs.buffered.buffered)
  return np.asarray(rs.buffered.origin.index)[marked], np.asarray(rs.buffered.origin.sampled_at)[marked]


@pytest.mark.slow  # a PPO run of its own compiles (~15 s on 2 cores): CI runs it (make test-all)
def test_a_registered_rule_trains_through_our_ppo_from_its_own_starts(recent):
  cfg = config.load(None, RECENT_PPO)
  algo = ppo.make(cfg, envs.make(cfg.env))
  assert type(restarts.make(cfg.starts, envs.make(cfg.env), 4).rule) is RecentStarts
  assert algo.iters_per_chunk == 1
  chunk = jax.jit(algo.chunk)
  ts = jax.jit(algo.init)(jax.random.PRNGKey(0))
  seen = 0
  for _ in range(algo.num_chunks):
    before = ts.start_buffer  # one iteration per chunk: its rollout samples starts from this buffer
    ts, metrics = chunk(ts)
    slots, sampled_at = _buffered_rows(ts.restarts)
    assert set(slots.tolist()) <= window(before), (slots, window(before))
    assert (sampled_at == int(before.writes)).all()
    seen += len(slots)
  assert seen >= 4 and float(metrics["buffered_step_share"]) > 0  # buffered episodes ran, from those starts
  assert np.isfinite(float(metrics["eval_return"]))


@pytest.mark.slow  # a wrapped scan of its own compiles (~14 s on 2 cores): CI runs it (make test-all)
def test_a_registered_rule_steps_through_brax_wrap_env_fn_from_its_own_starts(recent):
  cfg = restarts.Config(buffer="recent", ratio=0.5, horizon=2, capacity=64, pool_size=4, refresh=4)
  wrapped = brax_starts.wrap_env_fn(cfg)(envs.make("point_mass_far"), episode_length=6)

  _, states = rollouts.wrapped_random(wrapped, jax.random.PRNGKey(1), 4, 24, lambda _, new: new)
  seen = 0
  for i in range(24):  # at each step the wrapper adds the states acted in, then restarts from the buffer
    buf = jax.tree.map(lambda x: x[i], states.info["starts_buffer"])
    slots, sampled_at = _buffered_rows(jax.tree.map(lambda x: x[i], states.info["starts"]))
    assert set(slots.tolist()) <= window(buf) and (sampled_at == int(buf.writes)).all()
    seen += len(slots)
  assert seen >= 8 and np.asarray(states.metrics["starts_buffered_per_step"]).any()


@pytest.mark.slow  # Brax's PPO compiles for ~40 s on 2 cores
def test_a_registered_rule_trains_brax_ppo_through_wrap_env_fn(recent):
  cfg = restarts.Config(buffer="recent", ratio=0.5, horizon=2, capacity=64, pool_size=4, refresh=4)
  small = functools.partial(
    ppo_networks.make_ppo_networks, policy_hidden_layer_sizes=(8,), value_hidden_layer_sizes=(8,)
  )
  _, _, metrics = brax_ppo.train(
    envs.make("point_mass_far"), num_timesteps=640, episode_length=10, num_envs=8, batch_size=8, num_minibatches=2,
    unroll_length=5, num_updates_per_batch=1, num_evals=1, num_eval_envs=4, seed=3, network_factory=small,
    run_evals=False, wrap_env_fn=brax_starts.wrap_env_fn(cfg),
  )  # fmt: skip
  assert np.isfinite(float(metrics["training/policy_loss"]))


def test_agents_come_from_one_registry_and_an_unknown_one_is_a_config_error():
  assert config.load(None, ("agent=ddpg",)).agent == "ddpg" and tuple(agents.AGENTS) == ("ppo", "ddpg")
  assert runner.agent_module(config.load(None, ())) is ppo
  with pytest.raises(config.ConfigError, match="^agent: got 'sac'; allowed: ppo, ddpg$"):
    config.load(None, ("agent=sac",))
  assert agents.num_envs(config.load(None, ("agent=ddpg", "ddpg.num_envs=3"))) == 3


def test_an_unknown_rule_is_refused_naming_the_field_and_the_registered_ones(recent):
  assert config.load(None, ("starts.buffer=recent",)).starts.buffer == "recent"
  with pytest.raises(
    config.ConfigError,
    match="^starts.buffer: got 'fifo'; allowed: none, flat, episodic, learnability, novelty, recent$",
  ):
    config.load(None, ("starts.buffer=fifo",))
