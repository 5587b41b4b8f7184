#!/usr/bin/env bash
# Brax's own PPO and SAC with and without start buffers (benchmarks/brax_starts.py) on the GPU machine:
# one process per task and arm, all at once on the one GPU (the tasks are small: tens of envs), with a
# persistent compilation cache so the seeds after a process's first reuse its programs. Device call
# (carry [".whl"], one line):
#   bash benchmarks/gpu/brax_starts.sh ppo_thrower sac_fetch_reach sac_point_mass_far
# Each process stops at CAP seconds (default 520); $OUT gets <task>_<arm>.json (the seeds finished so far)
# and one log with every process's last lines. STEPS, EVALS: the tasks' budget and evaluation count (default
# theirs); STARTS: the buffer arm's `--starts` overrides (e.g. "buffer=learnability"); SEEDS (default 0-4).
set -u
cd "$(dirname "$0")/../.." || exit 1
. benchmarks/gpu/setup.sh
export JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS=0 JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES=0
OUT=${OUT:-$PWD/runs/gpu_out}
mkdir -p "$OUT"
nvidia-smi -L
echo "[brax_starts] installed in $(( $(date +%s) - T0 )) s"
for t in "$@"; do
  for arm in baseline buffer; do
    timeout "${CAP:-520}" python3 benchmarks/brax_starts.py --task "$t" --arms $arm --seeds ${SEEDS:-0 1 2 3 4} \
      ${STEPS:+--steps $STEPS} ${EVALS:+--evals $EVALS} ${STARTS:+--starts $STARTS} \
      --out "$OUT/${t}_$arm.json" > "/tmp/${t}_$arm.log" 2>&1 &
  done
done
wait
for f in /tmp/*_baseline.log /tmp/*_buffer.log; do echo "== $f"; grep -v -i warp "$f" | tail -n 8; done | tee "$OUT/brax_starts.log"
echo "[brax_starts] $(( $(date +%s) - T0 )) s in all"
