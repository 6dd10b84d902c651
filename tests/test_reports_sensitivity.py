"""The report's "Sensitivity" section: catch rate vs every numeric override a sweep varies.

Tiny synthetic sweeps written with the harness's own record writer (``tests.test_reports``),
outcomes set by hand so every count and interval is known.
"""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from harness.stats import clopper_pearson
from reports import tables
from reports.build import Options, build_report
from reports.load import load_dirs
from tests.test_reports import make_record, run_cli, write_job

DEAD = "backend.actuator.dead_time_s"
CAUGHT = {  # (controller, dead time) -> caught of 10 throws
    ("sqp", "0"): 9, ("sqp", "0.04"): 7, ("sqp", "0.08"): 2,
    ("bgs", "0"): 6, ("bgs", "0.04"): 4, ("bgs", "0.08"): 0,
}  # fmt: skip
N = 10


def _job(root: Path, ctrl: str, overrides: dict[str, str], caught: int, n: int = N) -> Path:
    segments = [f"{k}={v}" for k, v in sorted(overrides.items())]
    job = root.joinpath(ctrl, "mechanical", "sim", "seed0", *segments, "run")
    recs = [make_record(ctrl, "mechanical", "sim", 0, i, caught=i < caught, reachable=True,
                        outcome="caught" if i < caught else "bounce_out", catch_side="left" if i < caught else "")
            for i in range(n)]  # fmt: skip
    return write_job(job, recs)


def _sweep(root: Path) -> Path:
    for (ctrl, dead), k in CAUGHT.items():
        fixed = {"loop.latency_mode": "modelled", **({"controller.latency_mode": "paper"} if ctrl == "sqp" else {})}
        _job(root, ctrl, {**fixed, DEAD: dead}, k)
    for stiffness in ("1000", "2000"):  # two values only: not a curve
        _job(root, "sqp", {"backend.net.stiffness_n_per_m": stiffness}, 5)
    for ball in ("lacrosse", "tennis", "foam"):  # three values, not numbers: not a curve
        _job(root, "bgs", {"ball": ball}, 5)
    return root


def test_sensitivity_section_counts_and_intervals(tmp_path):
    sweep = _sweep(tmp_path / "sweep")
    notes = {DEAD: {"label": "what the value means", "values": {"0.04": "default"}}}
    (sweep / "_axis_notes.json").write_text(json.dumps(notes))
    out = tmp_path / "out"
    rc, _, err = run_cli(sweep, "--out", out, "--no-gifs")
    assert rc == 0, err
    table = pd.read_csv(out / "tables" / "sensitivity.csv")
    assert set(table["key"]) == {DEAD}  # the 2-value and the non-numeric keys make no curve
    assert len(table) == len(CAUGHT)
    for (ctrl, dead), k in CAUGHT.items():
        row = table.loc[(table["controller"] == ctrl) & (table["value"] == float(dead))].iloc[0]
        assert (row["n"], row["caught"]) == (N, k)
        lo, hi = clopper_pearson(k, N)
        assert row["ci_low"] == pytest.approx(lo) and row["ci_high"] == pytest.approx(hi)
        expected_fixed = "controller.latency_mode=paper,loop.latency_mode=modelled" if ctrl == "sqp" else "loop.latency_mode=modelled"
        assert row["fixed"] == expected_fixed
    md = (out / "report.md").read_text()
    assert "# Sensitivity" in md and "what the value means" in md
    assert (out / "figures" / "sensitivity.png").stat().st_size > 0


def test_series_split_by_other_overrides_and_pooled_by_value():
    rows, overrides = [], {}
    for mode, ks in (("paper", (8, 5, 1)), ("modelled", (9, 9, 8))):
        for dead, k in zip(("0", "0.04", "0.08"), ks, strict=True):
            job = f"sqp/{mode}/{dead}"
            overrides[job] = {"controller.latency_mode": mode, DEAD: dead}
            for i in range(N):
                rows.append({"job": job, "backend": "sim", "thrower": "mechanical", "controller_name": "sqp",
                             "caught": i < k, "outcome": "caught" if i < k else "missed", "reachable": True})
    # a second seed of one point is pooled into it; an unreachable throw leaves the denominator
    overrides["sqp/paper/0.08/seed1"] = {"controller.latency_mode": "paper", DEAD: "0.080"}
    rows += [{"job": "sqp/paper/0.08/seed1", "backend": "sim", "thrower": "mechanical", "controller_name": "sqp",
              "caught": c, "outcome": o, "reachable": r}
             for c, o, r in ((True, "caught", True), (False, "unreachable", False))]  # fmt: skip
    table = tables.sensitivity_table(pd.DataFrame(rows), overrides)
    assert set(table["fixed"]) == {"controller.latency_mode=paper", "controller.latency_mode=modelled"}
    paper = table.loc[table["fixed"] == "controller.latency_mode=paper"].set_index("value")
    assert paper.loc[0.08, "n"] == N + 1 and paper.loc[0.08, "caught"] == 2
    assert list(paper["caught"]) == [8, 5, 2]


def _md_report(sweep: Path, out: Path) -> tuple[str, list[str]]:
    res = build_report(load_dirs([sweep]), out, Options(formats=("md",), gifs=False))
    return (out / "report.md").read_text(), res.problems


def test_no_swept_key_no_section_and_bad_notes_are_a_problem(tmp_path):
    sweep = tmp_path / "sweep"
    _job(sweep, "sqp", {"backend.net.stiffness_n_per_m": "1000"}, 5)
    _job(sweep, "sqp", {"backend.net.stiffness_n_per_m": "2000"}, 5)
    md, problems = _md_report(sweep, tmp_path / "out")
    assert "Sensitivity" not in md and not problems
    _job(sweep, "sqp", {"backend.net.stiffness_n_per_m": "4000"}, 5)
    (sweep / "_axis_notes.json").write_text("{not json")
    md, problems = _md_report(sweep, tmp_path / "out2")
    assert "# Sensitivity" in md
    assert any("unreadable axis notes" in p for p in problems)
