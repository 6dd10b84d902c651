#!/usr/bin/env bash
# The credible-world comparison of issue 9 (docs/report/report.md): hold, SQP (the paper's
# planner timing: 43 +- 21 ms solves drawn per trial), BGS (re-trained on the credible sim) and
# the hybrid, on sim and sim_shifted, loop latency modelled (bit-reproducible), seed 0.
#   bash benchmarks/credible_study.sh [TRIALS]      # default 50 throws per cell
#   python -m reports multirun/credible docs/training_logs --out docs/report
# Runs resume: re-run with a larger TRIALS to add throws to every cell.
set -euo pipefail
cd "$(dirname "$0")/.."
N=${1:-50}
C="progress=false loop.latency_mode=modelled trials=$N sweep_name=credible"
T=mechanical,slow,fast,hand_lob
python -m harness -m controller=sqp thrower=$T backend=sim controller.latency_mode=paper $C
python -m harness -m controller=sqp thrower=mechanical,hand_lob backend=sim_shifted controller.latency_mode=paper $C
python -m harness -m controller=hold thrower=$T backend=sim $C
python -m harness -m controller=bgs thrower=mechanical,hand_lob backend=sim $C
python -m harness -m controller=bgs thrower=mechanical backend=sim_shifted $C
python -m harness -m controller=hybrid thrower=mechanical backend=sim controller.intercept.latency_mode=paper $C
# time-step convergence: the same ledger at twice the physics rate
python -m harness -m controller=sqp thrower=mechanical backend=sim backend.physics_rate_hz=1200 controller.latency_mode=paper $C
