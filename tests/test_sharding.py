"""Distribution over devices with jax.sharding: sharded seed sweeps and data-parallel envs equal the
one-device runs (up to float reduction order); the default device count; the LAPACK guard.

Runs in a subprocess with 4 host devices (`--xla_force_host_platform_device_count=4` must be set
before JAX starts; the rest of the suite runs on one device: tests/conftest.py).
"""

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from mjx_starts import runtime

SCRIPT = textwrap.dedent("""
    import json, sys
    import jax
    from mjx_starts import config, runner
    assert len(jax.devices()) == 4, jax.devices()
    ppo = ("env=point_mass", "total_steps=1024", "eval.every=512", "eval.episodes=2", "ppo.num_envs=4",
           "ppo.unroll_length=32", "ppo.num_minibatches=2", "ppo.update_epochs=1", "ppo.hidden=[8]",
           "starts.buffer=flat", "starts.ratio=0.25", "starts.horizon=4", "starts.capacity=64")
    ddpg = ("env=point_mass", "agent=ddpg", "total_steps=400", "eval.every=200", "eval.episodes=2",
            "ddpg.num_envs=4", "ddpg.steps_per_update=10", "ddpg.updates_per_step=2",
            "ddpg.hidden=[8,8,8]", "ddpg.batch_size=16", "ddpg.warmup_steps=40", "ddpg.replay_capacity=512",
            "starts.buffer=flat", "starts.ratio=0.25", "starts.horizon=4", "starts.capacity=64",
            "starts.prioritized=true")
    cases = {"sweep": ppo + ("num_seeds=8",), "ppo_envs": ppo + ("parallel=envs",),
             "ddpg_envs": ddpg + ("parallel=envs",)}
    out = {}
    # num_devices unset: the most of the 4 devices that divide the split axis (runs, or envs).
    out["default_counts"] = [runner.device_count(config.load(None, ppo + (f"num_seeds={s}",)), s) for s in (8, 6, 5, 1)]
    out["default_counts"].append(runner.device_count(config.load(None, ppo + ("parallel=envs",)), 1))
    for name, base in cases.items():
        for n in (4, 1):
            cfg = config.load(None, base + ("checkpoint_every=0", f"num_devices={n}"))
            _, init, chunk, _ = runner.build(cfg)
            state = init()
            devices = {d for leaf in jax.tree.leaves(state.restarts) for d in leaf.sharding.device_set}
            assert len(devices) == n, (name, n, devices)
            rows = []
            for _ in range(2):
                state, m = chunk(state)
                rows.append({k: jax.device_get(v).tolist() for k, v in m.items()})
            out[f"{name}_{n}"] = rows
    errors = []
    for bad in (ppo + ("num_seeds=8", "num_devices=3"), ppo + ("parallel=envs", "num_devices=3")):
        try:
            runner.build(config.load(None, bad))
            errors.append(None)
        except config.ConfigError as e:
            errors.append(str(e))
    # A program with a LAPACK QR (which can deadlock jaxlib 0.10 split over host devices): by default
    # the sweep stays on one device, with a warning; asked for 2 devices, a config error.
    import warnings
    import jax.numpy as jnp
    from mjx_starts import ppo as ppo_module
    make = ppo_module.make
    def make_with_qr(cfg, env):
        algo = make(cfg, env)
        def init(key, ratio):
            q = jnp.linalg.qr(jax.random.normal(jax.random.PRNGKey(1), (4, 4)))[0]
            return algo.init(key, ratio + 0.0 * q.sum())
        return algo._replace(init=init)
    ppo_module.make = make_with_qr
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        _, init, _, _ = runner.build(config.load(None, ppo + ("num_seeds=4", "ppo.hidden=[4]")))
        state = init()
    out["qr_devices"] = len({d for leaf in jax.tree.leaves(state) for d in leaf.sharding.device_set})
    out["qr_warnings"] = [str(w.message) for w in caught if "one device instead of 4" in str(w.message)]
    try:
        runner.build(config.load(None, ppo + ("num_seeds=4", "ppo.hidden=[5]", "num_devices=2")))
        errors.append(None)
    except config.ConfigError as e:
        errors.append(str(e))
    out["errors"] = errors
    json.dump(out, sys.stdout)
""")


@pytest.mark.slow  # end-to-end: CI runs it (make test-all), make test does not
def test_sharded_sweeps_and_data_parallel_envs_equal_one_device_runs():
  env = dict(
    os.environ, XLA_FLAGS=runtime.xla_flags(extra={"xla_force_host_platform_device_count": "4"}), JAX_PLATFORMS="cpu"
  )
  proc = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True, timeout=1200)
  assert proc.returncode == 0, proc.stderr[-3000:]
  out = json.loads(proc.stdout.strip().splitlines()[-1])
  assert out["default_counts"] == [4, 3, 1, 1, 4]
  for name in ("sweep", "ppo_envs", "ddpg_envs"):
    for a, b in zip(out[f"{name}_4"], out[f"{name}_1"]):
      assert a.keys() == b.keys()
      for k in a:
        # The same program, partitioned differently: equal up to float reduction order.
        np.testing.assert_allclose(a[k], b[k], rtol=1e-4, atol=1e-5, err_msg=f"{name}: {k}")
  assert "num_devices: got 3, which does not divide the sweep of 8 runs" in out["errors"][0]
  assert "num_devices: got 3, which does not divide ppo.num_envs = 4" in out["errors"][1]
  assert out["qr_devices"] == 1
  assert len(out["qr_warnings"]) == 1 and "lapack_sgeqrf_ffi" in out["qr_warnings"][0], out["qr_warnings"]
  assert out["errors"][2].startswith("num_devices: got 2; the program calls LAPACK kernels (lapack_sgeqrf_ffi")
