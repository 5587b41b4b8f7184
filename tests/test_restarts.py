"""Reset-by-scatter: ratios, horizons, truncation flags, final observations, fresh original starts."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from mjx_starts import buffers, restarts

N, STEPS, HORIZON = 16, 160, 4
PUSHED = slice(12, 16)  # these slots always push +x, so they leave the arena and terminate


def _run(cfg, ratios, steps=STEPS, env_name="point_mass", buffer=None, key=0, n_envs=N):
  """Scan `steps` steps with random actions, vmapped over `ratios`; flat buffers get every visited state."""
  env = envs.make(env_name)
  buffer = buffer or buffers.flat(512)
  r = restarts.Restarter(env, cfg, n_envs, buffer)

  def one(ratio, key):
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
      out = dict(tr, reset_obs=rs.env.obs, obs_before=obs_before, horizon=rs.horizon, t_next=rs.t,
                 started_from_buffer=rs.from_buffer)
      out.pop("metrics"); out.pop("snap", None)
      return (rs, buf, n + n_envs), out
    return jax.lax.scan(body, (rs, buf, 0), jax.random.split(key, steps))[1]

  keys = jax.random.split(jax.random.PRNGKey(key), len(ratios))
  return jax.tree.map(np.asarray, jax.jit(jax.vmap(one))(jnp.asarray(ratios, jnp.float32), keys))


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


def test_episodes_mode_share_of_buffered_restarts_converges_to_ratio():
  ratio = 0.3
  tr = _run(restarts.Config(buffer="flat", mode="episodes", horizon=1, min_fill=8), [ratio], steps=240,
            n_envs=64)
  done = (tr["done"][0] > 0)[40:]
  share = tr["started_from_buffer"][0][40:][done].mean()
  n = done.sum()
  assert n > 300
  assert abs(share - ratio) < 4 * np.sqrt(ratio * (1 - ratio) / n)


def test_episodic_buffer_starts_run_for_T_minus_t():
  epi = buffers.episodic(num_main=4, num_sub=2, max_len=50)
  tr = _run(restarts.Config(buffer="episodic", min_fill=1), [0.5], steps=200, env_name="point_mass_sparse",
            buffer=epi)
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
  with pytest.raises(ValueError, match="restarts.mode.*slots, episodes"):
    restarts.Config(mode="sometimes")
  with pytest.raises(ValueError, match="restarts.buffer.*none, flat, episodic"):
    restarts.Config(buffer="fifo")
  with pytest.raises(ValueError, match="restarts.horizon"):
    restarts.Config(horizon=0)
