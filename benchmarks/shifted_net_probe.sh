#!/usr/bin/env bash
# Can the real pocket's material calibrate sim_shifted (issue 9)? The paper's SQP (its planner
# timing) on sim_shifted, on the calibration ledger (seed 101, no study uses it), mechanical
# throws and hand lobs, over the two undocumented mesh parameters: the pocket's stiffness at its
# centre and its Hunt-Crossley energy absorption (sim_shifted: 2000 N/m, 3000 N s/m^2).
#   bash benchmarks/shifted_net_probe.sh [TRIALS] [OUT]   # default 100 throws, /tmp/shifted_net_probe
# Measured (this 2-core machine, 2026-12-15, 100 throws per cell; mechanical / hand lob, %):
#                 k = 1500   k = 2000   k = 3000 N/m
#   lam 1500:      3 / 55     0 / 1      0 / 0
#   lam 3000:     71 / 77    75 / 80     2 / 61
#   lam 5000:     63 / 77    68 / 77    64 / 82
# A cliff, not a dial: within a 1.5x band of an undocumented stiffness the mechanical rate goes
# 75 -> 2 % (the added failures all bounce-outs). No pair of these values puts mechanical at
# 80-85 % and hand lobs at 62-75 % together (lobs stay >= 77 % wherever mechanical is >= 63 %),
# so the pocket's material is not used to calibrate.
# Pre-compensated as footnote 1 suggests (controller.command_lead_s=0.04, the second sweep below,
# lam 3000, 2026-12-15, 100 throws; mechanical / hand lob %): k 1500 96 / 96.0, 2000 94 / 94.9,
# 2500 99 / 83.8, 3000 21 / 88.9 (every failure a bounce-out). The same cliff for mechanical
# throws (99 -> 21 % from 2500 to 3000 N/m), lobs >= 83.8 % throughout: no stiffness meets both.
set -euo pipefail
cd "$(dirname "$0")/.."
N=${1:-100}
OUT=${2:-/tmp/shifted_net_probe}
python -m harness -m controller=sqp thrower=mechanical,hand_lob backend=sim_shifted controller.latency_mode=paper \
    progress=false loop.latency_mode=modelled trials=$N seed=101 \
    backend.net.hunt_crossley_n_s_per_m2=1500,3000,5000 backend.net.stiffness_n_per_m=1500,2000,3000 \
    hydra.sweep.dir=$OUT
python -m harness -m controller=sqp thrower=mechanical,hand_lob backend=sim_shifted controller.latency_mode=paper \
    controller.command_lead_s=0.04 progress=false loop.latency_mode=modelled trials=$N seed=101 \
    backend.net.stiffness_n_per_m=1500,2000,2500,3000 hydra.sweep.dir=${OUT}_lead40
