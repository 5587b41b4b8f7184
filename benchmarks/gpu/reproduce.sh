#!/usr/bin/env bash
# A `mjx_starts.reproduce` figure on the GPU machine, as one device call, every arm at once:
#
#   bash benchmarks/gpu/reproduce.sh fig2_rare            # carry [".whl"]
#
# Sets up as setup.sh says (the carried wheels, no preallocation), runs `python -m mjx_starts.reproduce FIG
# --only ARM` for every arm of FIG as its own process on the one GPU (all at once: their compiles overlap on
# the CPU cores), then draws the figure (`--plot-only`), and packs the run folder's metrics, configs,
# `reproduce.json` wall-clocks, figure and table (no checkpoints) into $OUT/FIG.tgz, logs in $OUT/FIG.log.
# Every process stops at the call's deadline (CALL_LIMIT, default 560 s); an arm cut off keeps its chunks
# up to its last checkpoint in the tarball's metrics (the table says how far each arm got). Extra arguments
# after FIG go to every arm's command (e.g. --set total_steps=200000); DRY=1 skips the install.
set -u
cd "$(dirname "$0")/../.." || exit 1
FIG=${1:?usage: bash benchmarks/gpu/reproduce.sh FIG [reproduce args]}
shift
OUT=${OUT:-$PWD/runs/gpu_out}
W=${WORK:-$PWD/runs/gpu}/$FIG
mkdir -p "$OUT" "$W"
. benchmarks/gpu/setup.sh
arms=$(python3 -c "from mjx_starts import reproduce as r; print(' '.join(r.arms(r.FIGURES['$FIG'])))") || exit 1
echo "[reproduce] $FIG: $arms; $(( DEADLINE - $(date +%s) )) s to the deadline" | tee "$OUT/$FIG.log"
for a in $arms; do
  ( s0=$(date +%s)
    timeout $(( DEADLINE - s0 - 40 )) python3 -m mjx_starts.reproduce "$FIG" --out "$W" --only "$a" --no-progress "$@" \
      > "$W/$a.log" 2>&1
    echo "[reproduce] $a: rc $? in $(( $(date +%s) - s0 )) s: $(grep -E "chunks|Error" "$W/$a.log" | tail -1)" ) &
done 2>&1 | tee -a "$OUT/$FIG.log"  # tee ends when the last arm's subshell closes the pipe: all have ended
python3 -m mjx_starts.reproduce "$FIG" --out "$W" --plot-only > "$W/plot.log" 2>&1 || echo "[reproduce] plot failed"
tail -30 "$W/plot.log"
(cd "$W" && tar czf "$OUT/$FIG.tgz" --exclude=checkpoints --exclude=tb . )
echo "[reproduce] call took $(( $(date +%s) - T0 )) s" | tee -a "$OUT/$FIG.log"
