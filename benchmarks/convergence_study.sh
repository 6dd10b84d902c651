#!/usr/bin/env bash
# Time-step convergence of the credible world (issue 9, "What it must show"): SQP (the paper's
# planner timing, 43 +- 21 ms solves drawn per trial) and BGS on backend=sim, mechanical throws,
# the same ledger (seed 0), at physics_rate_hz 600 and 1200; then the paired agreement per
# controller (benchmarks/paired_agreement.py) -> benchmarks/results/convergence.json.
#   nice -n 10 bash benchmarks/convergence_study.sh [TRIALS] [SWEEP_DIR] [OUT_JSON]
#   (defaults: 200, multirun/convergence, benchmarks/results/convergence.json)
# Runs resume: re-running adds only the trials that are not there yet.
set -euo pipefail
cd "$(dirname "$0")/.."
N=${1:-200}
DIR=${2:-multirun/convergence}
OUT=${3:-benchmarks/results/convergence.json}
C="progress=false loop.latency_mode=modelled trials=$N thrower=mechanical backend=sim hydra.sweep.dir=$DIR hydra/launcher=joblib hydra.launcher.n_jobs=2"
python -m harness -m controller=sqp controller.latency_mode=paper backend.physics_rate_hz=600,1200 $C
python -m harness -m controller=bgs backend.physics_rate_hz=600,1200 $C
S=$DIR/sqp/mechanical/sim/seed0
B=$DIR/bgs/mechanical/sim/seed0
L=loop.latency_mode=modelled/run
python benchmarks/paired_agreement.py --out "$OUT" \
  "$S/backend.physics_rate_hz=600/controller.latency_mode=paper/$L" "$S/backend.physics_rate_hz=1200/controller.latency_mode=paper/$L" \
  "$B/backend.physics_rate_hz=600/$L" "$B/backend.physics_rate_hz=1200/$L"
