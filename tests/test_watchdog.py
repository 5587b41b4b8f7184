"""The host loop never hangs silently: a chunk that does not return ends the run with a report."""

import json
import os
import subprocess
import sys
import textwrap

import pytest

from mjx_starts import runtime, watchdog

# A run whose second chunk is a compiled program blocked forever in a host callback.
SCRIPT = textwrap.dedent("""
    import sys, threading
    import jax, jax.numpy as jnp, numpy as np
    from mjx_starts import config, runner

    never = threading.Event()

    def block(x):
      never.wait()
      return x

    @jax.jit
    def stuck(x):
      return jax.pure_callback(block, jax.ShapeDtypeStruct(x.shape, x.dtype), x)

    class Algo:
      num_chunks = 3

    calls = []

    def chunk(state):
      calls.append(1)
      x = state["x"] + 1 if len(calls) == 1 else stuck(state["x"])
      return {"x": x}, {"steps": x, "eval_return": x}

    runner.build = lambda cfg: (Algo(), lambda: {"x": jnp.zeros(1)}, chunk, [{"seed": 0, "ratio": 0.0}])
    cfg = config.load(None, ("name=stuck", "chunk_timeout=3"))
    runner.run(cfg, sys.argv[1], progress=False)
    print("returned")
""")


@pytest.mark.slow  # waits out its timeout in a subprocess (~10 s): CI runs it (make test-all)
def test_a_chunk_that_never_returns_ends_the_run_with_a_report(tmp_path):
  proc = subprocess.run(
    [sys.executable, "-c", SCRIPT, str(tmp_path)],
    capture_output=True,
    text=True,
    timeout=300,
    env=dict(os.environ, JAX_PLATFORMS="cpu", XLA_FLAGS=runtime.xla_flags()),
  )
  assert proc.returncode == watchdog.EXIT_CODE, proc.stderr[-2000:]
  assert "returned" not in proc.stdout
  err = proc.stderr
  assert "watchdog: chunk 2 of 3 of run 'stuck' (1 runs vmapped, point_mass, ppo) has not returned after 3 s" in err
  assert "--xla_cpu_enable_concurrency_optimized_scheduler=false" in err
  assert "devices: cpu:cpu" in err
  assert f"last good checkpoint: {tmp_path}/stuck/checkpoints/1" in err
  # The first chunk's results and checkpoint are kept.
  rows = [json.loads(l) for l in open(tmp_path / "stuck" / "metrics.jsonl")]
  assert [r["chunk"] for r in rows] == [1] and rows[0]["steps"] == 1.0
  assert os.listdir(tmp_path / "stuck" / "checkpoints") == ["1"]


def test_limit_rule():
  assert watchdog.limit(None, None) == watchdog.FLOOR_S == 900.0
  assert watchdog.limit(10.0, None) == 900.0  # 20 x 10 s < 15 min
  assert watchdog.limit(100.0, None) == 2000.0  # 20 x the first chunk
  assert watchdog.limit(100.0, 5.0) == 5.0  # a configured limit wins
  assert watchdog.limit(None, 7.0) == 7.0


def test_guard_calls_exit_only_after_the_limit():
  import threading
  import time

  exits = []
  with watchdog.guard(0.2, "quick", exit=exits.append):
    pass
  time.sleep(0.4)
  assert exits == []
  done = threading.Event()
  with watchdog.guard(0.2, "slow", exit=lambda code: (exits.append(code), done.set())):
    assert done.wait(5.0)
  assert exits == [watchdog.EXIT_CODE]


def test_xla_flags_keep_the_users_own_values(monkeypatch):
  monkeypatch.setenv(runtime.CPU_DEVICES_ENV, "3")
  assert runtime.xla_flags("") == (
    "--xla_cpu_use_fusion_emitters=false --xla_cpu_enable_concurrency_optimized_scheduler=false"
    " --xla_force_host_platform_device_count=3"
  )
  mine = "--xla_cpu_use_fusion_emitters=true --xla_force_host_platform_device_count=2"
  assert runtime.xla_flags(mine) == mine + " --xla_cpu_enable_concurrency_optimized_scheduler=false"
  assert runtime.xla_flags("", {"xla_force_host_platform_device_count": "4"}).endswith(
    "--xla_force_host_platform_device_count=4"
  )


@pytest.mark.parametrize("bad", ["chunk_timeout=0", "chunk_timeout=fast"])
def test_chunk_timeout_config_errors(bad):
  from mjx_starts import config

  with pytest.raises(config.ConfigError, match="chunk_timeout"):
    config.load(None, (bad,))
