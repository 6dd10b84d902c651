"""SQP plans with the cost weights as NLP parameters vs the baked-in constants of a baseline.

The weights ``(w_p, w_v, lam, v_c)`` became parameters of the compiled NLP (one solver for every
tuning candidate). The optimisation problem is the same, but CasADi's expression graph is not
(constants were folded into it), so plans may differ by rounding. This solves the same first
plans (multi-start, default weights, ``n`` ballistic throws from a fixed seed) in a temporary
``git worktree`` of a baseline commit (default 64eebc7) and in the current tree, each in its own
process with its own solver cache, and reports the largest difference of the decision vectors.

Writes ``benchmarks/results/sqp_weights_equivalence.json``::

    python benchmarks/sqp_weights_equivalence.py [--baseline 64eebc7] [--throws 20]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent

RUNNER = r"""
import sys
import numpy as np
from harness.robot import load_robot
try:  # the SQP package after its split into modules
    from controllers.sqp.ball_polynomial import BallPrediction, ballistic_coefficients
    from controllers.sqp.parameters import ProblemSpec
    from controllers.sqp.planner import CatchPlanner, PlannerOptions
except ImportError:  # a baseline before it
    from controllers.sqp.problem import ProblemSpec, BallPrediction, ballistic_coefficients
    from controllers.sqp.solver import CatchPlanner, PlannerOptions
from controllers.sqp.problem import CatchProblem
from controllers.sqp.solver import CatchSolver
robot = load_robot()
pb = CatchProblem(robot, ProblemSpec())
planner = CatchPlanner(robot, pb, CatchSolver(pb), PlannerOptions())
home = np.asarray(robot.home, float)
rng = np.random.default_rng(0)
out = []
for _ in range(int(sys.argv[2])):
    p0 = np.array([3.9, rng.uniform(-0.3, 0.3), 0.35])
    v0 = np.array([-4.6, rng.uniform(-0.3, 0.3), 5.2])
    first = planner.first_plan(home, np.zeros(7), 0.05, BallPrediction(0.0, ballistic_coefficients(p0, v0)))
    res = first.best if hasattr(first, "best") else first[0]  # MultiStartResult, or a baseline's tuple
    out.append(res.plan.w() if res.plan is not None else np.full(8, np.nan))
np.save(sys.argv[1], np.array(out))
"""


def solve_in(tree: Path, out: Path, throws: int, cache: Path) -> np.ndarray:
    env = {"PYTHONPATH": str(tree), "JAX_PLATFORMS": "cpu", "AGILE_CACHE": str(cache), "PATH": "/usr/bin:/bin",
           "HOME": str(Path.home())}
    subprocess.run([sys.executable, "-c", RUNNER, str(out), str(throws)], cwd=tree, env=env, check=True,
                   capture_output=True, text=True)
    return np.load(out)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--baseline", default="64eebc7")
    ap.add_argument("--throws", type=int, default=20)
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "sqp_weights_equivalence.json"))
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="sqp_eq_") as tmp:
        tmp = Path(tmp)
        tree = tmp / "baseline"
        subprocess.run(["git", "worktree", "add", "--detach", str(tree), args.baseline], cwd=ROOT, check=True,
                       capture_output=True)
        try:
            a = solve_in(tree, tmp / "baseline.npy", args.throws, tmp / "cache_baseline")
            b = solve_in(ROOT, tmp / "current.npy", args.throws, tmp / "cache_current")
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(tree)], cwd=ROOT, capture_output=True)
    both = np.isfinite(a).all(axis=1) & np.isfinite(b).all(axis=1)
    diff = np.abs(a[both] - b[both])
    result = {"baseline": args.baseline, "throws": args.throws, "both_solved": int(both.sum()),
              "bit_identical_plans": int(np.all(diff == 0.0, axis=1).sum()),
              "max_abs_diff_w": float(diff.max()) if diff.size else float("nan")}
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
