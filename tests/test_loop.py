"""The training loop PPO and DDPG share: chunk arithmetic, and short runs pinned to their exact metrics
and final states.

The pins guard refactors of the loop and the agents: `jax.jit(algo.train)` of a tiny run must
give these exact values (float32, XLA:CPU of jaxlib 0.10.2), one set per XLA backend optimisation level
(`0`, the quick suite's, and XLA's `default`, `make test-all`'s: tests/conftest.py). The readable part is each chunk's
evaluation return and training steps; the digest covers every metric and every leaf of the final
training state (dtypes and shapes included). A change here is a change of behaviour; on another
CPU or jaxlib, XLA may round differently. To see the values to pin, run this file twice with
`PIN_PRINT=1 pytest -s -m ''`: once as it is (level 0) and once with `MJX_STARTS_TEST_XLA_OPT=default`.
`make test` runs the PPO parity pin; the flat-buffer PPO and DDPG pins are `slow` (CI runs them at the
default level; `pytest -m slow tests/test_loop.py` at level 0).
Another explicit `--xla_backend_optimization_level` in XLA_FLAGS skips the pins (none taken there).
"""

import hashlib
import os

import jax
import numpy as np
import pytest
from tiny import DDPG_EPISODIC, PPO_FLAT, PPO_PARITY

import envs
from mjx_starts import config, ddpg, loop, ppo

PINNED_HERE = pytest.mark.skipif(
  jax.default_backend() != "cpu" or jax.__version__ != "0.10.2", reason="values pinned on XLA:CPU of jax 0.10.2"
)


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


def _digest(tree) -> str:
  h = hashlib.sha256()
  for path, leaf in _pinned_leaves(tree):
    a = np.asarray(jax.random.key_data(leaf) if jax.dtypes.issubdtype(leaf.dtype, jax.dtypes.prng_key) else leaf)
    h.update(f"{jax.tree_util.keystr(path)}{a.dtype}{a.shape}".encode())
    h.update(np.ascontiguousarray(a).tobytes())
  return h.hexdigest()


def _run(agent, overrides):
  cfg = config.load(None, overrides)
  algo = agent.make(cfg, envs.make(cfg.env))
  ts, metrics = jax.jit(algo.train)(jax.random.PRNGKey(3))
  got = {
    "eval_return": np.asarray(metrics["eval_return"]).tolist(),
    "steps": np.asarray(metrics["steps"]).tolist(),
    "metrics": _digest({k: v for k, v in metrics.items() if k not in ADDED_METRICS}),
    "state": _digest(ts),
  }
  if os.environ.get("PIN_PRINT"):
    print(repr(got))
  return got


def test_chunk_counts_reach_total_steps_in_whole_chunks():
  cfg = config.load(None, ("total_steps=1000", "eval.every=300"))
  assert loop.chunk_counts(cfg, 128) == (2, 4)  # 300 // 128 iterations a chunk; 4 x 256 >= 1000 steps
  assert loop.chunk_counts(cfg, 512) == (1, 2)  # at least one iteration a chunk
  assert loop.chunk_counts(cfg, 2000) == (1, 1)


@PINNED_HERE
@pytest.mark.parametrize(
  "agent, overrides, expect",
  [
    pytest.param(
      ppo,
      PPO_FLAT,
      {
        "default": {
          "eval_return": [-21.938209533691406, -24.91103744506836],
          "steps": [512, 1024],
          "metrics": "44841f0dda4b23f65021ad73eaeb108d8eaa82ff0debdb21e8a30850725d28d9",
          "state": "e244ea04ffb1aa34f871dded6a80009f3619a4c604dcde85633de5b8bb8ee89a",
        },
        "0": {
          "eval_return": [-21.93821144104004, -24.91103744506836],
          "steps": [512, 1024],
          "metrics": "59d3e3815fb6e541d1be7f99fd9448beae4a28a4cd82d3fbfe668aca00989d10",
          "state": "e8b0c142c280ad3009ba24577a41d72af5d03f39d8c40c369d6cbaf4c0ebafd3",
        },
      },
      marks=pytest.mark.slow,  # 30-70 s: CI runs it at XLA's default level; `pytest -m slow` at level 0
    ),
    (
      ppo,
      PPO_PARITY,
      {
        "default": {
          "eval_return": [-21.918859481811523, -24.477201461791992],
          "steps": [256, 512],
          "metrics": "86b7abb561ded41cc1bb743d26ca1d69369ce261ff571aa6405edc2e57edd389",
          "state": "17ff42bc25e2dc1e8516fd85a38962090716437b86629a5a506d03bd6ab57403",
        },
        "0": {
          "eval_return": [-21.918859481811523, -24.47719955444336],
          "steps": [256, 512],
          "metrics": "f40b83806e4f62afb839ecb8f029b35ab6eea0b70a48f97b08a0caee05c45fd8",
          "state": "cd36b9aa7cc959daa50dd795b52cf0b7f9685b38ecee7194eb9d29bd99377675",
        },
      },
    ),
    pytest.param(
      ddpg,
      DDPG_PARAM_NOISE,
      {
        "default": {
          "eval_return": [-27.156951904296875, -42.628623962402344],
          "steps": [400, 800],
          "metrics": "3db76a4ee30d09bf3e66e32927314150547b4c089c5555089de8af838a2877a5",
          "state": "d0a6134f4ed412565593efacdfe316ae7aa40be6bf144ad9b258a003702f385b",
        },
        "0": {
          "eval_return": [-27.156951904296875, -42.628623962402344],
          "steps": [400, 800],
          # Re-pinned when `Restarter.step` was split into record/restart (2026-12-18): XLA's level 0 then
          # rounds DDPG's updates differently in the last bits (up to 1.5e-8 in the actor's Adam moments);
          # the env and restart values are unchanged, and the level-`default` pin above still holds.
          # Again when the rollout gained its original-start metrics (2026-12-19): the new reductions change
          # level 0's code for the critic's step, up to 3e-8 in 19 of 414 leaves (critic and its Adam moments).
          "metrics": "6eebd97d59c3fee98a3076ccafde63d76d6b8f3c011dac0fccdc962985a018e9",
          "state": "ec142805dd77541f6007a9b7852d96fc5471e07b3af13a5919753ef6f7cc70ea",
        },
      },
      marks=pytest.mark.slow,
    ),
  ],
  ids=["ppo_flat", "ppo_parity", "ddpg_episodic"],
)
def test_short_run_gives_exactly_the_pinned_metrics_and_state(agent, overrides, expect, xla_opt_level):
  level = xla_opt_level
  if level not in expect:
    pytest.skip(f"values pinned at XLA backend optimisation levels {sorted(expect)}, not {level}")
  assert _run(agent, overrides) == expect[level]
