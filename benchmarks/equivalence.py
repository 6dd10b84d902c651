"""Behaviour-equivalence check: per-trial records of a baseline commit vs the current tree.

Runs the same fixed subset of the study (default: hold, sqp, bgs x mechanical, slow, hand_lob x
10 throws, ``loop.latency_mode=modelled`` so the loop charges no wall time; SQP's own planner
latency is the measured solve time by default, so compare SQP with ``--override
controller.latency_mode=modelled`` (and the hybrid with ``controller.intercept.latency_mode=modelled``)
for records that can be identical) twice, each time through the tree's own CLI (``python -m harness -m ...``) in its own process:

* in a temporary ``git worktree`` of the baseline commit (default 17123af, before the
  architecture refactor), and
* in the current working tree (uncommitted changes included), or in ``--against PATH``, any
  other checkout (e.g. a worktree with one suspect commit reverted, to attribute a difference).

Each tree's own ``harness.records.read_trials`` reads its records back (the record layout may
differ between the trees), then every trial is compared field by field, keyed by (controller,
thrower, backend, seed, trial). Ignored: wall-clock and timing fields, ``git_commit``,
``package_version`` and ``config_hash`` (the hash covers every config key, so a new config
field with a default changes it without changing behaviour). Floats must be equal bit for bit
(NaN equals NaN). Columns only one side has are listed, not counted as differences; the
``extra`` JSON is compared key by key the same way.

Writes ``benchmarks/results/equivalence.json`` and prints a summary; exit code 0 when every
compared value is identical, 1 otherwise::

    python benchmarks/equivalence.py                 # the default subset
    python benchmarks/equivalence.py --trials 3 --controllers hold,sqp
    git worktree add --detach /tmp/suspect HEAD && (cd /tmp/suspect && git show REV -- FILE | git apply -R)
    python benchmarks/equivalence.py --against /tmp/suspect --out benchmarks/results/equivalence_without_REV.json
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_OUT = ROOT / "benchmarks" / "results" / "equivalence.json"
KEY = ("controller", "thrower", "backend", "seed", "trial")
IGNORED = (
    "wall_s", "git_commit", "package_version", "config_hash",
    "act_ms_median", "act_ms_max", "solve_ms_median", "solve_ms_max",
)
EXAMPLES_PER_FIELD = 5

# Run inside each tree's own interpreter process: that tree's reader, whatever its layout.
READER = r"""
import json, sys
from pathlib import Path
import numpy as np
from harness.records import JOB_STATUS, read_trials

rows = []
for status in sorted(Path(sys.argv[1]).rglob(JOB_STATUS)):
    df = read_trials(status.parent)
    for rec in df.to_dict(orient="records"):
        rows.append({k: (v.item() if isinstance(v, np.generic) else v) for k, v in rec.items()})
json.dump(rows, open(sys.argv[2], "w"), default=str)
"""


def _run(cmd: list[str], cwd: Path, log: Path) -> int:
    env = dict(os.environ, PYTHONPATH=str(cwd), JAX_PLATFORMS="cpu")
    with open(log, "w") as f:
        return subprocess.run(cmd, cwd=cwd, env=env, stdout=f, stderr=subprocess.STDOUT).returncode


def run_tree(tree: Path, work: Path, label: str, args: argparse.Namespace) -> tuple[list[dict], dict]:
    """Run the subset in ``tree``; its records (as plain dicts) and run facts."""
    out = work / f"{label}_runs"
    cmd = [
        sys.executable, "-m", "harness", "-m",
        f"controller={args.controllers}", f"thrower={args.throwers}", f"backend={args.backend}",
        f"trials={args.trials}", f"seed={args.seed}", "loop.latency_mode=modelled", "progress=false",
        *args.override,
        f"hydra.sweep.dir={out}",
    ]
    t0 = time.perf_counter()
    rc = _run(cmd, tree, work / f"{label}_run.log")
    wall = time.perf_counter() - t0
    rows_file = work / f"{label}_rows.json"
    rc_read = _run([sys.executable, "-c", READER, str(out), str(rows_file)], tree, work / f"{label}_read.log")
    if rc_read != 0:
        raise RuntimeError(f"{label}: reading records failed; see {work / f'{label}_read.log'}")
    rows = json.loads(rows_file.read_text())
    return rows, {"tree": str(tree), "exit_code": rc, "wall_s": round(wall, 1), "n_records": len(rows),
                  "command": " ".join(cmd[1:])}


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def compare(base: list[dict], cur: list[dict]) -> dict:
    """Field-by-field comparison of two record sets (see the module docstring)."""
    by_key = lambda rows: {tuple(r[k] for k in KEY): r for r in rows}  # noqa: E731
    b, c = by_key(base), by_key(cur)
    common = sorted(set(b) & set(c), key=str)
    b_cols = set().union(*(r.keys() for r in base)) if base else set()
    c_cols = set().union(*(r.keys() for r in cur)) if cur else set()
    diffs: dict[str, dict] = {}
    extra_only: dict[str, set] = {"baseline": set(), "current": set()}

    differing: set[tuple] = set()

    def note(field: str, key: tuple, vb, vc) -> None:
        differing.add(key)
        d = diffs.setdefault(field, {"count": 0, "examples": []})
        d["count"] += 1
        if len(d["examples"]) < EXAMPLES_PER_FIELD:
            d["examples"].append({"trial": dict(zip(KEY, key)), "baseline": vb, "current": vc})

    for key in common:
        rb, rc = b[key], c[key]
        for field in sorted((b_cols & c_cols) - set(IGNORED) - {"extra"}):
            if not _same(rb.get(field), rc.get(field)):
                note(field, key, rb.get(field), rc.get(field))
        eb = _flatten(json.loads(rb.get("extra") or "{}"))
        ec = _flatten(json.loads(rc.get("extra") or "{}"))
        extra_only["baseline"] |= set(eb) - set(ec)
        extra_only["current"] |= set(ec) - set(eb)
        for k in sorted(set(eb) & set(ec)):
            if not _same(eb[k], ec[k]):
                note(f"extra.{k}", key, eb[k], ec[k])
    per_job: dict[str, dict] = {}
    for key in common:
        job = "/".join(str(x) for x in key[:3])
        j = per_job.setdefault(job, {"n": 0, "caught_baseline": 0, "caught_current": 0, "identical": 0})
        j["n"] += 1
        j["caught_baseline"] += bool(b[key]["caught"])
        j["caught_current"] += bool(c[key]["caught"])
        j["identical"] += key not in differing
    return {
        "n_baseline": len(b),
        "n_current": len(c),
        "n_compared": len(common),
        "only_in_baseline": [dict(zip(KEY, k)) for k in sorted(set(b) - set(c), key=str)],
        "only_in_current": [dict(zip(KEY, k)) for k in sorted(set(c) - set(b), key=str)],
        "columns_only_in_baseline": sorted(b_cols - c_cols),
        "columns_only_in_current": sorted(c_cols - b_cols),
        "extra_keys_only_in_baseline": sorted(extra_only["baseline"]),
        "extra_keys_only_in_current": sorted(extra_only["current"]),
        "differences": diffs,
        "per_job": per_job,
    }


def _head(tree: Path) -> str:
    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=tree, capture_output=True, text=True).stdout.strip()
    dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=tree,
                           capture_output=True, text=True).stdout.strip()
    return head + ("+uncommitted" if dirty else "")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default="17123af", help="baseline commit (default: 17123af)")
    ap.add_argument("--controllers", default="hold,sqp,bgs")
    ap.add_argument("--throwers", default="mechanical,slow,hand_lob")
    ap.add_argument("--backend", default="sim")
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--against", type=Path, default=ROOT, help="the tree compared with the baseline (default: this one)")
    ap.add_argument("--keep", action="store_true", help="keep the temporary runs and logs")
    ap.add_argument("--override", action="append", default=[], metavar="KEY=VALUE",
                    help="extra override for both trees (repeatable), e.g. controller.latency_mode=modelled "
                         "with --controllers sqp: SQP's default planner latency is the measured wall time")
    args = ap.parse_args(argv)
    if args.trials < 1:
        ap.error(f"--trials must be >= 1, got {args.trials}")

    work = Path(tempfile.mkdtemp(prefix="equivalence_"))
    base_tree = work / "baseline_tree"
    subprocess.run(["git", "worktree", "add", "--detach", str(base_tree), args.baseline], cwd=ROOT,
                   check=True, capture_output=True)
    try:
        base_rows, base_run = run_tree(base_tree, work, "baseline", args)
        cur_rows, cur_run = run_tree(args.against.resolve(), work, "current", args)
    finally:
        subprocess.run(["git", "worktree", "remove", "--force", str(base_tree)], cwd=ROOT, capture_output=True)
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)
    result = compare(base_rows, cur_rows)
    identical = (not result["differences"] and not result["only_in_baseline"] and not result["only_in_current"]
                 and result["n_compared"] > 0)
    report = {
        "identical": identical,
        "baseline_commit": args.baseline,
        "current_commit": _head(args.against.resolve()),
        "subset": {"controllers": args.controllers.split(","), "throwers": args.throwers.split(","),
                   "backend": args.backend, "trials": args.trials, "seed": args.seed,
                   "loop.latency_mode": "modelled", "overrides": args.override},
        "ignored_fields": list(IGNORED),
        "runs": {"baseline": base_run, "current": cur_run},
        "machine": {"python": platform.python_version(), "cpu_count": os.cpu_count()},
        "command": "python benchmarks/equivalence.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        **result,
    }
    if args.keep:
        report["work_dir"] = str(work)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2, default=str) + "\n")
    print(f"{result['n_compared']} trials compared ({base_run['n_records']} baseline, {cur_run['n_records']} current)")
    for field, d in sorted(result["differences"].items()):
        print(f"  differs: {field}: {d['count']} trials, e.g. {d['examples'][0]}")
    for side in ("baseline", "current"):
        if result[f"columns_only_in_{side}"]:
            print(f"  columns only in {side}: {result[f'columns_only_in_{side}']}")
        if result[f"extra_keys_only_in_{side}"]:
            print(f"  extra keys only in {side}: {result[f'extra_keys_only_in_{side}']}")
    print("IDENTICAL" if identical else "DIFFERENT", f"-> {args.out}")
    return 0 if identical else 1


if __name__ == "__main__":
    raise SystemExit(main())
