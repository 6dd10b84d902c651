#!/usr/bin/env bash
# Time-step convergence of the credible world (issue 9, "What it must show"): SQP (the paper's
# planner timing, 43 +- 21 ms solves drawn per trial) and BGS on backend=sim, mechanical throws,
# the same ledger (seed 0), at physics_rate_hz 600 and 1200; then the paired agreement per
# controller (benchmarks/paired_agreement.py) -> benchmarks/results/convergence.json; then the
# flipped trials once more with their trajectories (SWEEP_DIR_traced), to see where the rates part.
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
S=sqp/mechanical/sim/seed0
B=bgs/mechanical/sim/seed0
L=loop.latency_mode=modelled/run
PAIRS="$S/backend.physics_rate_hz=600/controller.latency_mode=paper/$L $S/backend.physics_rate_hz=1200/controller.latency_mode=paper/$L
       $B/backend.physics_rate_hz=600/$L $B/backend.physics_rate_hz=1200/$L"
pairs() { for p in $PAIRS; do printf '%s ' "$1/$p"; done; }
python benchmarks/paired_agreement.py --out "$OUT" $(pairs "$DIR")
# The trials that flip, again at both rates with their trajectories (a separate directory, same
# ledger), so that paired_agreement can say where the two rates part: before or at the first
# touch of the head, and how far apart the two balls were by then.
TR=${DIR%/}_traced
python - "$OUT" <<'PY' | while read -r ctrl trials; do
import json, sys
for c in json.load(open(sys.argv[1]))["comparisons"]:
    print(c["controller"], ",".join(str(f["trial"]) for f in c["flips"]) or "-")
PY
  [ "$trials" = "-" ] && continue
  extra=""; [ "$ctrl" = sqp ] && extra="controller.latency_mode=paper"
  python -m harness -m controller="$ctrl" $extra backend.physics_rate_hz=600,1200 start_trial="$trials" trials=1 \
    save_trajectories=true progress=false loop.latency_mode=modelled thrower=mechanical backend=sim \
    hydra.sweep.dir="$TR" hydra/launcher=joblib hydra.launcher.n_jobs=2
done
python benchmarks/paired_agreement.py --out "$OUT" $(pairs "$DIR") $(pairs "$TR")
