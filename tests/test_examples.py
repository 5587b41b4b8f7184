"""Every Python block of README.md and docs/, pasted into a fresh script outside the repo, runs as a user
runs it: no environment variable of ours, the suite's XLA_FLAGS removed, on the host devices the machine
gives it.

Importing `envs` or `mjx_starts` must not change the host device count (envs/xla_cpu.py): Brax's trainers
split `num_envs` and their minibatches over every local device, so one device per core, as our entry
points ask for, broke the Brax example on any machine of 2 or more cores. A 4-core machine is simulated
by `os.sched_getaffinity` reporting 4 cores (the count our flags were derived from); 2 and 4 devices are
forced through XLA's own flag, as a user with several devices has them.

Each block runs with the substitutions in `SMALLER` (fewer steps and envs: the suite's time, not the
block's meaning); a substitution that no longer matches its block fails the test, so the two stay in step.
"""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from mjx_starts import runtime

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]

# (page, heading the block follows) -> (old, new) substitutions, each of which must match.
SMALLER = {
  ("README.md", "### The buffers"): [],
  ("docs/environments.md", "## Bring your own env"): [("N = 1000", "N = 10"), ("min_fill=256", "min_fill=16")],
  ("README.md", "### With Brax's trainers"): [("num_timesteps=100_000", "num_timesteps=3_840")],
}
# What each block must print (a check that it did its work, not only that it exited 0).
PRINTS = {
  ("README.md", "### The buffers"): r"^512 4$",
  ("docs/environments.md", "## Bring your own env"): r"^stored 200 envs in buffered episodes 1$",
  ("README.md", "### With Brax's trainers"): r"'eval/episode_starts_buffered_per_step': 0\.0",
}
FOUR_CORES = "import os; os.sched_getaffinity = lambda pid: set(range(4)); import runpy; runpy.run_path('user.py')"


def python_blocks():
  """(page, the heading above it) -> block, for every ```python block of the pages."""
  found = {}
  for page in PAGES:
    heading = None
    text = page.read_text()
    for m in re.finditer(r"^(#+ [^\n]*)$|^```python\n(.*?)^```", text, re.M | re.S):
      if m.group(1):
        heading = m.group(1)
      else:
        found[(str(page.relative_to(ROOT)), heading)] = m.group(2)
  return found


def test_every_python_block_is_run_here():
  assert set(python_blocks()) == set(SMALLER) == set(PRINTS)


def _run_block(tmp_path, where, argv, xla_flags=None):
  block = python_blocks()[where]
  for old, new in SMALLER[where]:
    assert old in block, (where, old)
    block = block.replace(old, new)
  (tmp_path / "user.py").write_text(block)
  env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", runtime.CPU_DEVICES_ENV, runtime.OPT_OUT)}
  env["JAX_PLATFORMS"] = "cpu"
  if xla_flags:
    env["XLA_FLAGS"] = xla_flags
  probe = "; import jax; print('DEVICES', jax.device_count())"
  proc = subprocess.run(
    [sys.executable, "-c", argv + probe], env=env, cwd=tmp_path, capture_output=True, text=True, timeout=900
  )
  assert proc.returncode == 0, proc.stderr[-3000:]
  assert re.search(PRINTS[where], proc.stdout, re.M), proc.stdout[-2000:]
  return int(proc.stdout.split("DEVICES")[-1])


def test_import_leaves_the_device_count_alone_on_a_four_core_machine():
  """What broke the Brax example: `import envs` gave the process one host device per core."""
  code = "import os; os.sched_getaffinity = lambda pid: set(range(4)); import json, envs, mjx_starts, jax\n"
  code += "print(json.dumps([jax.device_count(), os.environ['XLA_FLAGS']]))"
  env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", runtime.CPU_DEVICES_ENV, runtime.OPT_OUT)}
  proc = subprocess.run(
    [sys.executable, "-c", code], env={**env, "JAX_PLATFORMS": "cpu"}, capture_output=True, text=True, timeout=120
  )
  assert proc.returncode == 0, proc.stderr[-3000:]
  count, flags = json.loads(proc.stdout.strip().splitlines()[-1])
  assert count == 1 and runtime.DEVICE_COUNT not in flags
  assert flags.split() == runtime.xla_flags("", devices=False).split()  # the CPU flags alone
  # Our entry points (`configure()`) still ask for one device per core: the count the runner shards over.
  assert f"--{runtime.DEVICE_COUNT}={runtime.cpu_devices()}" in runtime.xla_flags("").split()


# The buffers' block in `make test` (~20 s); Brax's hopper compiles for minutes on 2 cores: `heavy` (kept out
# of CI, whose suite had grown to 36 min; `pytest -m heavy tests/test_examples.py` runs it).
QUICK = [("README.md", "### The buffers")]
BLOCKS = [pytest.param(w, marks=() if w in QUICK else pytest.mark.heavy) for w in SMALLER if "Brax's" not in w[1]]


@pytest.mark.parametrize("where", BLOCKS, ids=lambda w: w[1].strip("# "))
def test_block_runs_as_pasted(tmp_path, where):
  assert _run_block(tmp_path, where, FOUR_CORES) == 1


# Brax's PPO compiles for minutes on 2 cores: CI (`slow`) runs the count that broke the pasted example
# (2 host devices, as on a 2-core laptop); 1 and 4 are `heavy`.
@pytest.mark.slow
@pytest.mark.parametrize(
  "devices", [pytest.param(1, marks=pytest.mark.heavy), 2, pytest.param(4, marks=pytest.mark.heavy)]
)
@pytest.mark.parametrize("where", [w for w in SMALLER if "Brax's" in w[1]], ids=lambda w: w[0])
def test_brax_block_runs_as_pasted_on_any_device_count(tmp_path, where, devices):
  flags = None if devices == 1 else f"--{runtime.DEVICE_COUNT}={devices}"
  assert _run_block(tmp_path, where, FOUR_CORES, flags) == devices
