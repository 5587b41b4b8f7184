#!/usr/bin/env bash
# The difficulty dial (benchmarks/dial.py, docs/dial.md) on the GPU machine, as one device call:
#
#   SETTINGS="point_mass_far_d22,point_mass_far_d30" bash benchmarks/gpu/dial.sh
#
# Sets up as setup.sh says (the carried wheels, no preallocation), then runs one `benchmarks/dial.py` process per (setting,
# arm), JOBS (default 8) at a time on the one GPU (no preallocation: each process takes what it uses), all
# writing into one dial folder, and packs that folder's summaries and metrics (no checkpoints) into
# $OUT/dial.tgz with the log in $OUT/dial.log. Every process stops at the call's deadline (CALL_LIMIT, default
# 560 s from the start); an arm cut off there is lost on a cold machine (the next call starts bare), so
# choose SETTINGS that fit. The random touch rates are read from rates.json carried in RATES_FROM (default
# runs/dial_in: carry it), so no process measures them. Environment: SETTINGS (comma-separated, default
# the PointMass family), ARMS (default all five), BUDGET (default ppo=400000,ddpg=80000), SEEDS (6), FIRST_SEED
# (dial.py's, 3000), RATE_EPISODES (0: no touch rates, none carried needed), JOBS;
# DRY=1 skips the install (a check on this machine: PATH=.venv/bin:$PATH DRY=1 BUDGET=ppo=16000,ddpg=4000 ...).
set -u
cd "$(dirname "$0")/../.." || exit 1
OUT=${OUT:-$PWD/runs/gpu_out}
W=${WORK:-$PWD/runs/gpu}/dial
mkdir -p "$OUT" "$W"
. benchmarks/gpu/setup.sh
cp "${RATES_FROM:-runs/dial_in}/rates.json" "$W/rates.json" || echo "[dial] no rates.json carried: each process measures"
SETTINGS=${SETTINGS:-point_mass_far_d22,point_mass_far_d30,point_mass_far_d40,point_mass_far_d50}
ARMS=${ARMS:-ppo_baseline,ppo_episodic_40,ppo_flat_td_40,ddpg_baseline,ddpg_episodic_60}
jobs=()
for s in ${SETTINGS//,/ }; do for a in ${ARMS//,/ }; do jobs+=("$s $a"); done; done
echo "[dial] ${#jobs[@]} arms, ${JOBS:-8} at a time, $(( DEADLINE - $(date +%s) )) s to the deadline"
printf '%s\n' "${jobs[@]}" | xargs -P "${JOBS:-8}" -L 1 bash -c '
  left=$(( '"$DEADLINE"' - $(date +%s) - 15 ))
  [ $left -gt 30 ] || { echo "[dial] $0 $1: skipped, ${left} s left"; exit 0; }
  s0=$(date +%s)
  timeout $left python3 benchmarks/dial.py --out '"$W"' --settings $0 --arms $1 --budget '"${BUDGET:-ppo=400000,ddpg=80000}"' \
    --seeds '"${SEEDS:-6}"' --first-seed '"${FIRST_SEED:-3000}"' '"${RATE_EPISODES:+--rate-episodes $RATE_EPISODES}"' > '"$W"'/$0.$1.log 2>&1
  echo "[dial] $0 $1: rc $? in $(( $(date +%s) - s0 )) s: $(grep -E ": [0-9]+/[0-9]+ seeds at 90|Error|error:" '"$W"'/$0.$1.log | tail -1)"
' 2>&1 | tee "$OUT/dial.log"
python3 benchmarks/dial.py --out "$W" --report-only > "$W/report.log" 2>&1 || echo "[dial] report failed"
(cd "$W" && tar czf "$OUT/dial.tgz" --exclude=checkpoints --exclude=tb . )
echo "[dial] call took $(( $(date +%s) - T0 )) s"
