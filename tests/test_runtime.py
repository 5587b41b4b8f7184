"""Importing `envs` or `mjx_starts` sets the XLA:CPU flags (mjx_starts/runtime.py), so a user's own script
is fast without calling `configure()`; too late, it warns once. Each case runs in a fresh interpreter
without the suite's XLA_FLAGS."""

import json
import os
import subprocess
import sys

import pytest

from mjx_starts import runtime

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# The script, as a user writes it: no configure(), FetchReach vmapped under jit.
OWN_SCRIPT = r"""
import json, os, time
t0 = time.time()
import jax
import envs

env = envs.make("fetch_reach")
keys = jax.random.split(jax.random.PRNGKey(0), 64)
state = jax.jit(jax.vmap(env.reset))(keys)
step = jax.jit(jax.vmap(env.step))
action = jax.numpy.zeros((64, env.action_size))
for _ in range(20):
  state = step(state, action)
jax.block_until_ready(state.obs)
print(json.dumps({"seconds": time.time() - t0, "XLA_FLAGS": os.environ.get("XLA_FLAGS")}))
"""


def _python(code: str, timeout: float = 300, **env) -> subprocess.CompletedProcess:
  base = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", runtime.OPT_OUT)}
  return subprocess.run(
    [sys.executable, "-c", code],
    env={**base, "JAX_PLATFORMS": "cpu", **env},
    cwd=ROOT,
    capture_output=True,
    text=True,
    timeout=timeout,
  )


@pytest.mark.slow  # end-to-end: CI runs it (make test-all), make test does not
def test_own_script_is_fast_without_configure():
  """The flags come from `import envs` alone. With them this takes ~15-30 s on 2 cores (without
  them, the issue's 256-env version ran past 600 s)."""
  out = _python(OWN_SCRIPT)
  assert out.returncode == 0, out.stderr
  result = json.loads(out.stdout.strip().splitlines()[-1])
  for name, value in runtime.CPU_FLAGS.items():
    assert f"--{name}={value}" in result["XLA_FLAGS"].split()
  assert result["seconds"] < 120, result


def test_warns_once_when_jax_started_before_the_import():
  code = r"""
import json, os, warnings
import jax
jax.numpy.zeros(1).block_until_ready()  # the backend starts here, before our import
with warnings.catch_warnings(record=True) as caught:
  warnings.simplefilter("always")
  import envs
  import mjx_starts
  from mjx_starts import runtime
  runtime.apply_on_import()
print(json.dumps({"warnings": [(w.category.__name__, str(w.message), w.filename) for w in caught],
                  "XLA_FLAGS": os.environ.get("XLA_FLAGS")}))
"""
  out = _python(code, timeout=120)
  assert out.returncode == 0, out.stderr
  result = json.loads(out.stdout.strip().splitlines()[-1])
  ours = [w for w in result["warnings"] if w[1].startswith("mjx_starts:")]
  assert len(ours) == 1, result
  category, message, filename = ours[0]
  assert category == "RuntimeWarning"
  assert "--xla_cpu_use_fusion_emitters=false" in message and "configure()" in message
  assert filename == "<string>"  # points at the user's import, not at our package
  assert result["XLA_FLAGS"] is None  # too late to matter in this process: left unset, not pretended


def test_import_keeps_the_users_flags_and_can_be_switched_off():
  code = "import os, json, mjx_starts; print(json.dumps(os.environ.get('XLA_FLAGS')))"
  mine = "--xla_cpu_use_fusion_emitters=true --xla_force_host_platform_device_count=2"
  out = _python(code, timeout=60, XLA_FLAGS=mine)
  assert out.returncode == 0, out.stderr
  assert json.loads(out.stdout).split() == mine.split() + ["--xla_cpu_enable_concurrency_optimized_scheduler=false"]
  out = _python(code, timeout=60, **{runtime.OPT_OUT: "1"})
  assert json.loads(out.stdout) is None
  out = _python("import sys, mjx_starts; print('jax' in sys.modules)", timeout=60)
  assert out.stdout.strip() == "False"  # importing the package stays cheap: no JAX until a module needs it


def test_missing_flags():
  assert runtime.missing_flags("") == [f"--{n}={v}" for n, v in runtime.CPU_FLAGS.items()]
  assert runtime.missing_flags(runtime.xla_flags()) == []
  assert runtime.missing_flags("--xla_cpu_use_fusion_emitters=true") == [
    "--xla_cpu_enable_concurrency_optimized_scheduler=false"
  ]


def test_flags_only_for_the_jaxlibs_that_know_them():
  """XLA aborts on a flag it does not know: jaxlib 0.11.2 (the GPU machine's) has no fusion-emitters flag."""
  from envs import xla_cpu

  both = {"xla_cpu_use_fusion_emitters": "false", "xla_cpu_enable_concurrency_optimized_scheduler": "false"}
  assert xla_cpu.cpu_flags((0, 10, 2)) == both
  assert xla_cpu.cpu_flags((0, 11, 2)) == {"xla_cpu_enable_concurrency_optimized_scheduler": "false"}
  assert xla_cpu.cpu_flags(xla_cpu.jaxlib_version()) == runtime.CPU_FLAGS
  import jaxlib

  assert xla_cpu.jaxlib_version() == tuple(int(p) for p in jaxlib.__version__.split(".")[:3])


def test_one_host_device_per_core_by_default(monkeypatch):
  monkeypatch.delenv(runtime.CPU_DEVICES_ENV, raising=False)
  cores = len(os.sched_getaffinity(0))
  assert f"--{runtime.DEVICE_COUNT}={cores}" in runtime.xla_flags("").split()
  assert f"--{runtime.DEVICE_COUNT}=3" in runtime.xla_flags("--xla_force_host_platform_device_count=3").split()
  monkeypatch.setenv(runtime.CPU_DEVICES_ENV, "1")
  assert f"--{runtime.DEVICE_COUNT}=1" in runtime.xla_flags("").split()
  for bad in ("0", "two", "-1"):
    monkeypatch.setenv(runtime.CPU_DEVICES_ENV, bad)
    with pytest.raises(ValueError, match=rf"MJX_STARTS_CPU_DEVICES: got '{bad}'; allowed: a whole number >= 1"):
      runtime.cpu_devices()


def test_unsafe_lapack_names_the_kernels_outside_mjxs_own():
  text = (
    "%0 = stablehlo.custom_call @lapack_spotrf_ffi(%a)\n%1 = stablehlo.custom_call @lapack_strsm_ffi(%0)\n"
    "%2 = stablehlo.custom_call @lapack_sgeqrf_ffi(%a)\n%3 = stablehlo.custom_call @lapack_sorgqr_ffi(%2)\n"
    "%4 = stablehlo.custom_call @lapack_sgeqrf_ffi(%a)\n"
  )
  import jaxlib

  old = tuple(int(p) for p in jaxlib.__version__.split(".")[:3]) < (0, 11, 1)
  assert runtime.unsafe_lapack(text) == (["lapack_sgeqrf_ffi", "lapack_sorgqr_ffi"] if old else [])
  assert runtime.unsafe_lapack(text.split("%2")[0]) == []  # MJX's Cholesky and triangular solve


def test_imports_print_nothing():
  """`import envs, mjx_starts`, then MJX and an env, as a user's script does: no "Failed to import warp" lines
  (MJX's optional Warp probe), on stdout or stderr."""
  out = _python("import envs, mjx_starts\nfrom mujoco import mjx\nenvs.make('point_mass')\n", timeout=120)
  assert out.returncode == 0, out.stderr
  assert (out.stdout, out.stderr) == ("", "")


@pytest.mark.slow  # Brax's MJCF loading in a fresh interpreter, ~10 s: CI runs it (make test-all)
def test_brax_envs_print_nothing():
  """Brax imported after ours and one of its envs made through `envs.make`: no Warp lines, no Brax notice."""
  code = "import envs\nfrom brax import envs as brax_envs\nenvs.make('hopper')\n"
  out = _python(code, timeout=120)
  assert out.returncode == 0, out.stderr
  assert (out.stdout, out.stderr) == ("", "")


def test_quiet_import_passes_other_lines_through(tmp_path):
  """Only the two exact Warp-absent lines are dropped: anything else the probe prints still shows."""
  (tmp_path / "probe.py").write_text(
    "print(\"Failed to import warp: No module named 'warp'\")\nprint('Failed to import warp: libcuda.so not found')\n"
  )
  code = (
    f"import sys; sys.path.insert(0, {str(tmp_path)!r})\n"
    + "import envs.xla_cpu as x\nx.hook_import('probe', x._FilteredLoader)\nimport probe\n"
  )
  out = _python(code, timeout=60)
  assert out.returncode == 0, out.stderr
  assert out.stdout == "Failed to import warp: libcuda.so not found\n"
