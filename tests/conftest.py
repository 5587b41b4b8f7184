"""Test setup: the project's XLA:CPU flags (mjx_starts/runtime.py) before JAX starts; CPU only."""

import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")

from mjx_starts import runtime  # noqa: E402

runtime.configure()
