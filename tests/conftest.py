"""Test setup: the project's XLA:CPU flags (mjx_starts/runtime.py) before JAX starts; CPU only.

The suite is compile-bound (most tests compile a small MJX program and run it for a few steps), so it
compiles with XLA's backend optimisation level 0 unless `MJX_STARTS_TEST_XLA_OPT` says otherwise:
measured on 2 idle cores, `tests/test_thrower.py` takes 65 s instead of 102 s, while a compiled
training chunk runs ~2x slower. `make test` uses level 0; `make test-all` (CI, with the long `slow`
end-to-end runs, which are run-bound) sets `MJX_STARTS_TEST_XLA_OPT=default`, XLA's own level. Values
pinned bit for bit (tests/test_loop.py) are pinned under both.
"""

import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")

from mjx_starts import runtime  # noqa: E402

OPT_ENV = "MJX_STARTS_TEST_XLA_OPT"
_level = os.environ.get(OPT_ENV, "0")
if _level not in ("0", "default"):
  raise SystemExit(f"{OPT_ENV}: got {_level!r}; allowed: 0, default")
runtime.configure(None if _level == "default" else {"xla_backend_optimization_level": _level})
