"""Train an agent: `python train.py [--config configs/X.yaml] [key=value ...] [--resume]`.

Without arguments it runs the small default (PPO on PointMass, a few minutes on 2 CPU cores).
"""

import argparse
import os
import sys

from mjx_starts import runtime

runtime.configure()  # XLA:CPU flags before JAX starts (see mjx_starts/runtime.py)


def main(argv=None):
  parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  parser.add_argument("--config", default="configs/default.yaml", help="YAML config (default: configs/default.yaml)")
  parser.add_argument("--out", default="runs", help="folder for run folders (default: runs)")
  parser.add_argument("--resume", action="store_true", help="continue from the run's last checkpoint")
  parser.add_argument("--max-chunks", type=int, default=None, help="stop after this many evaluations")
  parser.add_argument("--no-progress", action="store_true")
  parser.add_argument(
    "--distributed",
    action="store_true",
    help="several processes or hosts: call jax.distributed.initialize() first (SLURM, Open MPI and other "
    "clusters are detected; elsewhere give the three options below); docs/training.md",
  )
  parser.add_argument("--coordinator", default=None, help="with --distributed: host:port of process 0")
  parser.add_argument("--num-processes", type=int, default=None, help="with --distributed: how many processes")
  parser.add_argument("--process-id", type=int, default=None, help="with --distributed: this process's index")
  parser.add_argument("overrides", nargs="*", help="key=value, e.g. starts.ratio=0.2 ppo.num_envs=64")
  args = parser.parse_args(argv)

  given = {"--coordinator": args.coordinator, "--num-processes": args.num_processes, "--process-id": args.process_id}
  if not args.distributed and any(v is not None for v in given.values()):
    parser.error(f"{', '.join(k for k, v in given.items() if v is not None)}: only with --distributed")
  if args.distributed:
    import jax

    jax.distributed.initialize(args.coordinator, args.num_processes, args.process_id)
  from mjx_starts import checkpoint, config, plots, rules, runner
  from mjx_starts.experiments import summary

  try:
    cfg = config.load(args.config, tuple(args.overrides))
  except config.ConfigError as e:
    parser.exit(2, f"config error: {e}\n")
  try:
    folder, wall = runner.run(
      cfg, args.out, resume=args.resume, max_chunks=args.max_chunks, progress=not args.no_progress
    )
  except runner.NonFiniteError as e:
    parser.exit(3, f"stopped: {e}\n")
  except checkpoint.CheckpointError as e:
    parser.exit(5, f"resume: {e}\n")
  if args.distributed and jax.process_index() != 0:
    return  # process 0 writes the run folder and reports
  print(f"done in {wall:.0f} s: {folder}/metrics.jsonl")
  table = summary.arms(plots.load(os.path.join(folder, "metrics.jsonl")))
  if table:
    buffer = cfg.starts.buffer if rules.get(cfg.starts.buffer).has_buffer else None
    print(summary.format_table(table, buffer=buffer))
  print(f"curves: {folder}/curves.png")


if __name__ == "__main__":
  main(sys.argv[1:])
