"""`train.py --distributed`: a sweep run as two processes on one host, through JAX's own multi-process
runtime (a coordinator on localhost, CPU collectives through gloo), gives the one-process run's results;
process 0 alone writes the run folder; `--resume` continues across processes.

The one-process run has two host devices, the two-process run one device in each process, so both split
the sweep's two runs one per device and compile the same per-device program: the metrics must be equal
bit for bit. This is how a sweep outgrows one machine (docs/training.md, "Several hosts").
"""

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from mjx_starts import runtime

ROOT = Path(__file__).resolve().parent.parent
# Two runs (ratios 0 and 0.4, one seed) of a tiny PPO with the flat buffer, two chunks, a checkpoint each.
OVERRIDES = (
  "total_steps=480",
  "eval.every=240",
  "eval.episodes=2",
  "ppo.num_envs=5",
  "ppo.unroll_length=16",
  "ppo.num_minibatches=5",
  "ppo.update_epochs=2",
  "ppo.hidden=[8,8]",
  "starts.capacity=64",
  "num_seeds=1",
  "checkpoint_every=1",
  "name=sweep",
)


def _free_port() -> int:
  with socket.socket() as s:
    s.bind(("localhost", 0))
    return s.getsockname()[1]


def _env(devices: int) -> dict:
  env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
  return {**env, "JAX_PLATFORMS": "cpu", runtime.CPU_DEVICES_ENV: str(devices)}


def _train(out, *args, processes: int = 1) -> list[subprocess.CompletedProcess]:
  cmd = [sys.executable, str(ROOT / "train.py"), "--no-progress", "--out", str(out), *args, *OVERRIDES]
  if processes == 1:
    return [subprocess.run(cmd, env=_env(2), cwd=ROOT, capture_output=True, text=True, timeout=900)]
  port = _free_port()
  procs = [
    subprocess.Popen(
      cmd[:2]
      + ["--distributed", "--coordinator", f"localhost:{port}", "--num-processes", str(processes)]
      + ["--process-id", str(i)]
      + cmd[2:],
      env=_env(1),
      cwd=ROOT,
      stdout=subprocess.PIPE,
      stderr=subprocess.PIPE,
      text=True,
    )
    for i in range(processes)
  ]
  done = []
  for p in procs:
    out, err = p.communicate(timeout=900)
    done.append(subprocess.CompletedProcess(p.args, p.returncode, out, err))
  return done


def _rows(folder) -> list[dict]:
  return [json.loads(line) for line in (folder / "sweep" / "metrics.jsonl").read_text().splitlines()]


@pytest.mark.slow  # three trainings in fresh processes: ~2-4 min on 2 cores
def test_two_processes_equal_one_write_once_and_resume(tmp_path):
  (one,) = _train(tmp_path / "one")
  assert one.returncode == 0, one.stderr[-3000:]

  first = _train(tmp_path / "two", "--max-chunks", "1", processes=2)
  assert [p.returncode for p in first] == [0, 0], [p.stderr[-2000:] for p in first]
  assert [s.name for s in sorted((tmp_path / "two" / "sweep" / "checkpoints").iterdir())] == ["1"]
  resumed = _train(tmp_path / "two", "--resume", processes=2)
  assert [p.returncode for p in resumed] == [0, 0], [p.stderr[-2000:] for p in resumed]

  expect, got = _rows(tmp_path / "one"), _rows(tmp_path / "two")
  assert len(expect) == 4  # 2 chunks x 2 runs
  assert got == expect  # each row once (process 0 writes), every metric bit for bit
  folder = tmp_path / "two" / "sweep"
  assert sorted(p.name for p in (folder / "checkpoints").iterdir()) == ["1", "2"]  # no second writer's leftovers
  assert "done in" in resumed[0].stdout and "done in" not in resumed[1].stdout
  assert (folder / "curves.png").stat().st_size > 0 and (folder / "config.yaml").exists()


def test_process_options_need_distributed():
  proc = subprocess.run(
    [sys.executable, str(ROOT / "train.py"), "--process-id", "1"], capture_output=True, text=True, timeout=120
  )
  assert proc.returncode == 2 and "--process-id: only with --distributed" in proc.stderr
