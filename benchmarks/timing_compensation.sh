#!/usr/bin/env bash
# Does the calibrated stand-in for the real cell (backend=sim_shifted) still fail a well-timed SQP?
# The paper (footnote 1) pre-compensates the lower-level controller's delays by commanding the
# plan ahead of the planned time; here that is controller.command_lead_s (the plan commanded at
# obs.t + lead). sim_shifted's servo has 60 ms of dead time; the controller's nominal is sim's
# 40 ms. Also the cameras' field of view (backend.perception.image_*_px; 0 = unlimited).
# SQP with the paper's planner timing, on the calibration ledger (seed 101), 100 throws a cell.
#   bash benchmarks/timing_compensation.sh [TRIALS]    # records in multirun/timing_compensation
#   python -m reports multirun/timing_compensation --out <dir>
# Measured (2026-12-15, this 2-core machine; caught of 100 mechanical / 99 reachable hand lobs;
# every failure at lead >= 0.02 s is a bounce-out):
#   command_lead_s 0     : 75 % / 79.8 %   (field of view unlimited: 75 % / 76.8 %)
#   command_lead_s 0.02  : 93 % / 84.8 %
#   command_lead_s 0.04  : 94 % / 94.9 %
#   command_lead_s 0.06  : 71 % / 97.0 %
# Across the 40-80 ms EGM users report (the third sweep, uncompensated, 2026-12-15, 100 throws; mechanical / lobs %):
#   dead_time_s 0.04 93 / 84.8, 0.05 86 / 81.8, (0.06: 75 / 79.8 above), 0.07 69 / 77.8, 0.08 61 / 79.8
# Every point on one map with the real cell's target: python benchmarks/calibration_map.py <sweeps> (docs/calibration).
set -euo pipefail
cd "$(dirname "$0")/.."
N=${1:-100}
COMMON="controller=sqp thrower=mechanical,hand_lob backend=sim_shifted controller.latency_mode=paper
        loop.latency_mode=modelled progress=false trials=$N seed=101"
python -m harness -m $COMMON sweep_name=timing_compensation controller.command_lead_s=0,0.02,0.04,0.06
python -m harness -m $COMMON sweep_name=timing_compensation backend.perception.image_width_px=0 backend.perception.image_height_px=0
python -m harness -m $COMMON backend.actuator.dead_time_s=0.04,0.05,0.07,0.08 sweep_name=timing_compensation_dead_time
