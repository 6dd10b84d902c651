"""Simulator-change equivalence: the same fixed ledgers on two trees, per-trial records compared.

For changes to ``sim/`` that must not change outcomes (issue 14's speed work). Runs, in each
tree's own process (``python -m harness``), SQP (planner latency ``modelled``) and BGS on the
mechanical and hand-lob throwers, ``trials`` throws each, ``loop.latency_mode=modelled``, so no
decision depends on wall time; then compares every record field by field with
:func:`benchmarks.equivalence.compare` (floats bit for bit; wall-clock fields ignored). A float
field that differs is also reported with its largest relative difference.

    git worktree add --detach /tmp/base <commit>
    git worktree add --detach /tmp/cur HEAD    # or --current . (uncommitted changes included)
    nice -n 10 python benchmarks/sim_equivalence.py --baseline /tmp/base --current /tmp/cur \\
        --out benchmarks/results/sim_equivalence.json

Exit code 0 when every compared value is identical, 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from benchmarks.equivalence import READER, compare  # noqa: E402

JOBS = (
    ("sqp", ("controller.latency_mode=modelled",)),
    ("bgs", ()),
)


def run_tree(tree: Path, out: Path, trials: int, seed: int, throwers: str) -> tuple[list[dict], float]:
    env = dict(os.environ, PYTHONPATH=str(tree), JAX_PLATFORMS="cpu")
    t0 = time.perf_counter()
    for controller, extra in JOBS:
        cmd = [sys.executable, "-m", "harness", "-m", f"controller={controller}", f"thrower={throwers}",
               f"trials={trials}", f"seed={seed}", "loop.latency_mode=modelled", *extra, "progress=false",
               f"hydra.sweep.dir={out / controller}"]
        with open(out.parent / f"{out.name}_{controller}.log", "w") as log:
            subprocess.run(cmd, cwd=tree, env=env, stdout=log, stderr=subprocess.STDOUT, check=True)
    wall = time.perf_counter() - t0
    rows_file = out.parent / f"{out.name}_rows.json"
    subprocess.run([sys.executable, "-c", READER, str(out), str(rows_file)], cwd=tree, env=env, check=True)
    return json.loads(rows_file.read_text()), wall


def max_relative(result: dict) -> dict:
    """Largest relative difference per differing float field (from the kept examples)."""
    out = {}
    for field, d in result["differences"].items():
        rel = [abs(e["baseline"] - e["current"]) / max(abs(e["baseline"]), 1e-300)
               for e in d["examples"]
               if isinstance(e["baseline"], float) and isinstance(e["current"], float)
               and math.isfinite(e["baseline"]) and math.isfinite(e["current"])]
        if rel:
            out[field] = max(rel)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", type=Path, required=True, help="checkout of the reference code")
    ap.add_argument("--current", type=Path, default=Path(__file__).resolve().parent.parent)
    ap.add_argument("--throwers", default="mechanical,hand_lob")
    ap.add_argument("--trials", type=int, default=30)
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--out", type=Path, default=None, help="JSON report (default: print only)")
    args = ap.parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix="sim_equivalence_"))
    base, wall_b = run_tree(args.baseline.resolve(), work / "baseline", args.trials, args.seed, args.throwers)
    cur, wall_c = run_tree(args.current.resolve(), work / "current", args.trials, args.seed, args.throwers)
    result = compare(base, cur)
    identical = not result["differences"] and result["n_compared"] == len(base) == len(cur) > 0
    report = {"identical": identical, "baseline_tree": str(args.baseline), "current_tree": str(args.current),
              "jobs": [c for c, _ in JOBS], "throwers": args.throwers.split(","), "trials": args.trials,
              "seed": args.seed, "wall_s": {"baseline": round(wall_b, 1), "current": round(wall_c, 1)},
              "max_relative_difference": max_relative(result), "work_dir": str(work), **result}
    for job, j in sorted(result["per_job"].items()):
        print(f"{job}: {j['identical']}/{j['n']} identical, caught {j['caught_baseline']} -> {j['caught_current']}")
    for field, d in sorted(result["differences"].items()):
        print(f"  differs: {field}: {d['count']} trials, e.g. {d['examples'][0]}")
    print(("IDENTICAL" if identical else "DIFFERENT") + f": {result['n_compared']} trials compared")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(report, indent=2, default=str) + "\n")
    return 0 if identical else 1


if __name__ == "__main__":
    raise SystemExit(main())
