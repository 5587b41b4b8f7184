"""The training loop PPO and DDPG share: chunk arithmetic, and short runs pinned to their metrics and final
states, leaf by leaf, within a stated tolerance.

The pins guard refactors of the loop and the agents: `jax.jit(algo.train)` of a tiny run must give, for
every metric and every leaf of the final training state (dtypes and shapes exactly), the values stored in
`tests/pins/<id>.npz`. Why not bits: the bits of a float32 program are a property of one machine's code
path, not of the program. The same pins, taken as sha256 digests on an AMD EPYC (AVX2), failed on an Intel
Xeon with AVX-512 (issue 38), and XLA's level 0 (`make test`) and default level (`make test-all`) round
differently too. Bit-exactness stays where it is a property of every machine: the same program run
twice (`test_the_same_run_twice_gives_the_same_bits`), a resume (test_checkpoint), Brax's wrapper at
ratio 0 (test_brax_starts).

The tolerance (`ATOL`, `RTOL`), and why it is the right one: per float leaf,
max |got - pinned| <= ATOL + RTOL * max |pinned|. Measured on this project's Intel Xeon (AVX-512, 2 cores,
jaxlib 0.10.2) over the XLA:CPU code paths of `CODE_PATHS_CHECKED` against the pins (taken at XLA's default
level with AVX-512): state leaves moved by at most 3e-6 of their largest magnitude, and the worst leaf of
all, PPO's `policy_loss` (a mean of terms that nearly cancel), by 4.1e-8 absolute; that is 0.041 of the
allowed deviation, a 25x margin. The evaluation returns agree with the AMD machine's old readable pins to
float32 rounding (`READABLE`). A change of behaviour moves the leaves by far more: a learning rate 1.01x the
pinned one exceeds the tolerance 24x (`test_the_pins_see_a_small_change`; 1.001x still exceeds it 2.4x),
some 600x what the code paths do. Integer and boolean leaves (step counts, PRNG keys, buffer indices and
admissions) must be equal; on every path checked they are.

To re-take the pins after a deliberate change of behaviour: `PIN_WRITE=1 pytest -m '' tests/test_loop.py
-k pinned` with `MJX_STARTS_TEST_XLA_OPT=default`, then run it at level 0 too (it must pass there).
`make test` runs the PPO parity pin; the flat-buffer PPO and DDPG pins are `slow` (CI runs them).
Another explicit `--xla_backend_optimization_level` in XLA_FLAGS is compared with the same tolerance.
"""

import functools
import os
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np
import pytest
from tiny import DDPG_EPISODIC, PPO_FLAT, PPO_PARITY

import envs
from mjx_starts import config, ddpg, loop, ppo

PINNED_HERE = pytest.mark.skipif(
  jax.default_backend() != "cpu" or jax.__version__ != "0.10.2", reason="values pinned on XLA:CPU of jax 0.10.2"
)
PINS = Path(__file__).parent / "pins"
ATOL, RTOL = 1e-6, 1e-4
# The XLA:CPU code paths the pins have been checked on (see the docstring), each a (level, extra XLA_FLAGS).
CODE_PATHS_CHECKED = {
  "Intel Xeon, AVX-512 (2026-12-21)": [
    ("default", ""),
    ("0", ""),
    ("default", "--xla_cpu_max_isa=AVX2"),
    ("default", "--xla_cpu_max_isa=SSE4_2"),
  ],
}


# The DDPG as the pin was taken (before the SB3-style defaults): parameter noise, orthogonal, layer-normed actor.
DDPG_PARAM_NOISE = DDPG_EPISODIC + ddpg.PARAM_NOISE_OVERRIDES


# Fields renamed since the pins were taken: digested under their pinned names, in the pinned order.
PINNED_NAMES = {"start_buffer": "buffer"}
# Diagnostic metrics added since the pins were taken (they change no other value): left out of the digest.
ADDED_METRICS = (
  "action_abs_mean",
  "action_saturated",
  "train_episode_return_original",
  "train_episodes_original",
  "train_success_original",
)


def _pinned_leaves(tree):
  """(path, leaf) of `tree` as when the pins were taken: top-level fields renamed back
  (`PINNED_NAMES`) and, since chex dataclasses flatten their fields in name order, reordered so."""
  leaves = jax.tree_util.tree_flatten_with_path(tree)[0]
  if not isinstance(tree, loop.TrainState):
    return leaves
  renamed = [((jax.tree_util.GetAttrKey(PINNED_NAMES.get(p[0].name, p[0].name)),) + p[1:], x) for p, x in leaves]
  return sorted(renamed, key=lambda item: item[0][0].name)  # stable: a field's own leaves keep their order


def _arrays(metrics, state) -> dict:
  """Every pinned leaf as a numpy array, named `metrics...` or `state...` by its path (PRNG keys as their data)."""
  out = {}
  for prefix, tree in (("metrics", {k: v for k, v in metrics.items() if k not in ADDED_METRICS}), ("state", state)):
    for path, leaf in _pinned_leaves(tree):
      key_data = jax.dtypes.issubdtype(leaf.dtype, jax.dtypes.prng_key)
      out[prefix + jax.tree_util.keystr(path)] = np.asarray(jax.random.key_data(leaf) if key_data else leaf)
  return out


def mismatches(got: dict, pinned: dict, atol: float = ATOL, rtol: float = RTOL) -> list[str]:
  """The leaves of `got` that differ from `pinned`: other names, dtypes or shapes; integers or booleans not
  equal; floats beyond atol + rtol * (the pinned leaf's largest magnitude). Empty when they agree."""
  bad = [f"{k}: missing" for k in pinned if k not in got] + [f"{k}: not pinned" for k in got if k not in pinned]
  for k in sorted(set(got) & set(pinned)):
    x, ref = got[k], pinned[k]
    if x.dtype != ref.dtype or x.shape != ref.shape:
      bad.append(f"{k}: {x.dtype}{x.shape}, pinned {ref.dtype}{ref.shape}")
    elif x.dtype.kind not in "fc":
      if not np.array_equal(x, ref):
        bad.append(f"{k}: {int(np.sum(x != ref))} of {x.size} values differ")
    else:
      err = float(np.max(np.abs(x.astype(np.float64) - ref), initial=0.0))
      allowed = atol + rtol * float(np.max(np.abs(ref), initial=0.0))
      if not err <= allowed:  # NaN fails too
        bad.append(f"{k}: off by {err:.3g}, allowed {allowed:.3g}")
  return bad


@functools.lru_cache(maxsize=None)  # one compile per run in this worker (pytest-xdist keeps a file on one)
def _compiled(agent, overrides):
  cfg = config.load(None, overrides)
  return jax.jit(agent.make(cfg, envs.make(cfg.env)).train)


def _run(agent, overrides) -> dict:
  ts, metrics = _compiled(agent, overrides)(jax.random.PRNGKey(3))
  return _arrays(metrics, ts)


def _pinned(name: str) -> dict:
  with np.load(PINS / f"{name}.npz") as f:
    return dict(f)


def test_chunk_counts_reach_total_steps_in_whole_chunks():
  cfg = config.load(None, ("total_steps=1000", "eval.every=300"))
  assert loop.chunk_counts(cfg, 128) == (2, 4)  # 300 // 128 iterations a chunk; 4 x 256 >= 1000 steps
  assert loop.chunk_counts(cfg, 512) == (1, 2)  # at least one iteration a chunk
  assert loop.chunk_counts(cfg, 2000) == (1, 1)


# Each chunk's training steps and greedy evaluation return as pinned on the AMD machine (XLA's default level):
# readable, and a check across machines (the Intel Xeon agrees to float32 rounding).
READABLE = {
  "ppo_flat": {"steps": [512, 1024], "eval_return": [-21.938209533691406, -24.91103744506836]},
  "ppo_parity": {"steps": [256, 512], "eval_return": [-21.918859481811523, -24.477201461791992]},
  "ddpg_episodic": {"steps": [400, 800], "eval_return": [-27.156951904296875, -42.628623962402344]},
}
CASES = {"ppo_flat": (ppo, PPO_FLAT), "ppo_parity": (ppo, PPO_PARITY), "ddpg_episodic": (ddpg, DDPG_PARAM_NOISE)}
SLOW = ("ppo_flat", "ddpg_episodic")  # 30-70 s each: CI runs them at XLA's default level; `pytest -m slow` at level 0


@PINNED_HERE
@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow if n in SLOW else ()) for n in CASES])
def test_short_run_gives_the_pinned_metrics_and_state(name):
  agent, overrides = CASES[name]
  got = _run(agent, overrides)
  if os.environ.get("PIN_WRITE"):
    PINS.mkdir(exist_ok=True)
    np.savez_compressed(PINS / f"{name}.npz", **got)
  assert mismatches(got, _pinned(name)) == []
  # The readable part: each chunk's training steps and greedy evaluation return (as pinned on the AMD machine).
  assert got["metrics['steps']"].tolist() == READABLE[name]["steps"]
  np.testing.assert_allclose(got["metrics['eval_return']"], READABLE[name]["eval_return"], rtol=1e-6)


def test_the_same_run_twice_gives_the_same_bits():
  """Bit-exact where it holds on every machine: one program, run twice, gives the same bits."""
  first, second = _run(ppo, PPO_PARITY), _run(ppo, PPO_PARITY)
  assert mismatches(second, first, atol=0.0, rtol=0.0) == []


@PINNED_HERE
@pytest.mark.slow
def test_the_pins_see_a_small_change():
  """The tolerance is far below what a change of behaviour does: a learning rate 1.01x the pinned one."""
  got = _run(ppo, PPO_PARITY + ("ppo.learning_rate=1.01e-4",))
  assert config.load(None, PPO_PARITY).ppo.learning_rate == 1e-4
  bad = mismatches(got, _pinned("ppo_parity"))
  assert len(bad) >= 10, bad  # the value net's first layer, Adam's moments, the losses (12 leaves on the Xeon)
  assert mismatches(got, _pinned("ppo_parity"), atol=ATOL * 10, rtol=RTOL * 10) != []  # even at 10x the tolerance


@PINNED_HERE
@pytest.mark.slow
def test_the_pins_hold_on_another_code_path():
  """The PPO parity pin, run again with XLA:CPU capped at SSE4.2 (another code path on any x86-64 CPU:
  it changes this run's bits on the Xeon), so that a pin that holds on one CPU's code path alone is
  caught here before it lands."""
  flags = " ".join(f for f in os.environ.get("XLA_FLAGS", "").split() if "max_isa" not in f)
  env = {**os.environ, "XLA_FLAGS": f"{flags} --xla_cpu_max_isa=SSE4_2".strip()}
  test = f"{__file__}::test_short_run_gives_the_pinned_metrics_and_state[ppo_parity]"
  proc = subprocess.run(
    [sys.executable, "-m", "pytest", "-q", "-p", "no:xdist", "-p", "no:cacheprovider", test],
    env=env,
    capture_output=True,
    text=True,
    timeout=900,
  )
  assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-2000:]
  assert "1 passed" in proc.stdout
