#!/usr/bin/env bash
# The calibration of conf/backend/sim_shifted.yaml (issue 9): SQP with the paper's planner timing
# on a ledger no study uses (seed 101), mechanical throws and hand lobs, over the two assumptions
# the shifted-world ablation found decisive: the stereo rig's noise the filter is not told
# (noise_scale: 1.0 = the documented 0.5 px) and the servo's dead time (40-80 ms reported by EGM
# users). The perception and joint-data latencies are the paper's ~5 ms (sim_shifted's values).
# One world for every condition: the chosen values (noise 1.0, 60 ms) are in sim_shifted.yaml.
#   bash benchmarks/shifted_calibration.sh [TRIALS]   # default 50; results in multirun/shifted_calibration
# Measured (this machine, 50 throws per cell; mechanical / hand lob):
#   noise 1.0: 40 ms 92 % / 88 %;  60 ms 78 % / 80 %
#   noise 1.5: 40 ms 84 % / 92 %;  60 ms 70 % / 80 %
#   noise 2.0: 40 ms 72 % / -  ;   60 ms 54 % / -
set -euo pipefail
cd "$(dirname "$0")/.."
N=${1:-50}
python -m harness -m controller=sqp thrower=mechanical,hand_lob backend=sim_shifted controller.latency_mode=paper \
    progress=false loop.latency_mode=modelled trials=$N seed=101 sweep_name=shifted_calibration \
    backend.perception.noise_scale=1.0,1.5,2.0 backend.actuator.dead_time_s=0.04,0.06
