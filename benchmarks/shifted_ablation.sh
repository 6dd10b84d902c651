#!/usr/bin/env bash
# Which of sim_shifted's differences from sim costs SQP how many points (mechanical throws, the
# paper's planner timing, seed 0, the same ledger as the paper study): the calibrated sim_shifted
# as it is, then one job per group of its values put back to sim's.
#   bash benchmarks/shifted_ablation.sh [TRIALS]    # default 100; results in multirun/shifted_ablation
set -euo pipefail
cd "$(dirname "$0")/.."
N=${1:-100}
run() { python -m harness -m controller=sqp thrower=mechanical backend=sim_shifted controller.latency_mode=paper \
          progress=false loop.latency_mode=modelled trials=$N sweep_name=shifted_ablation "$@"; }
run                                                                                  # sim_shifted as calibrated
run backend.actuator.dead_time_s=0.04 backend.actuator.bandwidth_hz=10.0           # servo as sim's
run backend.drag_scale=1.0                                                          # nominal aerodynamics
run backend.perception.latency_s=0.006 backend.perception.latency_jitter_s=0.0 backend.perception.dropout_prob=0.02  # perception timing/dropouts as sim's
run backend.joint_sensor.position_sigma=1.0e-5 backend.joint_sensor.velocity_sigma=1.0e-3  # joint noise as sim's
run backend.proximity.latency_s=0.004 backend.proximity.false_negative_prob=0.001  # proximity sensor as sim's
