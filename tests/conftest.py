"""Test setup: XLA:CPU flags must be set before JAX starts (see README, "CPU speed")."""
import os

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_use_fusion_emitters=false")
os.environ.setdefault("JAX_PLATFORMS", "cpu")
