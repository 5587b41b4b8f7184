"""Process setup for MJX on the CPU: the XLA:CPU flags, and a quiet MJX import.

This sits at the ground floor, in `envs`, because it is what running MJX needs: both `envs` and
`mjx_starts` apply it on import (`apply_on_import`), and `mjx_starts.runtime` re-exports it beside the
runner's own sharding guard, so nothing here imports the library above. It imports neither JAX nor MJX.

`configure()` must run before JAX creates its CPU backend (the first computation), so `train.py`,
`python -m mjx_starts.reproduce`, the benchmarks, `envs.render` and the test suite call it before
anything else. The flags, and why (measured on 2-core x86 machines, jaxlib 0.10.2):

- ``--xla_cpu_use_fusion_emitters=false``: vmapped MJX kinematics on XLA:CPU is ~10x slower per
  level of the body tree with the fusion emitters on. Only for jaxlib < 0.11: jaxlib 0.11.2 no longer
  knows the flag, and XLA aborts the process on a flag it does not know (`FLAGS_BY_VERSION`).
- ``--xla_cpu_enable_concurrency_optimized_scheduler=false``: avoids a deadlock. jaxlib 0.10's LAPACK
  kernels (the Cholesky factorisation MJX runs in every step, the QR of orthogonal initialisers)
  split a batched call into tasks on XLA's intra-op thread pool and block the calling pool thread
  until those tasks finish. The pool has one thread per core. When the concurrency-optimised
  scheduler lets as many independent LAPACK calls run at once as the pool has threads (two on a
  2-core machine, as soon as a program is vmapped over two or more runs), every pool thread waits
  for tasks queued behind it and the program never finishes, at 0 % CPU. The default scheduler
  orders the program for memory and reuses buffers, which serialises these calls.
  `benchmarks/xla_cpu_hang.py` reproduces it in seconds and shows the native stacks; jaxlib 0.11.1+
  (the GPU machine's 0.11.2) no longer parallelises LAPACK batches this way.
- ``--xla_force_host_platform_device_count`` = the cores this process may use
  (``MJX_STARTS_CPU_DEVICES`` to choose another number), for speed: XLA:CPU runs one program on one
  core, so `mjx_starts.runner` shards a sweep's runs over these host devices to use every core. Only
  `configure()` sets it, that is only our own entry points (`train.py`, `python -m mjx_starts.reproduce`,
  the benchmarks): importing `envs` or `mjx_starts` leaves the device count alone, so a user's own
  script keeps the one host device JAX gives it. Brax's trainers run over every local device and split
  `num_envs` and the minibatches over them, so a library that quietly gave a Brax user one device per
  core would change what their hyperparameters mean (and break the README's example on 2 or more cores).

A user's own ``XLA_FLAGS`` win: a flag already set there is left as it is. The flags only affect the
CPU backend, so they are set on GPU machines too (where JAX's CPU client still exists).

Importing `mjx_starts` or `envs` applies `CPU_FLAGS` (not the device count), so a user's own script is
fast without calling anything, as long as it imports them before its first JAX computation; if JAX's backend has already
started without them, it warns once, naming the flags and the fix. Set ``MJX_STARTS_NO_XLA_FLAGS=1`` to
leave ``XLA_FLAGS`` alone on import (`configure()` still sets them).

The quiet import: MJX's optional Warp backend (GPU-only, unused here) prints "Failed to import warp: No
module named 'warp'" and the same for ``mujoco_warp`` whenever ``mujoco.mjx`` is imported without Warp
installed. The import applies a finder (`quiet_mjx_import`) that runs ``mujoco.mjx.warp``'s import with
its output captured and prints back every line except exactly those two, so a broken Warp install
still shows its error. It covers every later import of MJX in the process, Brax's and the user's own.
"""

from __future__ import annotations

import contextlib
import importlib.abc
import io
import os
import sys
import warnings

# Our flags: name -> (value, the first jaxlib that no longer knows the flag, or None). XLA aborts the process
# on a flag it does not know ("Unknown flag in XLA_FLAGS"), so a flag is set only for the jaxlibs that have it:
# jaxlib 0.11.2 (the GPU machine's) has dropped `xla_cpu_use_fusion_emitters`.
FLAGS_BY_VERSION = {
  "xla_cpu_use_fusion_emitters": ("false", (0, 11, 0)),
  "xla_cpu_enable_concurrency_optimized_scheduler": ("false", None),
}


def jaxlib_version() -> tuple | None:
  """The installed jaxlib's version as a tuple of ints (its release part), without importing it; None if absent."""
  from importlib import metadata

  try:
    release = metadata.version("jaxlib")
  except metadata.PackageNotFoundError:
    return None
  return tuple(int(p) for p in release.split("+")[0].split(".")[:3] if p.isdigit())


def cpu_flags(version: tuple | None = None) -> dict:
  """`FLAGS_BY_VERSION`'s flags that jaxlib `version` (default: the installed one) knows, name -> value."""
  version = jaxlib_version() if version is None else version
  return {n: v for n, (v, gone) in FLAGS_BY_VERSION.items() if gone is None or version is None or version < gone}


CPU_FLAGS = cpu_flags()  # needed for correct, quick programs: their absence is warned about
DEVICE_COUNT = "xla_force_host_platform_device_count"
CPU_DEVICES_ENV = "MJX_STARTS_CPU_DEVICES"
OPT_OUT = "MJX_STARTS_NO_XLA_FLAGS"


def cpu_devices() -> int:
  """Host devices to ask XLA for: ``MJX_STARTS_CPU_DEVICES`` if set, else the cores this process may use."""
  value = os.environ.get(CPU_DEVICES_ENV)
  if value is None:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
  if not value.isdigit() or int(value) < 1:
    raise ValueError(f"{CPU_DEVICES_ENV}: got {value!r}; allowed: a whole number >= 1")
  return int(value)


def default_flags() -> dict:
  """`configure()`'s flags: `CPU_FLAGS` and one host device per core."""
  return {**CPU_FLAGS, DEVICE_COUNT: str(cpu_devices())}


def xla_flags(existing: str = "", extra: dict | None = None, devices: bool = True) -> str:
  """`existing` XLA_FLAGS plus our CPU flags (and `extra`) that it does not set already; the host device
  count too unless `devices` is False (what importing the package sets)."""
  flags = existing.split()
  named = {f.lstrip("-").split("=", 1)[0] for f in flags}
  ours = default_flags() if devices else dict(CPU_FLAGS)
  for name, value in {**ours, **(extra or {})}.items():
    if name not in named:
      flags.append(f"--{name}={value}")
  return " ".join(flags)


def configure(extra: dict | None = None) -> str:
  """Set ``XLA_FLAGS`` for this process (before JAX starts its backend) and make MJX's import quiet.

  Returns the flags in force. XLA reads them once per process, when JAX creates its first backend;
  after that a change has no effect.
  """
  if backend_started():
    warn_if_missing()
  os.environ["XLA_FLAGS"] = xla_flags(os.environ.get("XLA_FLAGS", ""), extra)
  quiet_mjx_import()
  return os.environ["XLA_FLAGS"]


def apply_on_import() -> None:
  """What importing `mjx_starts` or `envs` does: make MJX's import quiet, and set `CPU_FLAGS` in
  ``XLA_FLAGS`` (beside the user's own, as `configure` does, but not the host device count) while JAX's
  backend has not started, else `warn_if_missing`; the flags not when ``MJX_STARTS_NO_XLA_FLAGS`` is set."""
  quiet_mjx_import()
  if os.environ.get(OPT_OUT):
    return
  if backend_started():
    warn_if_missing()
  else:
    os.environ["XLA_FLAGS"] = xla_flags(os.environ.get("XLA_FLAGS", ""), devices=False)


def backend_started() -> bool:
  """Whether JAX has created its backends in this process (after which XLA ignores ``XLA_FLAGS``)."""
  bridge = sys.modules.get("jax._src.xla_bridge")
  if bridge is None:  # JAX not imported yet
    return False
  started = getattr(bridge, "backends_are_initialized", None)
  return started() if started is not None else bool(getattr(bridge, "_backends", None))


def missing_flags(flags: str | None = None) -> list[str]:
  """Our CPU flags (``--name=value``) that `flags` (default: ``XLA_FLAGS``) does not name."""
  named = {
    f.lstrip("-").split("=", 1)[0] for f in (os.environ.get("XLA_FLAGS", "") if flags is None else flags).split()
  }
  return [f"--{n}={v}" for n, v in CPU_FLAGS.items() if n not in named]


_warned = False


def warn_if_missing() -> None:
  """Warn, once per process, when JAX's CPU backend runs without our flags (too late to set them)."""
  global _warned
  missing = missing_flags()
  if _warned or not missing or not _cpu_in_use():
    return
  _warned = True
  flags = " ".join(missing)
  warnings.warn(
    f"mjx_starts: JAX's backend started before `import mjx_starts` / `import envs`, and XLA_FLAGS lacks "
    f"{flags}; XLA reads XLA_FLAGS only when its backend starts, so in this process vmapped MJX on the CPU "
    "can compile for many minutes (fusion emitters) or deadlock on few cores (scheduler). Fix: import envs "
    "or mjx_starts (or call mjx_starts.runtime.configure()) before your first JAX computation, or start "
    f"Python with XLA_FLAGS='{xla_flags(os.environ.get('XLA_FLAGS', ''), devices=False)}'.",
    RuntimeWarning,
    stacklevel=_caller_level(),
  )


def _caller_level() -> int:
  """`warnings.warn`'s stacklevel of the first frame outside `mjx_starts` and `envs` (the user's import),
  counted as `warnings` counts: importlib's frames are skipped."""
  root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
  ours = (os.path.join(root, "mjx_starts") + os.sep, os.path.join(root, "envs") + os.sep)
  frame, level = sys._getframe(1), 1
  while frame.f_back is not None:
    frame = frame.f_back
    name = frame.f_code.co_filename
    if "importlib" in name and "_bootstrap" in name:
      continue
    level += 1
    if not name.startswith(ours):
      break
  return level


def _cpu_in_use() -> bool:
  try:
    import jax

    return jax.default_backend() == "cpu"
  except Exception:  # a backend that failed to start: the warning is the safer side
    return True


# What MJX's Warp probe prints when Warp is not installed (mujoco 3.17.0); any other line passes through.
WARP_ABSENT = ("Failed to import warp: No module named 'warp'", "Failed to import mujoco_warp: No module named 'warp'")
_WARP_PROBE = "mujoco.mjx.warp"


class WrappedLoader(importlib.abc.Loader):
  """Another loader, to be extended: `exec_module` runs the wrapped loader's; the rest is the wrapped loader's."""

  def __init__(self, loader):
    self._loader = loader

  def create_module(self, spec):
    return self._loader.create_module(spec)

  def exec_module(self, module):
    self._loader.exec_module(module)

  def __getattr__(self, name):  # resource readers and the rest: the wrapped loader's
    return getattr(self._loader, name)


class _FilteredLoader(WrappedLoader):
  """Runs another loader's `exec_module` with stdout captured, then prints it back without `WARP_ABSENT`."""

  def exec_module(self, module):
    out = io.StringIO()
    try:
      with contextlib.redirect_stdout(out):
        self._loader.exec_module(module)
    finally:
      for line in out.getvalue().splitlines():
        if line.strip() not in WARP_ABSENT:
          print(line)


class _ImportHook(importlib.abc.MetaPathFinder):
  """Finds module `name` through the other finders and hands back its spec with its loader wrapped by `wrap`."""

  def __init__(self, name: str, wrap):
    self.name, self.wrap = name, wrap

  def find_spec(self, name, path, target=None):
    if name != self.name:
      return None
    for finder in sys.meta_path:
      if finder is self or not hasattr(finder, "find_spec"):
        continue
      spec = finder.find_spec(name, path, target)
      if spec is not None:
        if spec.loader is not None:
          spec.loader = self.wrap(spec.loader)
        return spec
    return None


def hook_import(name: str, wrap) -> bool:
  """Make a later import of module `name` run through `wrap(loader)`, a loader of its own. Idempotent; False
  (nothing done) when `name` is imported already or hooked."""
  if name in sys.modules or any(isinstance(f, _ImportHook) and f.name == name for f in sys.meta_path):
    return False
  sys.meta_path.insert(0, _ImportHook(name, wrap))
  return True


def quiet_mjx_import() -> None:
  """Make later imports of MJX leave out `WARP_ABSENT` (see the module docstring). Idempotent; nothing
  when MJX's Warp probe has been imported already."""
  hook_import(_WARP_PROBE, _FilteredLoader)
