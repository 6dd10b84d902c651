"""Paired agreement of two runs on the same throw ledger (e.g. one controller at two physics rates).

    python benchmarks/paired_agreement.py DIR_A DIR_B [DIR_A DIR_B ...] [--out FILE] [--target 0.95]

Each pair of run directories (``…/run``, as the harness writes them) is read with
:func:`harness.records.read_trials`; trials are paired on (seed, trial) and kept where both are
reachable. Per pair of runs: the catch rate of each with its Clopper–Pearson 95 % interval,
whether each rate lies inside the other's interval, the exact McNemar p-value
(:func:`harness.stats.paired_table`), the share of pairs that agree on the caught flag and on
the exact outcome kind, and every pair that flips (trial, both outcomes, both closest
distances), so a flip can be looked at. Where both runs saved the flipped trial's trajectory
(``save_trajectories=true``), the flip also gets where the two runs part (:func:`divergence`):
whether the commands already differed before the ball first touched the head, and by how much
the two balls differed then. Writes JSON (default ``benchmarks/results/convergence.json``) and
prints one line per pair of runs.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from harness.protocols import EpisodeTrace
from harness.records import load_trace, read_identity, read_trials, trace_path
from harness.stats import clopper_pearson, paired_table, reachable_mask

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_OUT = ROOT / "benchmarks" / "results" / "convergence.json"


def _run(run_dir: Path) -> dict:
    df = read_trials(run_dir)
    if df.empty:
        raise SystemExit(f"error: {run_dir}: no trial records")
    ident = read_identity(run_dir) or {}
    return {"dir": str(run_dir), "frame": df.set_index(["seed", "trial"]).sort_index(),
            "overrides": ident.get("overrides", [])}


def _rate(caught: np.ndarray) -> dict:
    k, n = int(caught.sum()), int(caught.size)
    lo, hi = clopper_pearson(k, n)
    return {"n": n, "caught": k, "rate": k / n if n else float("nan"), "ci_low": lo, "ci_high": hi}


COMMAND_TOL_RAD = 1e-3  # commands "differ" beyond this (any joint, rad or m for the rail)
BALL_TOL_M = 1e-3  # balls "differ" beyond this


def _first(mask: np.ndarray) -> int | None:
    hit = np.flatnonzero(mask)
    return int(hit[0]) if hit.size else None


def _first_touch(tr: EpisodeTrace) -> int | None:
    touched = tr.in_pocket.astype(bool)
    for extra in (tr.touched_frame, tr.touched_net):
        if extra is not None:
            touched = touched | extra.astype(bool)
    return _first(touched)


def divergence(a: EpisodeTrace, b: EpisodeTrace) -> dict:
    """Where two traces of the same throw part (75 Hz ticks, compared over the common length):
    the first tick (time, s) at which the joint commands differ by more than
    :data:`COMMAND_TOL_RAD` and the balls by more than :data:`BALL_TOL_M`; the ball and head
    position differences at the first touch of the head (either run's, whichever is first)
    and the largest ball difference before it."""
    n = min(len(a.t), len(b.t))
    dq = np.max(np.abs(a.q_cmd[:n] - b.q_cmd[:n]), axis=1)
    dball = np.linalg.norm(a.ball_pos[:n] - b.ball_pos[:n], axis=1)
    dhead = np.linalg.norm(a.head_pos[:n] - b.head_pos[:n], axis=1)
    touches = [i for i in (_first_touch(a), _first_touch(b)) if i is not None and i < n]
    touch = min(touches) if touches else None
    cmd_i, ball_i = _first(dq > COMMAND_TOL_RAD), _first(dball > BALL_TOL_M)
    at = (lambda x, i: float(x[i]) if i is not None else None)  # noqa: E731
    return {
        "first_touch_s": at(a.t, touch),
        "commands_differ_from_s": at(a.t, cmd_i),
        "balls_differ_from_s": at(a.t, ball_i),
        "commands_differ_before_touch": bool(cmd_i is not None and (touch is None or cmd_i < touch)),
        "max_ball_diff_before_touch_m": float(dball[:touch].max()) if touch else None,
        "ball_diff_at_touch_m": at(dball, touch),
        "head_diff_at_touch_m": at(dhead, touch),
        "max_command_diff_before_touch": float(dq[:touch].max()) if touch else None,
    }


def _trace(run_dir: str, trial: int) -> EpisodeTrace | None:
    path = trace_path(Path(run_dir), trial)
    return load_trace(path) if path.is_file() else None


def compare(run_a: Path, run_b: Path) -> dict:
    """The agreement of two runs on the trials both ran (module docstring)."""
    a, b = _run(run_a), _run(run_b)
    common = a["frame"].index.intersection(b["frame"].index)
    fa, fb = a["frame"].loc[common], b["frame"].loc[common]
    keep = reachable_mask(fa) & reachable_mask(fb)
    fa, fb = fa.loc[keep], fb.loc[keep]
    ca, cb = fa["caught"].to_numpy(dtype=bool), fb["caught"].to_numpy(dtype=bool)
    ra, rb = _rate(ca), _rate(cb)
    table = paired_table(ca, cb)
    same_outcome = fa["outcome"].astype(str).to_numpy() == fb["outcome"].astype(str).to_numpy()
    flips = [
        {"seed": int(s), "trial": int(t), "outcome_a": str(fa.loc[(s, t), "outcome"]),
         "outcome_b": str(fb.loc[(s, t), "outcome"]),
         "closest_distance_m_a": float(fa.loc[(s, t), "closest_distance_m"]),
         "closest_distance_m_b": float(fb.loc[(s, t), "closest_distance_m"])}
        for (s, t), x, y in zip(fa.index, ca, cb, strict=True) if x != y
    ]  # fmt: skip
    for flip in flips:
        ta, tb = _trace(a["dir"], flip["trial"]), _trace(b["dir"], flip["trial"])
        if ta is not None and tb is not None:
            flip["divergence"] = divergence(ta, tb)
    return {
        "controller": str(fa["controller"].iloc[0]) if len(fa) else "",
        "a": {"dir": a["dir"], "overrides": a["overrides"], **ra},
        "b": {"dir": b["dir"], "overrides": b["overrides"], **rb},
        "a_inside_b_ci": bool(rb["ci_low"] <= ra["rate"] <= rb["ci_high"]),
        "b_inside_a_ci": bool(ra["ci_low"] <= rb["rate"] <= ra["ci_high"]),
        "pairs": table.n,
        "agree_caught": int(table.both + table.neither),
        "agree_caught_share": (table.both + table.neither) / table.n if table.n else float("nan"),
        "agree_outcome_share": float(same_outcome.mean()) if table.n else float("nan"),
        "a_only": table.a_only,
        "b_only": table.b_only,
        "mcnemar_p": table.p_value,
        "flips": flips,
    }


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dirs", nargs="+", type=Path, help="run directories, two per comparison (A B A B ...)")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--target", type=float, default=0.95, help="required share of agreeing pairs")
    args = ap.parse_args(argv)
    if len(args.dirs) % 2:
        ap.error(f"dirs must come in pairs (A B ...), got {len(args.dirs)}")
    for d in args.dirs:
        if not d.is_dir():
            ap.error(f"dirs: {d} is not a directory")
    if not 0.0 < args.target <= 1.0:
        ap.error(f"--target must be in (0, 1], got {args.target}")
    comparisons = [compare(a, b) for a, b in zip(args.dirs[::2], args.dirs[1::2], strict=True)]
    for c in comparisons:
        c["meets_target"] = bool(c["agree_caught_share"] >= args.target)
        print(f"{c['controller']}: A {c['a']['caught']}/{c['a']['n']} = {100 * c['a']['rate']:.1f}% "
              f"({100 * c['a']['ci_low']:.1f}-{100 * c['a']['ci_high']:.1f}), B {c['b']['caught']}/{c['b']['n']} = "
              f"{100 * c['b']['rate']:.1f}% ({100 * c['b']['ci_low']:.1f}-{100 * c['b']['ci_high']:.1f}); "
              f"inside each other's CI: {c['a_inside_b_ci'] and c['b_inside_a_ci']}; pairs agree on caught "
              f"{c['agree_caught']}/{c['pairs']} = {100 * c['agree_caught_share']:.1f}% (outcome kind "
              f"{100 * c['agree_outcome_share']:.1f}%), flips A-only {c['a_only']} / B-only {c['b_only']}, "
              f"McNemar p {c['mcnemar_p']:.3f}")  # fmt: skip
    out = {"benchmark": "paired_agreement",
           "command": " ".join(["python benchmarks/paired_agreement.py", *(argv if argv is not None else sys.argv[1:])]),
           "target_agree_share": args.target, "comparisons": comparisons}  # fmt: skip
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1, default=float) + "\n")
    print(f"wrote {args.out}")
    return out


if __name__ == "__main__":
    main()
