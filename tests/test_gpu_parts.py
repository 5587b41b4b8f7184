"""benchmarks/gpu: the device calls' parts, run as dry runs on the CPU (`run.sh --dry PART`).

The fast tests check the plumbing every part shares (summary and tarball per part, at most 8 files back,
the orbax stand-in, carrying a call's results into the next); the slow ones run each part at its dry
sizes (minutes each on 2 cores: `pytest -m heavy tests/test_gpu_parts.py`).
"""

import importlib
import json
import os
import subprocess
import sys
import tarfile

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
GPU = os.path.join(ROOT, "benchmarks", "gpu")
RUN = os.path.join(GPU, "run.sh")
SHIM = os.path.join(GPU, "orbax_shim")
SUMMARY_KEYS = {"part", "status", "dry", "wall_s", "started", "device", "result", "steps", "tgz", "log_tail"}


def _gpu(name):
  """The module benchmarks/gpu/<name>.py, imported as its scripts import each other (their folder on sys.path)."""
  if GPU not in sys.path:
    sys.path.append(GPU)
  return importlib.import_module(name)


def run_dry(tmp_path, *parts, timeout=1800, **env):
  """`bash run.sh --dry PARTS` with its folders under tmp_path; returns (output, {file: parsed json or path})."""
  out = tmp_path / "out"
  full_env = {
    **os.environ,
    "OUTDIR": str(out),
    "WORK": str(tmp_path / "work"),
    "STATE": str(tmp_path / "state"),
    "PY": sys.executable,
    **env,
  }
  full_env.pop("OUT", None)
  p = subprocess.run(
    ["bash", RUN, "--dry", *parts], cwd=ROOT, env=full_env, capture_output=True, text=True, timeout=timeout
  )
  assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
  files = {}
  for f in sorted(os.listdir(out)):
    files[f] = json.load(open(out / f)) if f.endswith(".json") else out / f
  return p.stdout, files


def check_part(files, part):
  s = files[f"{part}.json"]
  assert SUMMARY_KEYS <= set(s), set(s)
  assert s["part"] == part and s["dry"] is True
  assert s["device"]["backend"] == "cpu" and "nvidia_smi" in s["device"]
  assert f"{part}.tgz" in files or "bundle.tgz" in files
  return s


def members(path):
  with tarfile.open(path) as tar:
    return tar.getnames()


# --- fast -------------------------------------------------------------------------------------------------
@pytest.mark.slow  # a subprocess that imports the whole stack (~15 s): CI runs it (make test-all)
def test_every_part_writes_its_summary_even_without_time(tmp_path):
  """With no time left every measurement is skipped, yet each part writes <part>.json (and its tarball) and
  the call returns at most 8 files: here 4 summaries, call.json and one bundle of the 4 tarballs."""
  stdout, files = run_dry(tmp_path, "learn-ours", "throughput", "fig3", "micro", CALL_LIMIT="1", timeout=300)
  assert "[gpu] jax" in stdout and "call took" in stdout
  assert len(files) <= 8
  assert set(files) == {"call.json", "learn-ours.json", "throughput.json", "fig3.json", "micro.json", "bundle.tgz"}
  for part in ("learn-ours", "throughput", "fig3", "micro"):
    s = check_part(files, part)
    assert s["status"] in ("failed", "partial")
    assert all(step.get("skipped") for step in s["steps"]), s["steps"]
  assert files["call.json"]["parts"] == ["learn-ours", "throughput", "fig3", "micro"]
  assert files["throughput.json"]["result"]["runs"].keys() == {"a", "b", "c", "d"}
  assert files["fig3.json"]["result"]["incomplete"] == ["fig3_thrower_ppo_baseline", "fig3_thrower_ppo_episodic"]
  assert sorted(members(files["bundle.tgz"])) == sorted(
    f"{p}.tgz" for p in ("learn-ours", "throughput", "fig3", "micro")
  )


def test_unknown_part_fails_fast(tmp_path):
  p = subprocess.run(
    ["bash", RUN, "--dry", "--out", str(tmp_path), "nonsense"],
    cwd=ROOT,
    env={**os.environ, "WORK": str(tmp_path / "w"), "PY": sys.executable, "CALL_LIMIT": "1"},
    capture_output=True,
    text=True,
    timeout=60,
  )
  assert p.returncode == 2 and "unknown part 'nonsense'" in p.stderr and "learn-ours" in p.stderr


@pytest.mark.slow  # a subprocess that imports the whole stack (~15 s): CI runs it (make test-all)
def test_orbax_stand_in_restores_training_states_and_lets_brax_import(tmp_path):
  """Under the stand-in (first on PYTHONPATH, as run.sh puts it) `mjx_starts.checkpoint` round-trips a state
  bit for bit, keeps `keep` checkpoints, and Brax's PPO imports (it imports orbax.checkpoint at module level)."""
  code = f"""
import os, numpy as np, jax, jax.numpy as jnp
import orbax.checkpoint as ocp
assert getattr(ocp, "SHIM", False), ocp
from mjx_starts import checkpoint
state = {{"a": jnp.arange(6.0).reshape(2, 3), "b": {{"empty": jnp.zeros((0, 4)), "key": jax.random.PRNGKey(7)}},
          "flag": jnp.array([True, False]), "n": jnp.int32(3)}}
d = {str(tmp_path / "ck")!r}
for step in (1, 2, 3):
  checkpoint.save(d, step, jax.tree.map(lambda x: x + step if x.dtype.kind == "f" else x, state))
assert checkpoint.steps(d) == [2, 3], checkpoint.steps(d)
restored, step = checkpoint.restore(d, state)
assert step == 3
want = jax.tree.map(lambda x: x + 3 if x.dtype.kind == "f" else x, state)
for x, y in zip(jax.tree.leaves(restored), jax.tree.leaves(want)):
  assert x.dtype == y.dtype and np.array_equal(np.asarray(x), np.asarray(y))
from brax.training.agents.ppo import train  # noqa: F401
print("OK")
"""
  env = {**os.environ, "PYTHONPATH": SHIM + os.pathsep + ROOT, "JAX_PLATFORMS": "cpu"}
  p = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
  assert p.stdout.strip().endswith("OK"), p.stderr[-3000:]


def _family(root, arm, chunks, seeds=(0, 1), extra=True):
  d = root / "fig3" / arm
  (d / "checkpoints" / str(chunks)).mkdir(parents=True)
  (d / "checkpoints" / str(chunks) / "state.npz").write_bytes(b"x" * 1000)
  (d / "tb").mkdir()
  (d / "tb" / "events").write_text("e")
  with open(d / "metrics.jsonl", "w") as f:
    for seed in seeds:
      for c in range(1, chunks + 1):
        row = {"chunk": c, "seed": seed, "ratio": 0.0, "steps": 2000 * c, "eval_any_success": 0.0}
        if extra:  # what a full metrics file has beyond the figure's keys (incompressible here)
          row["noise"] = os.urandom(500).hex()
        f.write(json.dumps(row) + "\n")
  (d / "reproduce.json").write_text(json.dumps({"chunks": chunks, "num_chunks": 3}))
  return d


def test_tarball_leaves_out_checkpoints_cuts_metrics_when_large_and_carries_in(tmp_path):
  tarballs = _gpu("tarballs")
  work = tmp_path / "work"
  _family(work, "fig3_thrower_ppo_baseline", 3)
  _family(work, "fig3_thrower_ppo_episodic", 1)
  (work / "fig3" / "jax_cache").mkdir()
  (work / "fig3" / "jax_cache" / "prog-1").write_bytes(b"c" * 100)
  tgz = tmp_path / "fig3.tgz"
  info = tarballs.make_tgz(str(work / "fig3"), "fig3", str(tgz))
  names = members(tgz)
  assert info["metrics_keys"] is None and info["cache_included"] is True
  assert "fig3/fig3_thrower_ppo_baseline/metrics.jsonl" in names and "fig3/jax_cache/prog-1" in names
  assert not [n for n in names if "/checkpoints" in n or "/tb" in n]
  small = tarballs.make_tgz(str(work / "fig3"), "fig3", str(tmp_path / "small.tgz"), limit=2000)
  assert small["metrics_keys"] is not None
  with tarfile.open(tmp_path / "small.tgz") as tar:
    row = json.loads(tar.extractfile("fig3/fig3_thrower_ppo_baseline/metrics.jsonl").readline())
  assert "noise" not in row and row["eval_any_success"] == 0.0

  # A cold machine: the carried tarball brings back the complete arm (without checkpoints) and the cache;
  # the incomplete one would start over, so it is not taken.
  cold = tmp_path / "cold"
  state = tmp_path / "state"
  state.mkdir()
  os.replace(tgz, state / "fig3.tgz")
  taken = tarballs.carry_in(str(state), "fig3", str(cold))
  assert len(taken) == 1 and taken[0].startswith("fig3_thrower_ppo_baseline")
  assert tarballs.last_chunk(str(cold / "fig3" / "fig3_thrower_ppo_baseline" / "metrics.jsonl")) == 3
  assert not (cold / "fig3" / "fig3_thrower_ppo_episodic").exists()
  assert (cold / "fig3" / "jax_cache" / "prog-1").exists()
  # A warm machine keeps what it holds as far (its checkpoint too) and gains the complete arm.
  warm = tmp_path / "warm"
  _family(warm, "fig3_thrower_ppo_episodic", 2)
  tarballs.carry_in(str(state), "fig3", str(warm))
  assert tarballs.last_chunk(str(warm / "fig3" / "fig3_thrower_ppo_episodic" / "metrics.jsonl")) == 2
  assert (warm / "fig3" / "fig3_thrower_ppo_episodic" / "checkpoints" / "2").exists()
  assert tarballs.last_chunk(str(warm / "fig3" / "fig3_thrower_ppo_baseline" / "metrics.jsonl")) == 3


def _arm(folder, seeds, chunks, num_chunks=3):
  folder.mkdir(parents=True)
  with open(folder / "metrics.jsonl", "w") as f:
    for seed in seeds:
      for c in range(1, chunks + 1):
        f.write(json.dumps({"chunk": c, "seed": seed, "ratio": 0.0, "steps": 2000 * c, "eval_any_success": 0.5}))
        f.write("\n")
  (folder / "reproduce.json").write_text(json.dumps({"wall_s": 10.0, "calls": 1, "chunks": chunks, "num_chunks": 3}))


def test_figure_merges_seed_slices_taking_each_run_from_its_furthest_folder(tmp_path):
  """A whole-arm folder cut short (seeds 0, 1 at chunk 2) and two complete slices (SLICE=0:1, 1:2): each run
  comes from the folder where it got furthest, never spliced, and the arm counts as complete."""
  driver = _gpu("driver")
  out = tmp_path / "fig3"
  arm = "fig3_thrower_ppo_baseline"
  _arm(out / arm, (0, 1), 2)
  _arm(out / "slices" / "s0-1" / arm, (0,), 3)
  _arm(out / "slices" / "s1-2" / arm, (1,), 3)
  driver.draw("fig3", str(out), dry=True)
  summary = json.load(open(out / "figure" / "summary.json"))
  info = summary["arms"][arm]
  assert info["complete"] and info["runs"] == info["runs_expected"] == 2 and info["chunks"] == 3
  assert info["wall_s"] == 30.0 and len(info["sources"]) == 3
  rows = [json.loads(l) for l in open(out / "figure" / arm / "metrics.jsonl")]
  assert sorted((r["seed"], r["chunk"]) for r in rows) == [(s, c) for s in (0, 1) for c in (1, 2, 3)]
  assert not summary["arms"]["fig3_thrower_ppo_episodic"]["complete"]
  assert (out / "figure" / "fig3.md").exists()


def test_pack_keeps_at_most_eight_files(tmp_path):
  parts = _gpu("parts")
  for i in range(6):
    (tmp_path / f"p{i}.json").write_text("{}")
    (tmp_path / f"p{i}.tgz").write_bytes(b"t")
  parts.pack(str(tmp_path), {"parts": []})
  files = sorted(os.listdir(tmp_path))
  assert len(files) <= 8 and "call.json" in files
  inside = members(tmp_path / "bundle.tgz") + (members(tmp_path / "summaries.tgz") if "summaries.tgz" in files else [])
  assert {f"p{i}.tgz" for i in range(6)} <= set(inside)


# --- slow: each part at its dry sizes ---------------------------------------------------------------------
@pytest.mark.heavy
def test_dry_micro(tmp_path):
  _, files = run_dry(tmp_path, "micro")
  s = check_part(files, "micro")
  assert s["status"] == "ok", s["steps"]
  assert {"buffers", "env_speed", "restarts"} <= set(s["result"])
  assert any("fused" in line for line in s["result"]["buffers"]["output"])
  assert any("env steps/s" in line for line in s["result"]["restarts"]["output"])


@pytest.mark.heavy
@pytest.mark.parametrize("which", ["ours", "brax"])
def test_dry_learn(tmp_path, which):
  _, files = run_dry(tmp_path, f"learn-{which}")
  s = check_part(files, f"learn-{which}")
  assert s["status"] == "ok", s["steps"]
  r = s["result"]
  assert {"json", "wall_s", "final_return", "final_eval"} <= set(r)
  run = "fast" if which == "ours" else "brax"
  assert set(r["final_eval"][run]) == {"deterministic", "stochastic"}
  assert r["json"]["deterministic_eval"] is True and r["json"]["seeds"] == 1
  assert {f"learn/{which}.json", f"learn/{which}.png"} <= set(members(files[f"learn-{which}.tgz"]))


@pytest.mark.heavy
def test_dry_throughput(tmp_path):
  _, files = run_dry(tmp_path, "throughput")
  s = check_part(files, "throughput")
  assert s["status"] == "ok", s["steps"]
  r = s["result"]
  assert r["a_raw_sps"] > 0 and all(r[x]["sps"] > 0 for x in "bcd")
  assert set(r["ratios"]) == {"b/d", "wall(b)/wall(d)", "c/b", "b/a"}


@pytest.mark.heavy
def test_dry_fig3_stops_at_the_deadline_resumes_warm_and_carries_in_cold(tmp_path):
  """The baseline arm stopped after one chunk (as at a deadline) saves its state; the next call on the same
  (warm) folders resumes it to its end, each chunk logged once; a cold call with the returned tarball
  carried in finds the arm complete and draws the figure from it."""
  _, files = run_dry(tmp_path, "fig3-baseline", GPU_STOP_AFTER="1")
  s = check_part(files, "fig3-baseline")
  assert s["status"] == "partial"
  arm = tmp_path / "work" / "fig3" / "fig3_thrower_ppo_baseline"
  assert os.listdir(arm / "checkpoints") == ["1"]

  _, files = run_dry(tmp_path, "fig3-baseline")
  s = check_part(files, "fig3-baseline")
  assert s["status"] == "ok", s["result"]
  info = s["result"]["arms"]["fig3_thrower_ppo_baseline"]
  assert info["complete"] and info["chunks"] == info["num_chunks"] == 3 and info["runs"] == 2
  rows = [json.loads(l) for l in open(arm / "metrics.jsonl")]
  assert sorted((r["seed"], r["chunk"]) for r in rows) == [(s, c) for s in (0, 1) for c in (1, 2, 3)]
  assert json.load(open(arm / "reproduce.json"))["calls"] == 2
  names = members(files["fig3-baseline.tgz"])
  assert "fig3/figure/fig3.md" in names and "fig3/figure/fig3.png" in names
  assert not [n for n in names if "checkpoints" in n]

  cold = tmp_path / "cold"
  (cold / "state").mkdir(parents=True)
  os.replace(files["fig3-baseline.tgz"], cold / "state" / "fig3-baseline.tgz")
  stdout, files = run_dry(cold, "fig3-baseline")
  assert "complete (3 chunks), skipped" in stdout
  assert files["fig3-baseline.json"]["result"]["carried_in"]


@pytest.mark.heavy
def test_dry_fig3_chunks_times_both_arms(tmp_path):
  _, files = run_dry(tmp_path, "fig3-chunks")
  s = check_part(files, "fig3-chunks")
  assert s["status"] == "ok", s["steps"]
  r = s["result"]
  for arm in ("baseline", "episodic"):
    a = r["arms"][arm]
    assert a["seeds"] == 2 and a["timed_chunks"] == 3 and 0 < a["p10_s"] <= a["median_s"] <= a["p90_s"]
    assert a["steps_at_end"] == 4 * 2000  # 1 warm-up chunk and 3 timed, 2,000 steps each
  assert r["ratio_per_chunk"] == r["arms"]["episodic"]["median_s"] / r["arms"]["baseline"]["median_s"]
  assert r["ratio_per_seed"] == pytest.approx(r["ratio_per_chunk"])  # equal seed counts
  assert "fig3_chunks/fig3_chunks.json" in members(files["fig3-chunks.tgz"])


@pytest.mark.heavy
def test_dry_fig4_two_variants(tmp_path):
  _, files = run_dry(tmp_path, "fig4-halfcheetah", VARIANTS="baseline prioritized_h10")
  s = check_part(files, "fig4-halfcheetah")
  assert s["status"] == "ok", s["result"]
  arms = s["result"]["arms"]
  for v in ("baseline", "prioritized_h10"):
    info = arms[f"fig4_halfcheetah_{v}"]
    assert info["complete"] and info["runs"] == 2 and "eval_return" in info
  assert "fig4_halfcheetah/figure/fig4_halfcheetah.png" in members(files["fig4-halfcheetah.tgz"])
