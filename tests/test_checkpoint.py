"""Checkpoints a user can trust: the version and field names stored with each, a clear error for one of
another structure, and a corrupt newest one moved aside while the run resumes from the one before."""

import glob
import json
import os

import chex
import jax
import numpy as np
import pytest
from tiny import PPO_CHECKPOINTED as TINY

import mjx_starts
from mjx_starts import checkpoint, config, runner


@chex.dataclass(frozen=True)
class Inner:
  qpos: np.ndarray
  flags: np.ndarray


def _state(k: int, **extra) -> dict:
  """A small state with the kinds of leaves a training state has: floats, ints, bools, a key, an empty
  leaf, nested dataclasses and dicts."""
  rng = np.random.default_rng(k)
  return {
    "params": {"w": rng.normal(size=(16, 8)).astype(np.float32), "b": rng.normal(size=8).astype(np.float32)},
    "restarts": Inner(qpos=rng.normal(size=(4, 3)), flags=rng.random(4) < 0.5),
    "key": np.asarray([k, 7 * k], np.uint32),
    "steps": np.int32(100 * k),
    "act": np.zeros((4, 0), np.float32),
    **extra,
  }


def _two(tmp_path) -> str:
  d = str(tmp_path / "checkpoints")
  checkpoint.save(d, 1, _state(1))
  checkpoint.save(d, 2, _state(2))
  return d


def _assert_identical(a, b):
  ta, tb = jax.tree_util.tree_flatten_with_path(a), jax.tree_util.tree_flatten_with_path(b)
  assert ta[1] == tb[1]
  for (path, x), (_, y) in zip(ta[0], tb[0]):
    x, y = np.asarray(x), np.asarray(y)
    assert x.dtype == y.dtype and x.shape == y.shape, path
    assert x.tobytes() == y.tobytes(), path


def _truncate_data(path):
  biggest = max((f for f in glob.glob(f"{path}/**/d/*", recursive=True)), key=os.path.getsize)
  with open(biggest, "r+b") as f:
    f.truncate(100 if os.path.getsize(biggest) > 200 else 10)


def _delete_data(path):
  for f in glob.glob(f"{path}/d/*"):
    os.remove(f)


def _delete_manifests(path):
  for f in glob.glob(f"{path}/**/manifest.ocdbt", recursive=True):
    os.remove(f)


def _delete_metadata(path):
  os.remove(f"{path}/_CHECKPOINT_METADATA")


def _flip_bytes(path):
  for f in glob.glob(f"{path}/**/d/*", recursive=True):
    data = bytearray(open(f, "rb").read())
    data[len(data) // 2] ^= 0xFF
    open(f, "wb").write(data)


def test_metadata_records_version_and_fields(tmp_path):
  d = _two(tmp_path)
  meta = json.load(open(f"{d}/2/_CHECKPOINT_METADATA"))["custom_metadata"]["mjx_starts"]
  assert meta["version"] == mjx_starts.__version__ != "unknown"
  paths = [leaf[0] for leaf in meta["leaves"]]
  assert paths == ["act", "key", "params.b", "params.w", "restarts.flags", "restarts.qpos", "steps"]
  assert meta["leaves"][0][1:3] == [[4, 0], "float32"]


@pytest.mark.parametrize("damage", [_truncate_data, _delete_data, _delete_manifests, _delete_metadata, _flip_bytes])
def test_corrupt_newest_is_moved_aside_and_the_previous_restored_exactly(tmp_path, damage):
  d = _two(tmp_path)
  damage(f"{d}/2")
  lines = []
  state, step = checkpoint.restore(d, _state(0), log=lines.append)
  assert step == 1
  _assert_identical(state, _state(1))
  assert sorted(os.listdir(d)) == ["1", "2.corrupt-1"]  # moved aside, not deleted
  assert f"checkpoint {d}/2 is unreadable" in lines[0] and f"moved aside to {d}/2.corrupt-1" in lines[0]
  assert lines[1] == f"resuming from the newest intact checkpoint, {d}/1"
  # A later fault at the same step keeps the first one's remains too.
  checkpoint.save(d, 2, _state(2))
  damage(f"{d}/2")
  assert checkpoint.restore(d, _state(0), log=lines.append)[1] == 1
  assert sorted(os.listdir(d)) == ["1", "2.corrupt-1", "2.corrupt-2"]


def test_none_intact_is_a_clear_error(tmp_path, capfd):
  d = _two(tmp_path)
  _truncate_data(f"{d}/1")
  _truncate_data(f"{d}/2")
  with pytest.raises(checkpoint.NoIntactCheckpoint, match="no intact checkpoint in .*start a fresh run"):
    checkpoint.restore(d, _state(0))
  assert sorted(os.listdir(d)) == ["1.corrupt-1", "2.corrupt-1"]
  assert "Traceback" not in capfd.readouterr().err


def test_other_structure_names_the_fields_and_the_version(tmp_path):
  d = _two(tmp_path)
  template = _state(0, obs_stats={"mean": np.zeros(3), "var": np.ones(3)})
  template["params"]["scale"] = np.ones(2)
  del template["steps"]
  with pytest.raises(checkpoint.IncompatibleCheckpoint) as e:
    checkpoint.restore(d, template)
  msg = str(e.value)
  assert "it lacks `obs_stats`, `params.scale`" in msg  # a missing subtree is named once, by its root
  assert "it has `steps` that this version's state does not" in msg
  assert f"written by mjx_starts {mjx_starts.__version__}" in msg and "start a fresh run" in msg
  assert sorted(os.listdir(d)) == ["1", "2"]  # not a fault of the files: nothing moved


def test_other_shape_names_the_leaf(tmp_path):
  d = _two(tmp_path)
  template = _state(0)
  template["params"]["w"] = np.zeros((16, 4), np.float32)
  with pytest.raises(checkpoint.IncompatibleCheckpoint, match=r"`params.w` float32\[16, 8\] in the checkpoint, "):
    checkpoint.restore(d, template)


def test_checkpoint_from_before_the_metadata(tmp_path):
  """Written as mjx_starts wrote them before it stored metadata: restores when the structure matches,
  a clear error otherwise."""
  import orbax.checkpoint as ocp

  d = tmp_path / "checkpoints"
  leaves = jax.tree.leaves(_state(3))
  ckptr = ocp.StandardCheckpointer()
  ckptr.save(str(d / "3"), {str(i): x for i, x in enumerate(leaves) if np.size(x)})
  ckptr.wait_until_finished()
  state, step = checkpoint.restore(str(d), _state(0))
  assert step == 3
  _assert_identical(state, _state(3))
  with pytest.raises(checkpoint.IncompatibleCheckpoint, match="earlier mjx_starts that recorded neither .* holds 6"):
    checkpoint.restore(str(d), _state(0, extra=np.zeros(2)))


@pytest.mark.slow  # end-to-end: CI runs it (make test-all), make test does not
def test_resume_end_to_end(tmp_path, capsys):
  """train.py --resume over a truncated newest checkpoint continues from the one before, to the same
  metrics bit for bit; over a checkpoint of another structure it exits 5 with the message."""
  import train

  cfg = config.load(None, TINY)
  runner.run(cfg, str(tmp_path), progress=False)
  ckpts = tmp_path / "run" / "checkpoints"
  rows = [json.loads(line) for line in open(tmp_path / "run" / "metrics.jsonl")]
  assert [r["chunk"] for r in rows] == [1, 2] and sorted(os.listdir(ckpts)) == ["1", "2"]

  _truncate_data(ckpts / "2")
  capsys.readouterr()
  train.main(["--config", str(tmp_path / "run" / "config.yaml"), "--out", str(tmp_path), "--resume", "--no-progress"])
  err = capsys.readouterr().err
  assert f"resume: checkpoint {ckpts}/2 is unreadable" in err and "Traceback" not in err
  assert sorted(os.listdir(ckpts)) == ["1", "2", "2.corrupt-1"]
  assert [json.loads(line) for line in open(tmp_path / "run" / "metrics.jsonl")] == rows

  meta_file = ckpts / "2" / "_CHECKPOINT_METADATA"
  meta = json.load(open(meta_file))
  ours = meta["custom_metadata"]["mjx_starts"]
  ours["leaves"] = [leaf for leaf in ours["leaves"] if not leaf[0].startswith("obs_stats.")]
  json.dump(meta, open(meta_file, "w"))
  with pytest.raises(SystemExit) as e:
    train.main(["--config", str(tmp_path / "run" / "config.yaml"), "--out", str(tmp_path), "--resume", "--no-progress"])
  assert e.value.code == 5
  err = capsys.readouterr().err
  assert "it lacks `obs_stats`" in err and "written by mjx_starts" in err and "Traceback" not in err


@pytest.mark.parametrize("agent", ["ppo", "ddpg"])
def test_training_states_are_strongly_typed_so_a_restored_one_reuses_the_compiled_chunk(agent):
  """A restored leaf comes back as a plain (strongly typed) array; a weakly typed leaf in a fresh state
  (e.g. a count made from a Python float) would give the resumed chunk other input types and a recompile.
  Traced only (`eval_shape`): nothing is compiled."""
  from tiny import DDPG_EPISODIC, PPO_FLAT

  import envs
  from mjx_starts import ddpg, ppo

  module, overrides = {"ppo": (ppo, PPO_FLAT), "ddpg": (ddpg, DDPG_EPISODIC)}[agent]
  cfg = config.load(None, overrides)
  algo = module.make(cfg, envs.make(cfg.env))
  shapes = jax.eval_shape(algo.init, jax.random.PRNGKey(0))
  weak = [jax.tree_util.keystr(p) for p, x in jax.tree_util.tree_flatten_with_path(shapes)[0] if x.weak_type]
  assert weak == []
