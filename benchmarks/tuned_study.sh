#!/usr/bin/env bash
# Issue 12 on the credible world: tuned SQP vs untuned SQP, the hybrid vs SQP and BGS, paired on
# the held-out evaluation ledger (seed 0: never a tuning seed; the tuners used 2000 and 12000),
# the study's settings (loop latency modelled, the paper's planner timing), 2 joblib workers.
#   bash benchmarks/tuned_study.sh [TRIALS_MECHANICAL] [TRIALS_OTHER]   # default 100 / 50
#   python -m reports /work/runs/e/tuned_study --out /work/runs/e/tuned_study_report
# Rows: sqp, sqp_tuned (conf/controller/sqp_tuned.yaml = sqp + conf/tune/tuned/sqp_cma.yaml),
# bgs, hybrid (the default switch) and hybrid_tuned (conf/controller/hybrid_tuned.yaml).
# Runs resume: re-run with larger TRIALS to add throws to every cell.
set -euo pipefail
cd "$(dirname "$0")/.."
N=${1:-100}
M=${2:-50}
OUT=${TUNED_STUDY_DIR:-/work/runs/e/tuned_study}
C="progress=false loop.latency_mode=modelled hydra.sweep.dir=$OUT hydra/launcher=joblib hydra.launcher.n_jobs=2"
run() { nice -n 10 python -m harness -m $C "$@"; }
OTHER=slow,hand_lob,yaw_m9.5,yaw_8
run controller=sqp,sqp_tuned thrower=mechanical controller.latency_mode=paper trials=$N
# (one hybrid option per command: an override under controller.intercept must compose with the
# sweep's first config, which a controller=a,b sweep builds from the default controller, sqp)
run controller=hybrid thrower=mechanical controller.intercept.latency_mode=paper trials=$N
run controller=hybrid_tuned thrower=mechanical controller.intercept.latency_mode=paper trials=$N
run controller=bgs thrower=mechanical trials=$N
run controller=sqp thrower=$OTHER controller.latency_mode=paper trials=$M
run controller=sqp_tuned thrower=$OTHER controller.latency_mode=paper trials=$M
run controller=hybrid thrower=$OTHER controller.intercept.latency_mode=paper trials=$M
run controller=hybrid_tuned thrower=$OTHER controller.intercept.latency_mode=paper trials=$M
run controller=bgs thrower=$OTHER trials=$M
