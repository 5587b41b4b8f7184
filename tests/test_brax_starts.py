"""Start buffers under Brax's trainers (`mjx_starts.brax_starts`): bit-exact with Brax's own wrapper at
ratio 0, evaluation from the original starts only, horizons cut as truncations through Brax's step
counter, buffered starts that are visited states, and clear errors for what the wrapper cannot do."""

import functools
import json
import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.envs.wrappers import training as brax_training
from brax.training import acting
from brax.training.agents.ppo import networks as ppo_networks, train as brax_ppo
from brax.training.agents.sac import networks as sac_networks, train as brax_sac

import envs
from mjx_starts import brax_starts, restarts

N, T = 4, 6
SMALL_PPO = functools.partial(
  ppo_networks.make_ppo_networks, policy_hidden_layer_sizes=(8,), value_hidden_layer_sizes=(8,)
)
PPO_KW = dict(
  num_timesteps=640,
  episode_length=10,
  num_envs=8,
  batch_size=8,
  num_minibatches=2,
  unroll_length=5,
  num_updates_per_batch=1,
  num_evals=1,
  num_eval_envs=4,
  seed=3,
  network_factory=SMALL_PPO,
  run_evals=False,  # the evaluation is tested on its own (test_brax_evaluation_counts_only_...)
)


def _scan(wrapped, steps, key=0):
  """Reset and `steps` steps of the wrapped env [N] with random actions: (reset state, per-step states)."""

  @jax.jit
  def run(key):
    k0, k1 = jax.random.split(key)
    state = wrapped.reset(jax.random.split(k0, N))

    def body(s, k):
      s = wrapped.step(s, jax.random.uniform(k, (N, 2), minval=-1, maxval=1))
      return s, s

    return state, jax.lax.scan(body, state, jax.random.split(k1, steps))[1]

  return run(jax.random.PRNGKey(key))


def _wrap(cfg, env_name="point_mass_far", **kw):
  return brax_starts.wrap_env_fn(cfg, **kw)(envs.make(env_name), episode_length=T)


def _first_state_env():
  return envs.make("point_mass", start=(0.97, 0.0), start_noise=0.02)  # pushed right, it terminates in a few steps


def test_ratio_0_with_brax_reset_rule_steps_bit_exactly_as_brax_own_wrapper():
  """With Brax's reset rule (the first state again), ratio 0 and no buffer, the wrapped env is Brax's own:
  30 steps of 8 envs with resets by time limit and by termination give the same states bit for bit. (That
  Brax's PPO then trains the same through either wrapper is the next test, `slow`: it compiles two
  trainings.)"""
  env = _first_state_env()
  actions = jax.random.uniform(jax.random.PRNGKey(1), (30, 8, 2), minval=-1, maxval=1).at[:, :4, 0].set(1.0)

  def rollout(wrap):
    wrapped = wrap(env, episode_length=10)

    @jax.jit
    def run(key):
      state = wrapped.reset(jax.random.split(key, 8))
      return jax.lax.scan(lambda s, a: (wrapped.step(s, a),) * 2, state, actions)[1]

    out = run(jax.random.PRNGKey(2))
    return out.pipeline_state, out.obs, out.reward, out.done, out.info["steps"], out.info["truncation"]

  theirs, ours = rollout(brax_training.wrap), rollout(brax_starts.wrap_env_fn(restarts.Config(), originals="first"))
  done = np.asarray(theirs[3])
  assert done.sum() >= 8 and (np.asarray(theirs[5])[done > 0] == 0).any()  # terminations and truncations both
  assert all(
    np.array_equal(np.asarray(a), np.asarray(b)) for a, b in zip(jax.tree.leaves(theirs), jax.tree.leaves(ours))
  )


# Two Brax PPO trainings compile (~40 s on 2 cores): CI runs it (make test-all); make test has the stepping above.
@pytest.mark.slow
def test_ratio_0_with_brax_reset_rule_trains_as_brax_own_wrapper():
  """Brax's PPO through either wrapper (ours at ratio 0 with Brax's reset rule), same seed, ends at the
  same parameters and normaliser to float32 rounding (integers exactly). Why not bits: the two training
  programs differ (ours carries the restart's ops at ratio 0), so XLA fuses PPO's update around the env
  step differently; on one host device (the suite's since 2026-12-21; before, `import mjx_starts` had
  silently given it one per core) they differ by at most 1.1e-7 of a leaf's largest magnitude on the Xeon
  (XLA level 0; bit for bit at the default level); 1e-5 is allowed. A wrong reset or step changes the
  rollouts, and with them every parameter, by orders of magnitude more."""
  env = _first_state_env()
  _, theirs, _ = brax_ppo.train(env, **PPO_KW)
  _, ours, _ = brax_ppo.train(env, wrap_env_fn=brax_starts.wrap_env_fn(restarts.Config(), originals="first"), **PPO_KW)
  assert jax.tree.structure(theirs) == jax.tree.structure(ours)
  for a, b in zip(jax.tree.leaves(theirs), jax.tree.leaves(ours)):
    a, b = np.asarray(a), np.asarray(b)
    assert a.dtype == b.dtype and a.shape == b.shape
    if a.dtype.kind == "f":
      np.testing.assert_allclose(b, a, rtol=0, atol=1e-5 * float(np.max(np.abs(a), initial=0.0)))  # of the leaf
    else:
      np.testing.assert_array_equal(b, a)


# A wrapped scan of its own compiles (~20 s): CI runs it (make test-all); make test covers the restart in test_restarts.
@pytest.mark.slow
def test_flat_starts_are_visited_states_cut_after_their_horizon_as_truncations():
  cfg = restarts.Config(buffer="flat", ratio=0.5, horizon=2, capacity=64)
  first, states = _scan(_wrap(cfg), 40)
  done = np.asarray(states.done) > 0  # [steps, N]
  buffered = np.asarray(states.metrics["starts_buffered_per_step"]) > 0  # of the episode the step belongs to
  steps, trunc = np.asarray(states.info["steps"]), np.asarray(states.info["truncation"])
  length = np.asarray(states.info["episode_metrics"]["length"])
  # Slots 0-1 restart from the buffer (ratio 0.5 of 4), slots 2-3 never do.
  assert buffered[:, :2].any() and not buffered[:, 2:].any()
  # point_mass_far has walls, no terminations: every episode ends by a truncation at T on Brax's step
  # counter; a buffered one after its horizon of 2 steps (its counter starts at T - 2).
  assert (trunc[done] == 1).all() and (steps[done] == T).all()
  assert set(length[done & buffered].tolist()) == {2.0}
  assert set(length[done & ~buffered].tolist()) == {float(T)}
  # A done step returns the next start; each buffered one is a state acted in at an earlier step.
  obs = np.concatenate([np.asarray(first.obs)[None], np.asarray(states.obs)])  # obs[k]: acted in at step k
  starts = [(i, j) for i, j in zip(*np.nonzero(done[:-1])) if buffered[i + 1, j]]
  assert len(starts) >= 10
  for i, j in starts:
    before = {o.tobytes() for o in obs[: i + 1].reshape(-1, obs.shape[-1])}
    assert obs[i + 1, j].tobytes() in before


# A wrapped scan of its own compiles (~20 s): CI runs it (make test-all); make test covers h = T - t in test_restarts.
@pytest.mark.slow
def test_episodic_starts_run_for_h_equals_T_minus_t():
  cfg = restarts.Config(buffer="episodic", ratio=0.5, num_main=4, num_sub=2)
  _, states = _scan(_wrap(cfg), 48)
  done = np.asarray(states.done) > 0
  buffered = np.asarray(states.metrics["starts_buffered_per_step"]) > 0
  length = np.asarray(states.info["episode_metrics"]["length"])
  t0 = np.asarray(states.info["starts"].origin.t0)  # after step i: the origin of the episode then running
  ends = np.argwhere(done & buffered)
  assert len(ends) >= 4 and (t0[ends[:, 0] - 1, ends[:, 1]] > 0).any()
  assert (length[done & buffered] + t0[ends[:, 0] - 1, ends[:, 1]] == T).all()
  assert (np.asarray(states.info["steps"])[done] == T).all()


# Brax's Evaluator compiles its own unroll (~18 s on 2 cores): CI runs it (make test-all).
@pytest.mark.slow
def test_brax_evaluation_counts_only_episodes_from_original_starts():
  """Brax wraps its evaluation env with the same function; its Evaluator resets and counts each env's
  first episode. With every slot restarting from the buffer, the metrics equal those of Brax's own
  wrapper, and the buffered-step share of the evaluated episodes is 0 (while in the same unroll, the
  later episodes do start from the buffer)."""
  cfg = restarts.Config(buffer="flat", ratio=1.0, horizon=3)
  # Started near the right edge and pushed right at full force, it leaves the arena and terminates within
  # a few steps, so the 20-step unroll holds several episodes per env.
  env = envs.make("point_mass", start=(0.85, 0.0), start_noise=0.05)
  policy = lambda params: lambda obs, key: (jnp.full(obs.shape[:-1] + (2,), params), {})  # noqa: E731

  def evaluate(wrap):
    ev = acting.Evaluator(wrap(env, episode_length=20, action_repeat=1), policy, 8, 20, 1, jax.random.PRNGKey(5))
    return ev.run_evaluation(jnp.float32(1.0), {}), ev._eval_state_to_donate  # the evaluation's last state

  (ours, last), (theirs, _) = evaluate(brax_starts.wrap_env_fn(cfg)), evaluate(brax_training.wrap)
  assert ours["eval/episode_starts_buffered_per_step"] == 0.0
  for k, v in theirs.items():
    if not k.startswith("eval/") or "time" in k or "sps" in k or "walltime" in k:
      continue
    assert np.array_equal(v, ours[k]), k
  # ... while in the same unroll, after those first episodes, the envs did restart from the buffer.
  assert np.asarray(last.info["starts"].from_buffer).all()
  assert np.asarray(last.info["starts_buffer"].writes) > 8


@pytest.mark.slow  # Brax SAC's programs compile for ~40 s on 2 cores
def test_brax_sac_trains_through_the_wrapper_with_an_episodic_buffer():
  env = envs.make("point_mass_far")
  cfg = restarts.Config(buffer="episodic", ratio=0.5, num_main=4, num_sub=2)
  seen = []
  make_policy, params, metrics = brax_sac.train(
    env,
    num_timesteps=400,
    episode_length=T,
    num_envs=4,
    batch_size=16,
    min_replay_size=32,
    max_replay_size=512,
    grad_updates_per_step=1,
    num_evals=2,
    num_eval_envs=4,
    network_factory=functools.partial(sac_networks.make_sac_networks, hidden_layer_sizes=(8,)),
    wrap_env_fn=brax_starts.wrap_env_fn(cfg),
    progress_fn=lambda step, m: seen.append(m),
    seed=1,
  )
  assert metrics["eval/episode_starts_buffered_per_step"] == 0.0
  assert np.isfinite(metrics["eval/episode_reward"])


@pytest.mark.parametrize(
  "cfg, kw, field",
  [
    (restarts.Config(buffer="flat", prioritized=True), {}, "starts.prioritized"),
    (restarts.Config(), {"originals": "same"}, "originals"),
  ],
)
def test_what_the_wrapper_cannot_do_is_refused_naming_the_field(cfg, kw, field):
  with pytest.raises(ValueError, match=rf"^{field}: got .*; allowed: "):
    brax_starts.wrap_env_fn(cfg, **kw)


def test_unrealisable_ratio_per_device_and_unsupported_brax_options_are_refused():
  wrap = brax_starts.wrap_env_fn(restarts.Config(buffer="flat", ratio=0.5))
  with pytest.raises(ValueError, match=r"^action_repeat: got 2; allowed: 1"):
    wrap(envs.make("point_mass"), episode_length=T, action_repeat=2)
  with pytest.raises(ValueError, match=r"^randomization_fn: "):
    wrap(envs.make("point_mass"), episode_length=T, randomization_fn=lambda sys: (sys, None))
  wrapped = wrap(envs.make("point_mass"), episode_length=T)
  with pytest.raises(ValueError, match=r"^starts.ratio: got 0.5 with envs per device = 3"):
    jax.eval_shape(wrapped.reset, jax.random.split(jax.random.PRNGKey(0), 3))


PMAP_SCRIPT = textwrap.dedent("""
    import json
    import jax, jax.numpy as jnp, numpy as np
    import envs
    from brax.training.agents.ppo import networks, train as ppo
    from mjx_starts import brax_starts, restarts
    assert len(jax.devices()) == 2, jax.devices()
    cfg = restarts.Config(buffer="flat", ratio=0.5, horizon=3, capacity=64)
    wrap = brax_starts.wrap_env_fn(cfg)
    # One buffer per device: Brax's layout, envs [devices, envs per device].
    wrapped = wrap(envs.make("point_mass_far"), episode_length=6)
    state = jax.pmap(wrapped.reset, axis_name="i")(jax.random.split(jax.random.PRNGKey(0), 8).reshape(2, 4, -1))
    step = jax.pmap(lambda s: wrapped.step(s, jnp.zeros((4, 2))), axis_name="i")
    for _ in range(5):
        state = step(state)
    out = {"writes": np.asarray(state.info["starts_buffer"].writes).tolist()}
    # The compat device_put_replicated: one copy per device, shard i on device i.
    rep = jax.device_put_replicated({"a": jnp.arange(3.0)}, jax.devices())["a"]
    shards = rep.addressable_shards
    out["replicated"] = [[str(s.device) for s in shards] == [str(d) for d in jax.devices()], rep.shape == (2, 3),
                         all(np.array_equal(s.data[0], np.arange(3.0)) for s in shards)]
    # Brax's PPO over both devices (the compat device_put_replicated and Brax's _unpmap).
    seen = []
    _, params, metrics = ppo.train(envs.make("point_mass_far"), num_timesteps=1280, episode_length=6, num_envs=8,
        batch_size=8, num_minibatches=2, unroll_length=5, num_updates_per_batch=1, num_evals=2, num_eval_envs=4,
        network_factory=lambda *a, **k: networks.make_ppo_networks(*a, policy_hidden_layer_sizes=(8,),
                                                                   value_hidden_layer_sizes=(8,), **k),
        wrap_env_fn=wrap, log_training_metrics=True, progress_fn=lambda s, m: seen.append(m), seed=0)
    out["eval_buffered"] = float(metrics["eval/episode_starts_buffered_per_step"])
    out["train_buffered"] = max(float(m.get("episode/starts_buffered_per_step", 0.0)) for m in seen)
    try:
        ppo.train(envs.make("point_mass_far"), num_timesteps=1280, episode_length=6, num_envs=8, batch_size=8,
                  num_minibatches=2, unroll_length=5, num_updates_per_batch=1, num_evals=2, num_resets_per_eval=1,
                  wrap_env_fn=wrap, seed=0)
        out["late_reset"] = "accepted"
    except ValueError as e:
        out["late_reset"] = str(e)
    print("RESULT" + json.dumps(out))
""")


@pytest.mark.slow
def test_under_brax_pmap_on_two_devices_each_device_keeps_its_own_buffer():
  # Two host devices as a Brax user has them (importing envs or mjx_starts leaves the device count alone).
  env = {**os.environ, "JAX_PLATFORMS": "cpu"}
  flags = [f for f in env.get("XLA_FLAGS", "").split() if "device_count" not in f]
  env["XLA_FLAGS"] = " ".join(flags + ["--xla_force_host_platform_device_count=2"])
  proc = subprocess.run([sys.executable, "-c", PMAP_SCRIPT], env=env, capture_output=True, text=True, timeout=900)
  assert proc.returncode == 0, proc.stderr[-3000:]
  out = json.loads(proc.stdout.split("RESULT")[-1])
  assert out["replicated"] == [True, True, True]
  assert out["writes"] == [20, 20]  # 4 envs x 5 steps on each device, into that device's own buffer
  assert out["eval_buffered"] == 0.0 and out["train_buffered"] > 0.0
  assert out["late_reset"].startswith("StartsWrapper.reset: a reset of envs that have stepped")


@pytest.mark.slow
@pytest.mark.parametrize("name", ["fetch_reach", "fetch_reach_joints", "thrower", "thrower_hard", "halfcheetah"])
def test_every_env_steps_under_brax_own_wrapper_and_ours(name):
  env = envs.make(name)
  T = 5
  for wrap in (
    brax_training.wrap,
    brax_starts.wrap_env_fn(restarts.Config(buffer="episodic", ratio=0.5, num_main=2, num_sub=1)),
  ):
    wrapped = wrap(env, episode_length=T)
    state = jax.jit(wrapped.reset)(jax.random.split(jax.random.PRNGKey(0), 2))
    step = jax.jit(lambda s: wrapped.step(s, jnp.zeros((2, env.action_size))))
    for _ in range(2 * T):
      state = step(state)
    assert np.isfinite(np.asarray(state.obs)).all() and np.asarray(state.info["steps"]).max() <= T


def test_every_brax_starts_task_has_a_buffer_ratio_its_envs_realise():
  """benchmarks/brax_starts.py's buffer arms: slots mode needs ratio x num_envs (and x num_eval_envs, which
  Brax wraps too) to be whole, or the arm fails only when it starts."""
  import importlib

  sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "benchmarks"))
  try:
    tasks = importlib.import_module("brax_starts").TASKS
  finally:
    sys.path.pop(0)
  for name, (_, _, kw, _, _, starts) in tasks.items():
    for key in ("num_envs", "num_eval_envs"):
      n = kw.get(key, 128)  # Brax's default num_eval_envs
      assert restarts.buffered_slots(starts.ratio, n) == round(starts.ratio * n), (name, key)
