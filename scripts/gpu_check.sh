#!/usr/bin/env bash
# The GPU check, one script for one GPU (an H100 with 16 CPU cores: under 9 minutes).
#   scripts/gpu_check.sh OUT_DIR            on the GPU: the learner bench at K=5 and K=100, fp32 and
#                                           bf16 (whole TD3 + RSWA K=100 2x256 updates/s, target 1000),
#                                           then a 20k-step Hopper-v5 run with the learner on CUDA and
#                                           4 CPU actors, resumed afterwards on the CPU
#   scripts/gpu_check.sh --dry-run OUT_DIR  the same steps on the CPU at toy sizes (what the suite runs)
# Each step writes OUT_DIR/<step>.json or .log; OUT_DIR/summary.json lists what ran and its exit codes.
# Not in it: CUDA graphs of the update step (not implemented).
set -uo pipefail
cd "$(dirname "$0")/.."
DRY=0
if [ "${1:-}" = "--dry-run" ]; then DRY=1; shift; fi
OUT=${1:?usage: scripts/gpu_check.sh [--dry-run] OUT_DIR}
mkdir -p "$OUT"
make -s bootstrap >"$OUT/bootstrap.log" 2>&1 || { tail -20 "$OUT/bootstrap.log"; exit 1; }
RSWA=.venv/bin/rswa
export MUJOCO_GL=${MUJOCO_GL:-egl}

if [ "$DRY" = 1 ]; then
  DEVICE=cpu KS=2 SECONDS_PER=0.1 THREADS=1 STEPS=600 ACTORS=2 RESUMED_STEPS=800 CAP=300
  RUN_SET=(--set network.hidden=[32,32] --set ensemble.k=2 --set warmup_steps=200 --set td3.batch_size=64
           --set eval_every=300 --set eval_episodes=1)
else
  DEVICE=cuda KS=5,100 SECONDS_PER=3 THREADS=16 STEPS=20000 ACTORS=4 RESUMED_STEPS=25000 CAP=420
  RUN_SET=(--set eval_every=5000 --set eval_episodes=5)
fi

results=()
step() {  # step NAME SECONDS COMMAND...: one step, bounded in time, its exit code kept
  local name=$1 limit=$2; shift 2
  echo "[gpu_check] $name" >&2
  timeout -s KILL "$limit" "$@" >"$OUT/$name.out" 2>"$OUT/$name.log"
  local rc=$?
  results+=("\"$name\": $rc")
  echo "[gpu_check] $name: exit $rc" >&2
}

[ "$DEVICE" = cuda ] && nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv >"$OUT/gpu.csv" 2>&1
step learner_bench "$CAP" "$RSWA" bench learner --device "$DEVICE" --ks "$KS" --seconds "$SECONDS_PER" \
  --threads "$THREADS" --json
step learner_run "$CAP" "$RSWA" train --config td3-rswa --env Hopper-v5 --steps "$STEPS" --actors "$ACTORS" \
  --device "$DEVICE" --out "$OUT/run" "${RUN_SET[@]}"
# The same run continued on the CPU: its config names the device, so the resume edits it there.
if [ -f "$OUT/run/config.yaml" ]; then
  sed -i -e 's/^device: .*/device: cpu/' -e "s/^total_env_steps: .*/total_env_steps: $RESUMED_STEPS/" \
    "$OUT/run/config.yaml"
fi
step cpu_resume "$CAP" "$RSWA" train --local --resume "$OUT/run"

summary=$(IFS=,; echo "${results[*]}")
echo "{\"dry_run\": $([ "$DRY" = 1 ] && echo true || echo false), \"device\": \"$DEVICE\", \"exit\": {$summary}}" \
  >"$OUT/summary.json"
cat "$OUT/summary.json"
