"""Test setup: the project's XLA:CPU flags (mjx_starts/runtime.py) before JAX starts; CPU only.

The suite is compile-bound (most tests compile a small MJX program and run it for a few steps), so it
compiles with XLA's backend optimisation level 0 unless `MJX_STARTS_TEST_XLA_OPT` says otherwise:
measured on 2 idle cores, `tests/test_thrower.py` takes 65 s instead of 102 s, while a compiled
training chunk runs ~2x slower. `make test` uses level 0; `make test-all` (CI, with the long `slow`
end-to-end runs, which are run-bound) sets `MJX_STARTS_TEST_XLA_OPT=default`, XLA's own level. Values
pinned bit for bit (tests/test_loop.py) are pinned under both. The suite runs on one host device.
"""

import os

import pytest

os.environ.setdefault("JAX_PLATFORMS", "cpu")

from mjx_starts import runtime  # noqa: E402

OPT_ENV = "MJX_STARTS_TEST_XLA_OPT"
_level = os.environ.get(OPT_ENV, "0")
if _level not in ("0", "default"):
  raise SystemExit(f"{OPT_ENV}: got {_level!r}; allowed: 0, default")
# One host device (not one per core, the default): the suite's pinned values and compile times are those of
# one-device programs. tests/test_sharding.py runs the several-device cases in a subprocess of its own.
_extra = {runtime.DEVICE_COUNT: "1"}
runtime.configure(_extra if _level == "default" else {**_extra, "xla_backend_optimization_level": _level})


@pytest.fixture(scope="session")
def xla_opt_level() -> str:
  """XLA:CPU's backend optimisation level in force: '0' (the quick suite's), 'default', or another explicit
  value of `--xla_backend_optimization_level` (a user's own XLA_FLAGS win over ours)."""
  for flag in os.environ.get("XLA_FLAGS", "").split():
    name, _, value = flag.lstrip("-").partition("=")
    if name == "xla_backend_optimization_level":
      return value
  return "default"


# The heaviest files first, so that pytest-xdist's `--dist loadfile`, which hands out files in collection
# order, does not end with one worker on a long file while the other idles. The weights: seconds summed over
# a file's quick tests, run serially on the 2-core host (only their order matters). Files not named keep
# their order, after these.
HEAVY_FIRST = (
  "test_restarts.py",  # ~36 (serial, idle, 2026-12-22, after that day's slow moves)
  "test_buffers.py",  # ~36
  "test_ddpg.py",  # ~34
  "test_fetch_reach.py",  # ~24
  "test_thrower.py",  # ~16
  "test_brax_starts.py",  # ~18
  "test_loop.py",  # ~18
  "test_examples.py",  # ~16
  "test_fetch_reach_joints.py",  # ~15
  "test_runtime.py",  # ~11
)


def pytest_collection_modifyitems(config, items):
  rank = {name: i for i, name in enumerate(HEAVY_FIRST)}
  items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: a file's tests keep their order
