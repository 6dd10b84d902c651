"""Where does each probed world put SQP against the real cell's figures? (issue 9's calibration)

    python benchmarks/calibration_map.py SWEEP_DIR [SWEEP_DIR ...] [--backend sim_shifted]
        [--controllers sqp,sqp_tuned] [--out docs/calibration]

Reads each sweep's ``_summary.csv`` (``python -m harness -m ...`` writes it), pairs every
mechanical cell with the hand-lob cell that has the same controller, backend, seed and overrides,
and writes ``calibration_map.json`` (the pairs, their Clopper-Pearson intervals and whether the
point lies in the target box) and ``calibration_map.png``: mechanical rate against hand-lob
rate, one point per probed world, with the paper's real-cell target box: mechanical 80-85 %
(the paper's "~80-85 %"; it gives no n) and hand lobs 61.9-75.3 % (the 95 % interval of 68.9 %
of 196 throws). A lab calibrating its own stand-in runs it on its own sweeps.

docs/calibration/ (issue 9) was made from the sweeps of ``benchmarks/shifted_net_probe.sh`` (both),
``benchmarks/timing_compensation.sh`` (all three) and ``benchmarks/credible_study.sh``:

    python benchmarks/calibration_map.py <probe> <probe>_lead40 multirun/timing_compensation \
        multirun/timing_compensation_dead_time multirun/credible --out docs/calibration
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pandas as pd

from harness.stats import clopper_pearson

MECH, LOB = "mechanical", "hand_lob"
TARGET_MECH = (0.80, 0.85)  # paper: both agents ~80-85 % on mechanical throws (no n given)
LOB_CAUGHT, LOB_N = 135, 196  # paper: SQP 68.9 % of 196 hand lobs


def _world(job: str, thrower: str) -> str:
    """The job's path without its thrower segment and trailing ``run``: the world it probed."""
    parts = [p for p in job.split("/") if p != "run"]
    return "/".join(p for p in parts if p != thrower)


def pairs(sweeps: list[Path], backend: str, controllers: list[str]) -> list[dict]:
    """Mechanical / hand-lob cells of the same world, across ``sweeps``."""
    rows = []
    for sweep in sweeps:
        df = pd.read_csv(Path(sweep) / "_summary.csv")
        df = df[(df.split == "all") & (df.backend == backend) & (df.controller.isin(controllers))]
        for r in df.itertuples():
            rows.append({"sweep": str(sweep), "thrower": r.thrower, "world": _world(r.job, r.thrower),
                         "n": int(r.n), "caught": int(r.caught)})
    cells = pd.DataFrame(rows)
    if cells.empty:
        return []
    out = []
    for (sweep, world), g in cells.groupby(["sweep", "world"], sort=True):
        by = {r.thrower: r for r in g.itertuples()}
        if MECH not in by or LOB not in by:
            continue
        m, lob = by[MECH], by[LOB]
        entry = {"sweep": Path(sweep).name, "world": world}
        for key, c in (("mechanical", m), ("hand_lob", lob)):
            lo, hi = clopper_pearson(c.caught, c.n)
            entry[key] = {"caught": c.caught, "n": c.n, "rate": c.caught / c.n, "ci": [lo, hi]}
        lob_lo, lob_hi = clopper_pearson(LOB_CAUGHT, LOB_N)
        entry["in_target"] = bool(TARGET_MECH[0] <= entry["mechanical"]["rate"] <= TARGET_MECH[1]
                                  and lob_lo <= entry["hand_lob"]["rate"] <= lob_hi)
        out.append(entry)
    return out


_SHORT = {"stiffness_n_per_m": "k", "hunt_crossley_n_s_per_m2": "lam", "command_lead_s": "lead",
          "dead_time_s": "dead", "bandwidth_hz": "bw", "image_width_px": "fov_w", "image_height_px": "fov_h"}


def _label(entry: dict) -> str:
    """The overrides that tell this world from the others (short)."""
    parts = entry["world"].split("/")
    keep = [p for p in parts[3:] if "=" in p and "latency_mode" not in p]
    short = [_SHORT.get(k.split(".")[-1], k.split(".")[-1]) + "=" + v for k, v in (p.split("=", 1) for p in keep)]
    name = "" if parts[0] == "sqp" else parts[0] + " "
    return f"{entry['sweep']}: {name}" + (", ".join(short) if short else "as configured")


def plot(entries: list[dict], path: Path, backend: str, controllers: list[str]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    lob_lo, lob_hi = clopper_pearson(LOB_CAUGHT, LOB_N)
    fig, ax = plt.subplots(figsize=(8.5, 6.5))
    ax.add_patch(Rectangle((100 * TARGET_MECH[0], 100 * lob_lo), 100 * (TARGET_MECH[1] - TARGET_MECH[0]),
                           100 * (lob_hi - lob_lo), color="tab:green", alpha=0.25,
                           label="the real cell (paper): mech. ~80-85 %, lobs 68.9 % of 196"))
    sweeps = sorted({e["sweep"] for e in entries})
    colours = {s: plt.cm.tab10(i % 10) for i, s in enumerate(sweeps)}
    for e in entries:
        m, lob = e["mechanical"], e["hand_lob"]
        x, y = 100 * m["rate"], 100 * lob["rate"]
        ax.errorbar(x, y, xerr=[[x - 100 * m["ci"][0]], [100 * m["ci"][1] - x]],
                    yerr=[[y - 100 * lob["ci"][0]], [100 * lob["ci"][1] - y]], fmt="o", ms=5, lw=0.8,
                    capsize=2, color=colours[e["sweep"]], alpha=0.85)
        ax.annotate(_label(e).split(": ", 1)[1], (x, y), fontsize=6, xytext=(3, 3), textcoords="offset points")
    for s in sweeps:
        ax.plot([], [], "o", color=colours[s], label=s)
    ax.plot([0, 100], [0, 100], ":", color="grey", lw=0.8)
    ax.set(xlim=(0, 101), ylim=(0, 101), xlabel="mechanical throws caught (%)", ylabel="hand lobs caught (%)",
           title=f"{', '.join(controllers)} on {backend}: every probed world (95 % Clopper-Pearson bars)")
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("sweeps", nargs="+", type=Path)
    ap.add_argument("--backend", default="sim_shifted")
    ap.add_argument("--controllers", default="sqp,sqp_tuned", help="comma-separated controller names")
    ap.add_argument("--out", type=Path, default=Path("docs/calibration"))
    args = ap.parse_args(argv)
    controllers = args.controllers.split(",")
    entries = pairs(args.sweeps, args.backend, controllers)
    if not entries:
        raise SystemExit(f"no mechanical / hand-lob pair of {controllers} on {args.backend} in {args.sweeps}")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "calibration_map.json").write_text(json.dumps({
        "command": "python benchmarks/calibration_map.py " + " ".join(str(s) for s in args.sweeps),
        "target": {"mechanical": list(TARGET_MECH), "hand_lob": list(clopper_pearson(LOB_CAUGHT, LOB_N))},
        "in_target": sum(e["in_target"] for e in entries), "worlds": len(entries), "pairs": entries,
    }, indent=1))
    plot(entries, args.out / "calibration_map.png", args.backend, controllers)
    for e in entries:
        print(f"{100 * e['mechanical']['rate']:5.1f} {100 * e['hand_lob']['rate']:5.1f}"
              f"  {'IN ' if e['in_target'] else '   '} {_label(e)}")
    print(f"{sum(e['in_target'] for e in entries)} of {len(entries)} worlds in the target box -> {args.out}")


if __name__ == "__main__":
    main()
