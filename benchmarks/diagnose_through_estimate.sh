#!/usr/bin/env bash
# Issue 7 §5 cases through the full field pipeline (twin run -> import -> estimate -> diagnose), i.e. with the
# estimated base state instead of the twin's ground truth. Prints one line per case; reports in OUT/diag_<case>/.
#   bash benchmarks/diagnose_through_estimate.sh [OUT]   (default outputs/diagnose_through_estimate)
set -euo pipefail
cd "$(dirname "$0")/.."
B=.venv/bin/rina-logs
O=${1:-outputs/diagnose_through_estimate}
declare -A EFFECT=(
  [clean]=""
  [payload]="--effect payload:mass=2.0,x=0.06,y=0.0,z=0.09"
  [friction_FR]="--effect joint_friction:joints=FR_*,coulomb=0.3,viscous=0.05"
  [motor_RL_thigh]="--effect motor_scale:joints=RL_thigh,scale=0.8"
  [delay_4ms]="--effect command_delay:steps=2"
)
CASES="clean payload friction_FR motor_RL_thigh delay_4ms"
for c in $CASES; do
  # shellcheck disable=SC2086  # the effect options are meant to split
  $B twin run --scenario mount --duration 6 ${EFFECT[$c]} --undeclared --no-progress --force --out "$O/logs/$c.mcap"
done
$B import "$O/logs" --out "$O/runs" --force
$B estimate "$O"/runs/*.parquet --out "$O/est" --force
for c in $CASES; do
  $B diagnose "$O/est/$c.parquet" --out "$O/diag_$c" --force
done
