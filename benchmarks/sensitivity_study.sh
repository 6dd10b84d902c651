#!/usr/bin/env bash
# Sensitivity curves of the credible world (issue 9): catch rate of SQP (the paper's planner
# timing, 43 +- 21 ms solves drawn per trial) and BGS on backend=sim, mechanical throws, the same
# ledger at every point (seed 0, trials 0..N-1), loop latency modelled, one factor varied per job:
#   (a) the pocket: backend.net.hunt_crossley_n_s_per_m2 (damping) and backend.net.stiffness_n_per_m
#   (b) the servo's command dead time backend.actuator.dead_time_s
#   (c) SQP's planner latency: controller.latency_mode=modelled, controller.modelled_solve_s
# Then the static-head restitution each pocket value means (benchmarks/net_response.py's centre
# drop, head up, 5.5 m/s, 600 Hz) -> SWEEP_DIR/_axis_notes.json (the report writes it
# under the tick labels) and, with every curve's catch rates, benchmarks/results/sensitivity.json.
#   nice -n 10 bash benchmarks/sensitivity_study.sh [TRIALS] [SWEEP_DIR] [OUT_JSON]
#   (defaults: 50 throws per point, multirun/sensitivity, benchmarks/results/sensitivity.json)
#   python -m reports multirun/sensitivity --out /work/runs/f/report
# Runs resume: re-run with a larger TRIALS to add throws to every point.
set -euo pipefail
cd "$(dirname "$0")/.."
N=${1:-50}
DIR=${2:-multirun/sensitivity}
OUT=${3:-benchmarks/results/sensitivity.json}
C="progress=false loop.latency_mode=modelled trials=$N thrower=mechanical backend=sim hydra.sweep.dir=$DIR hydra/launcher=joblib hydra.launcher.n_jobs=2"
HC=1000,2000,3000,4500,6000
K=1000,2000,4000
DEAD=0,0.02,0.04,0.06,0.08,0.10
SOLVE=0.005,0.02,0.043,0.08,0.10  # 0.10 s is the most SQP accepts with its re-plan cut-off (controller.replan_stop_s 0.10)
sqp() { python -m harness -m controller=sqp $C "$@"; }
bgs() { python -m harness -m controller=bgs $C "$@"; }
sqp controller.latency_mode=paper backend.actuator.dead_time_s=$DEAD
bgs backend.actuator.dead_time_s=$DEAD
sqp controller.latency_mode=modelled controller.modelled_solve_s=$SOLVE
sqp controller.latency_mode=paper backend.net.hunt_crossley_n_s_per_m2=$HC
bgs backend.net.hunt_crossley_n_s_per_m2=$HC
sqp controller.latency_mode=paper backend.net.stiffness_n_per_m=$K
bgs backend.net.stiffness_n_per_m=$K
mkdir -p "$DIR"
python - "$HC" "$K" "$DIR" "$OUT" <<'PY'
"""Static-head restitution of each swept pocket value (net_response's centre drop); the curves."""
import dataclasses, json, math, sys
from pathlib import Path
sys.path.insert(0, "benchmarks")
from net_response import configured_net, head_pose, impact, load_robot, make_backend  # noqa: E402
SPEED, RATE = 5.5, 600.0
robot, base = load_robot(), configured_net("sim")
q = head_pose(robot, "up")
notes, rows = {}, []
for key, field, values in (("backend.net.hunt_crossley_n_s_per_m2", "hunt_crossley_n_s_per_m2", sys.argv[1]),
                           ("backend.net.stiffness_n_per_m", "stiffness_n_per_m", sys.argv[2])):
    notes[key] = {"label": f"e = static-head restitution, centre drop at {SPEED} m/s (benchmarks/net_response.py)",
                  "values": {}}
    for text in values.split(","):
        b = make_backend(RATE, dataclasses.replace(base, **{field: float(text)}), robot)
        r = impact(b, q, SPEED, duration_s=0.4)
        b.close()
        e = r.e_normal if math.isfinite(r.e_normal) else None  # nan: the ball never came back out
        notes[key]["values"][text] = f"e {e:.3f}" if e is not None else "no rebound"
        rows.append({"key": key, "value": float(text), "e_normal": e,
                     "max_deflection_m": r.max_deflection_m, "contact_s": r.contact_s})
        print(f"{key}={text}: e_normal {e}, deflection {1e3 * r.max_deflection_m:.1f} mm")
Path(sys.argv[3], "_axis_notes.json").write_text(json.dumps(notes, indent=1) + "\n")
from reports.build import _job_overrides  # noqa: E402  (the report's own table of the sweep)
from reports.load import load_dirs  # noqa: E402
from reports.tables import sensitivity_table  # noqa: E402
trials = load_dirs([Path(sys.argv[3])]).trials
curves = sensitivity_table(trials, _job_overrides(trials)).to_dict(orient="records")
Path(sys.argv[4]).write_text(json.dumps(
    {"benchmark": "sensitivity_study", "command": "bash benchmarks/sensitivity_study.sh",
     "sweep": sys.argv[3], "git_commits": sorted(set(trials["git_commit"].astype(str))),
     "catch_rate": curves, "restitution_speed_mps": SPEED, "physics_rate_hz": RATE,
     "net_defaults": dataclasses.asdict(base), "restitution": rows},
    indent=1, default=float) + "\n")
PY
