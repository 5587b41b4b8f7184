"""The end-of-run table (mjx_starts.experiments.summary) on synthetic metrics: exact values."""

from mjx_starts.experiments import summary


def _rows(curves):
  """metrics.jsonl rows in the runner's order (chunk-major) from {(ratio, seed): [success per chunk]}."""
  n = len(next(iter(curves.values())))
  return [
    {"chunk": c + 1, "seed": s, "ratio": r, "steps": 1000 * (c + 1), "eval_success": v[c], "eval_return": -1.0}
    for c in range(n)
    for (r, s), v in curves.items()
  ]


ROWS = _rows(
  {
    (0.0, 7): [0.0, 0.0, 0.0, 0.0],
    (0.0, 8): [0.0, 0.25, 0.0, 0.0],
    (0.4, 7): [0.0, 0.5, 0.9, 1.0],
    (0.4, 8): [0.0, 0.0, 0.0, 0.5],
  }
)


def test_arms_give_final_success_seeds_and_steps_per_seed():
  base, buf = summary.arms(ROWS)
  assert base == summary.Arm(ratio=0.0, seeds=(7, 8), final=0.0, succeeded=0, first=(None, 2000), reached=(None, None))
  assert buf == summary.Arm(ratio=0.4, seeds=(7, 8), final=0.75, succeeded=1, first=(2000, 4000), reached=(3000, None))


def test_level_is_inclusive_and_an_env_without_success_gives_no_table():
  _, buf = summary.arms(ROWS, level=0.5)
  assert (buf.succeeded, buf.reached) == (2, (2000, 4000))
  assert summary.arms([{k: v for k, v in r.items() if k != "eval_success"} for r in ROWS]) == []


def test_format_table_lines():
  text = summary.format_table(summary.arms(ROWS), buffer="episodic")
  assert text.splitlines() == [
    "| arm | final success | seeds at >= 90% (end) | first success, per seed | 90%, per seed |",
    "| --- | --- | --- | --- | --- |",
    "| baseline | 0.00 | 0/2 | - 2k | - - |",
    "| episodic buffer 40% | 0.75 | 1/2 | 2k 4k | 3k - |",
  ]
