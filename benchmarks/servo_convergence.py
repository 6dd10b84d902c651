"""Time-step convergence with the servo actuator: SQP and BGS at two physics rates, same ledger.

Runs (unless ``--no-run``) the sweep

    python -m harness -m controller=sqp,bgs backend.physics_rate_hz=600,1200 \\
        backend.actuator.model=servo trials=N sweep_name=NAME hydra/launcher=joblib

then reads every job's records and writes, per controller and rate, the catch rate with its
Clopper-Pearson 95 % interval, and per controller the share of paired trials (same seed and
trial) whose outcome (caught or not, and the outcome kind) agrees between the two rates, to
``benchmarks/results/servo_convergence.json``::

    python benchmarks/servo_convergence.py --trials 100
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

from harness.records import JOB_STATUS, read_trials
from harness.stats import clopper_pearson

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=100)
    ap.add_argument("--rates", default="600,1200")
    ap.add_argument("--controllers", default="sqp,bgs")
    ap.add_argument("--sweep-name", default="h5_servo_convergence")
    ap.add_argument("--no-run", action="store_true", help="only read an existing sweep")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "servo_convergence.json")
    args = ap.parse_args()
    cmd = [sys.executable, "-m", "harness", "-m", f"controller={args.controllers}",
           f"backend.physics_rate_hz={args.rates}", "backend.actuator.model=servo", f"trials={args.trials}",
           f"sweep_name={args.sweep_name}", "hydra/launcher=joblib", "hydra.launcher.n_jobs=2", "progress=false"]
    if not args.no_run:
        subprocess.run(cmd, cwd=ROOT, check=True)
    sweep = ROOT / "multirun" / args.sweep_name
    rows = {}
    for status in sorted(sweep.rglob(JOB_STATUS)):
        df = read_trials(status.parent)
        if df.empty:
            continue
        extra = json.loads(df["extra"].iloc[0])
        rate = float(extra["timing"]["physics_rate_hz"])
        assert extra["timing"]["actuator"]["model"] == "servo", status
        rows[(df["controller"].iloc[0], rate)] = df.set_index(["seed", "trial"])
    result = {"command": " ".join(cmd[1:]), "sweep": str(sweep.relative_to(ROOT)), "controllers": {}}
    for ctrl in args.controllers.split(","):
        rates = sorted(r for c, r in rows if c == ctrl)
        per_rate = {}
        for r in rates:
            df = rows[(ctrl, r)]
            n, k = int(len(df)), int(df["caught"].sum())
            lo, hi = clopper_pearson(k, n)
            per_rate[f"{r:g}"] = {"n": n, "caught": k, "rate": k / n, "ci95": [lo, hi],
                                  "outcomes": df["outcome"].value_counts().to_dict()}
        entry = {"by_rate": per_rate}
        if len(rates) >= 2:
            a, b = rows[(ctrl, rates[0])], rows[(ctrl, rates[1])]
            common = a.index.intersection(b.index)
            same_caught = int((a.loc[common, "caught"] == b.loc[common, "caught"]).sum())
            same_outcome = int((a.loc[common, "outcome"] == b.loc[common, "outcome"]).sum())
            entry["paired"] = {"rates": [rates[0], rates[1]], "n_pairs": int(len(common)),
                               "agree_caught": same_caught / len(common),
                               "agree_outcome": same_outcome / len(common)}
        result["controllers"][ctrl] = entry
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
