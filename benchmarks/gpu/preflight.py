"""Preflight: what the lent machine has (`nvidia-smi -L`, JAX's devices, which modules import) -> preflight.json."""

from __future__ import annotations

import json
import os
import subprocess

from procs import PY, ROOT, now_iso, read_json, write_json

PREFLIGHT_CODE = r"""
import importlib, json, os, sys
out = {"python": sys.version.split()[0]}
try:
  import jax
  out.update(jax=jax.__version__, backend=jax.default_backend(), devices=[str(d) for d in jax.devices()],
             device_kind=jax.devices()[0].device_kind, device_count=jax.device_count())
except Exception as e:
  out["jax_error"] = f"{type(e).__name__}: {e}"
mods = {}
for m in ("mujoco", "mujoco.mjx", "brax", "flax", "optax", "chex", "orbax.checkpoint", "yaml", "scipy", "tqdm",
          "tensorboardX", "matplotlib", "flashbax"):
  try:
    mod = importlib.import_module(m)
    mods[m] = getattr(mod, "__version__", "ok") + (" (benchmarks/gpu stand-in)" if getattr(mod, "SHIM", False) else "")
  except Exception as e:
    mods[m] = f"missing: {type(e).__name__}: {str(e)[:120]}"
out["modules"] = mods
print("PREFLIGHT " + json.dumps(out))
"""


def preflight(work: str) -> dict:
  info = {"at": now_iso(), "dry": os.environ.get("DRY") == "1"}
  try:
    smi = subprocess.run(["nvidia-smi", "-L"], capture_output=True, text=True, timeout=30)
    info["nvidia_smi"] = smi.stdout.strip().splitlines() or [smi.stderr.strip()]
  except (OSError, subprocess.SubprocessError) as e:
    info["nvidia_smi"] = [f"unavailable: {type(e).__name__}"]
  try:
    p = subprocess.run([PY, "-c", PREFLIGHT_CODE], capture_output=True, text=True, timeout=180, cwd=ROOT)
    line = next((l for l in p.stdout.splitlines() if l.startswith("PREFLIGHT ")), None)
    info.update(json.loads(line[len("PREFLIGHT ") :]) if line else {"preflight_error": p.stderr[-2000:]})
  except (OSError, subprocess.SubprocessError) as e:
    info["preflight_error"] = f"{type(e).__name__}: {e}"
  write_json(os.path.join(work, "preflight.json"), info)
  print("[gpu] nvidia-smi -L: " + " | ".join(info["nvidia_smi"]))
  print(
    f"[gpu] jax {info.get('jax')} {info.get('backend')}: {info.get('device_kind')} x{info.get('device_count')}"
    + (f"  ERROR {info['jax_error']}" if "jax_error" in info else "")
  )
  missing = {m: v for m, v in info.get("modules", {}).items() if str(v).startswith("missing")}
  print(f"[gpu] modules: {json.dumps(info.get('modules', {}))}")
  if missing:
    print(f"[gpu] missing: {', '.join(missing)}")
  return info


def has_module(work: str, name: str) -> bool:
  info = read_json(os.path.join(work, "preflight.json"), {})
  v = info.get("modules", {}).get(name)
  return v is not None and not str(v).startswith("missing")
