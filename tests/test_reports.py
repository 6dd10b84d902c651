"""``python -m reports``: tables match the records, figures are produced, partial data is handled.

The records are built with the harness's own writer (``harness.records.RunRecords`` with
``TrialRecord`` rows; ``RunRecords.add`` saves the traces with ``save_trace``) in the sweep layout ``controller/thrower/backend/seedN/
<overrides>/`` with ``job_status.json``, because ``python -m harness controller=hold
thrower=mechanical`` did not compose yet when these tests were written (no ``conf/thrower``).
:func:`test_real_harness_run_reports` runs the real CLI.
"""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
import zlib
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pandas as pd
import pytest

from harness.protocols import CONTROL_PERIOD_S, EpisodeTrace
from harness.records import RunRecords, TrialRecord, read_trials
from harness.run import JOB_STATUS
from harness.stats import clopper_pearson

ROOT = Path(__file__).resolve().parent.parent

# --------------------------------------------------------------------------------------------
# Synthetic records (the harness's writer, made-up outcomes)
# --------------------------------------------------------------------------------------------

CATCH_P = {  # controller -> thrower -> P(catch)
    "sqp": {"slow": 0.85, "mechanical": 0.85, "fast": 0.7, "hand_lob": 0.7, "yaw": 0.8},
    "bgs": {"slow": 0.4, "mechanical": 0.85, "fast": 0.8, "hand_lob": 0.1, "yaw": 0.6},
}
SPEED = {"slow": 4.1, "mechanical": 4.5, "fast": 4.7, "hand_lob": 3.5, "yaw": 4.5}
YAWS = (-9.5, -6.0, 0.0, 6.3, 8.0)


def _rng(*key) -> np.random.Generator:
    return np.random.default_rng(zlib.crc32(repr(key).encode()))  # stable across processes


def make_record(controller: str, thrower: str, backend: str, seed: int, trial: int,
                yaw_cmd: float | None = None, **kw) -> TrialRecord:
    """One plausible trial row; the throw depends only on (seed, thrower, trial, yaw_cmd)."""
    throw = _rng("throw", seed, thrower, trial, yaw_cmd)
    if yaw_cmd is None:
        yaw = float(throw.uniform(-6.0, 0.0) if throw.uniform() < 0.6 else throw.uniform(0.0, 6.3))
    else:
        yaw = float(yaw_cmd + 0.3 * throw.normal())
    reachable = trial % 11 != 10  # every 11th throw is unreachable
    side = "left" if yaw > 0 else "right"
    out = _rng("outcome", controller, thrower, backend, seed, trial, yaw_cmd)
    p = CATCH_P.get(controller, {}).get(thrower, 0.5) - (0.15 if backend == "hardware" else 0.0)
    caught = bool(reachable and out.uniform() < p)
    if controller == "bgs":
        catch_side = "right" if caught else ""
    else:
        catch_side = side if caught else ""
    outcome = "caught" if caught else ("missed" if reachable else "unreachable")
    solver = controller == "sqp"
    solve_med = float(np.exp(out.normal(math.log(40.0), 0.4))) if solver else math.nan
    act_med = float(2.1 + 0.2 * out.normal()) if solver else float(7.2 + 0.2 * out.normal())
    ticks = 110
    base = dict(
        trial=trial, seed=seed, controller=controller, thrower=thrower, backend=backend,
        outcome=outcome, caught=caught, throw_side=side, catch_side=catch_side,
        closest_distance_m=0.01 if caught else 0.2, catch_time_s=0.9 if caught else math.nan,
        reachable=reachable, release_x=3.9, release_y=0.0, release_z=1.2,
        release_vx=-SPEED[thrower], release_vy=SPEED[thrower] * math.sin(math.radians(yaw)),
        release_vz=3.0, spin_x=0.0, spin_y=30.0, spin_z=0.0, yaw_deg=yaw, yaw_cmd_deg=math.nan,
        speed_mps=SPEED[thrower] + 0.05 * throw.normal(), intercept_t0=0.6, intercept_t1=0.9,
        intercept_x=0.3, intercept_y=0.1, intercept_z=1.1, orientation_score=0.9,
        stability_speed_mps=0.1, position_violations=0, velocity_violations=0,
        acceleration_violations=0, controller_mode=side if solver else "policy",
        n_solves=30 if solver else 0, solve_ms_median=solve_med,
        solve_ms_max=solve_med * 1.8 if solver else math.nan,
        act_ms_median=act_med, act_ms_max=act_med * (4.0 if out.uniform() < 0.15 else 1.5),
        deadline_misses=int(out.uniform() < 0.15), n_ticks=ticks, status_counts="{}", error="",
        wall_s=1.0, config_hash="h", package_version="0.1.0", git_commit="test",
    )  # fmt: skip
    base.update(kw)
    return TrialRecord(**base)


def make_trace(rec: TrialRecord, ticks: int = 20, robot=None) -> EpisodeTrace:
    """A kinematic trace: a ballistic ball from the release, the arm moving from home."""
    from harness.robot import load_robot

    robot = robot if robot is not None else load_robot()
    t = np.arange(ticks) * CONTROL_PERIOD_S * (80 / max(ticks, 1))  # always ~1 s of flight
    p0 = np.array([rec.release_x, rec.release_y, rec.release_z])
    v0 = np.array([rec.release_vx, rec.release_vy, rec.release_vz])
    ball = p0 + t[:, None] * v0 + 0.5 * np.array([0, 0, -9.81]) * t[:, None] ** 2
    s = np.linspace(0.0, 1.0, ticks)[:, None]
    target = robot.home + np.array([0.3 * np.sign(rec.release_vy), 0.3, 0.1, -0.1, 0.0, 0.0, 0.0])
    q = robot.home + s * (target - robot.home)
    head_pos, head_rot = robot.fk_pose_batch(q)
    in_pocket = np.zeros(ticks, bool)
    if rec.caught:
        in_pocket[-ticks // 4:] = True
    return EpisodeTrace(
        t=t, q_cmd=q, qd_cmd=np.zeros_like(q), q=q, qd=np.zeros_like(q), head_pos=head_pos,
        head_rot=head_rot, ball_pos=ball, ball_vel=np.zeros_like(ball), in_pocket=in_pocket,
        proximity=in_pocket.copy(), fault=np.zeros(ticks, bool),
    )  # fmt: skip


def write_job(job_dir: Path, records: list[TrialRecord], status: str = "complete",
              traces: int = 0, ticks: int = 20, error: str = "") -> Path:
    rr = RunRecords(job_dir, "h")
    for i, rec in enumerate(records):
        rr.add(rec, make_trace(rec, ticks) if i < traces else None)
    info = {"status": status, "finished_trials": len(records)}
    if error:
        info["error"] = error
    (job_dir / JOB_STATUS).write_text(json.dumps(info))
    return job_dir


def make_sweep(root: Path, n: int = 12, traces: int = 3, ticks: int = 20,
               failed: bool = True) -> Path:
    """A sweep: sqp and bgs on slow/mechanical/fast/hand_lob and the yaw sweep (sim), mechanical on
    hardware, bgs hand_lob on another seed (unpaired); one failed and one interrupted job."""
    root.mkdir(parents=True, exist_ok=True)
    for ctrl in ("sqp", "bgs"):
        for thrower in ("slow", "mechanical", "fast", "hand_lob"):
            seed = 1 if (ctrl == "bgs" and thrower == "hand_lob") else 0
            job = root / ctrl / thrower / "sim" / f"seed{seed}"
            recs = [make_record(ctrl, thrower, "sim", seed, i) for i in range(n)]
            if thrower == "mechanical":  # traced trials: trial 0 caught, trial 1 missed
                recs[0] = make_record(ctrl, thrower, "sim", seed, 0, caught=True, outcome="caught",
                                      catch_side="right" if ctrl == "bgs" else recs[0].throw_side)
                recs[1] = make_record(ctrl, thrower, "sim", seed, 1, caught=False, outcome="missed", catch_side="")
            if failed and ctrl == "sqp" and thrower == "fast":
                write_job(job, recs[: n // 2], status="failed", error="RuntimeError: solver crashed\ntrace")
            else:
                write_job(job, recs, traces=traces if thrower == "mechanical" else 0, ticks=ticks)
        for yaw in YAWS:
            job = root / ctrl / "yaw" / "sim" / "seed0" / f"thrower.yaw_deg={yaw}"
            write_job(job, [make_record(ctrl, "yaw", "sim", 0, i, yaw_cmd=yaw) for i in range(n)])
        job = root / ctrl / "mechanical" / "hardware" / "seed0"
        write_job(job, [make_record(ctrl, "mechanical", "hardware", 0, i) for i in range(n)])
    if failed:
        (root / "bgs" / "slow" / "hardware" / "seed0").mkdir(parents=True)
        (root / "bgs" / "slow" / "hardware" / "seed0" / JOB_STATUS).write_text(
            json.dumps({"status": "interrupted", "error": "KeyboardInterrupt: ", "finished_trials": 0}))
    return root


def make_training_logs(root: Path) -> Path:
    from harness.training_log import TrainLogWriter

    sim = TrainLogWriter(root / "bgs_sim" / "train_log.csv")
    rng = np.random.default_rng(0)
    for it in range(60):
        ev = (it % 5 == 0)
        sim.write(iteration=it, episodes=100 * (it + 1), wall_s=3.0 * it,
                  mean_reward=-2.0 + 2.0 * (1 - math.exp(-it / 20)) + 0.1 * rng.normal(),
                  eval_catch_rate=min(1.0, 0.9 * (1 - math.exp(-it / 15))) if ev else None,
                  eval_n=100 if ev else None, phase="sim")  # fmt: skip
    ft = TrainLogWriter(root / "bgs_finetune" / "train_log.jsonl")
    for it in range(40):
        ft.write(iteration=it, episodes=30 * (it + 1), wall_s=60.0 * it,
                 mean_reward=-0.5 + 0.5 * it / 40 + 0.2 * rng.normal(),
                 eval_catch_rate=min(1.0, 0.5 + 0.4 * it / 40 + 0.05 * rng.normal()),
                 eval_n=30, phase="finetune", backend="hardware")  # fmt: skip
    return root


# --------------------------------------------------------------------------------------------
# The report of a full synthetic sweep (built once)
# --------------------------------------------------------------------------------------------


def run_cli(*args) -> tuple[int, str, str]:
    """``python -m reports`` in-process (fast); returns (exit code, stdout, stderr)."""
    import contextlib
    import io

    from reports.__main__ import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in args])
    return rc, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    root = tmp_path_factory.mktemp("reports")
    sweep = make_sweep(root / "sweep", n=12, traces=2, ticks=20)
    train = make_training_logs(root / "train")
    (train / "broken").mkdir()
    (train / "broken" / "train_log.csv").write_text("iteration,episodes\n0,1\n")
    out = root / "out"
    rc, stdout, stderr = run_cli(sweep, train, "--out", out, "--max-gifs", "2")
    return {"root": root, "sweep": sweep, "train": train, "out": out, "rc": rc,
            "stdout": stdout, "stderr": stderr}  # fmt: skip


def raw_trials(sweep: Path) -> pd.DataFrame:
    """Every record under ``sweep``, read straight from Parquet, with the condition derived
    independently of reports.load (thrower, plus the yaw override of the path)."""
    frames = []
    for p in sorted(sweep.rglob("trials.parquet")):
        df = pd.read_parquet(p)
        cond = df["thrower"].astype(str)
        if p.parent.name.startswith("thrower.yaw_deg="):
            cond = cond + f" {float(p.parent.name.split('=')[1]):+.1f}°"
        df["condition"] = cond
        frames.append(df)
    return pd.concat(frames, ignore_index=True)


def test_report_written(report):
    assert report["rc"] == 0, report["stderr"]
    out = report["out"]
    assert (out / "report.md").stat().st_size > 0
    html = (out / "report.html").read_text()
    assert "data:image/png;base64," in html and "data:image/gif;base64," in html
    assert "nan" not in (out / "report.md").read_text().lower().replace("nanoseconds", "")


def test_catch_rate_table_matches_records(report):
    table = pd.read_csv(report["out"] / "tables" / "catch_rate.csv")
    raw = raw_trials(report["sweep"])
    reach = raw.loc[raw["reachable"] & (raw["outcome"] != "unreachable")]
    checked = 0
    for (backend, ctrl, cond), g in reach.groupby(["backend", "controller", "condition"]):
        rows = table.loc[(table["backend"] == backend) & (table["controller"] == ctrl) & (table["condition"] == cond)]
        by = rows.set_index("split")
        assert int(by.loc["all", "n"]) == len(g)
        assert int(by.loc["all", "caught"]) == int(g["caught"].sum())
        lo, hi = clopper_pearson(int(g["caught"].sum()), len(g))
        assert by.loc["all", "ci_low"] == pytest.approx(lo) and by.loc["all", "ci_high"] == pytest.approx(hi)
        for side in ("left", "right"):
            s = g.loc[g["throw_side"] == side]
            assert int(by.loc[f"throw_side={side}", "n"]) == len(s)
            assert int(by.loc[f"throw_side={side}", "caught"]) == int(s["caught"].sum())
            catches = g.loc[g["caught"]]
            assert int(by.loc[f"catch_side={side}", "n"]) == len(catches)
            assert int(by.loc[f"catch_side={side}", "caught"]) == int((catches["catch_side"] == side).sum())
        n_unreach = int(((raw["backend"] == backend) & (raw["controller"] == ctrl) & (raw["condition"] == cond)
                         & ~(raw["reachable"] & (raw["outcome"] != "unreachable"))).sum())  # fmt: skip
        assert int(by.loc["unreachable", "n"]) == n_unreach
        checked += 1
    assert checked == len(table.loc[table["split"] == "all"]) == 2 * 9 + 2  # sim conditions + hardware


def test_partial_sweep_reports_and_lists_failures(report):
    md = (report["out"] / "report.md").read_text()
    assert "sqp/fast/sim/seed0" in md and "failed" in md and "solver crashed" in md
    assert "bgs/slow/hardware/seed0" in md and "interrupted" in md
    inc = pd.read_csv(report["out"] / "tables" / "incomplete.csv")
    assert set(inc["status"]) == {"failed", "interrupted"}
    table = pd.read_csv(report["out"] / "tables" / "catch_rate.csv")
    fast = table.loc[(table["controller"] == "sqp") & (table["condition"] == "fast") & (table["split"] == "all")]
    assert int(fast["n"].iloc[0]) == 6  # the failed job's finished trials are reported
    matrix = pd.read_csv(report["out"] / "tables" / "catch_matrix.csv", keep_default_na=False)
    hw = matrix.set_index(["backend", "controller"])
    assert hw.loc[("hardware", "bgs"), "slow"] == "—"  # never ran: an empty cell, not a crash
    assert "did not complete" in report["stderr"]


def test_paired_comparisons_match_records(report):
    from scipy.stats import binomtest
    from statsmodels.stats.multitest import multipletests

    paired = pd.read_csv(report["out"] / "tables" / "paired.csv")
    raw = raw_trials(report["sweep"])
    raw = raw.loc[raw["reachable"] & (raw["outcome"] != "unreachable")]
    for r in paired.itertuples():
        sub = raw.loc[(raw["backend"] == r.backend) & (raw["condition"] == r.condition)]
        a = sub.loc[sub["controller"] == r.controller_a].set_index(["seed", "trial"])["caught"]
        b = sub.loc[sub["controller"] == r.controller_b].set_index(["seed", "trial"])["caught"]
        j = pd.concat([a, b], axis=1, join="inner", keys=["a", "b"])
        assert r.n_pairs == len(j) > 0
        assert r.a_only == int((j["a"] & ~j["b"]).sum()) and r.b_only == int((~j["a"] & j["b"]).sum())
        k = min(r.a_only, r.b_only)
        p = binomtest(k, r.a_only + r.b_only).pvalue if r.a_only + r.b_only else 1.0
        assert r.p_value == pytest.approx(p)
    assert "hand_lob" not in set(paired["condition"])  # no shared throws: compared unpaired
    assert paired["p_holm"].to_numpy() == pytest.approx(multipletests(paired["p_value"], method="holm")[1])


def test_unpaired_comparisons(report):
    from scipy.stats import fisher_exact

    un = pd.read_csv(report["out"] / "tables" / "unpaired.csv")
    row = un.loc[un["condition"] == "hand_lob"].iloc[0]
    assert row["comparison"] == "controllers, no shared throws" and row["method"] == "fisher"
    p = fisher_exact([[row["caught_a"], row["caught_b"]], [row["n_a"] - row["caught_a"], row["n_b"] - row["caught_b"]]]).pvalue
    assert row["p_value"] == pytest.approx(p)
    backends = un.loc[un["comparison"] == "backends"]
    assert set(backends["condition"]) == {"mechanical"} and len(backends) == 2  # sim vs hardware per controller


def test_latency_table_matches_records(report):
    lat = pd.read_csv(report["out"] / "tables" / "latency.csv").set_index(["backend", "controller"])
    raw = raw_trials(report["sweep"])
    for (backend, ctrl), g in raw.groupby(["backend", "controller"]):
        row = lat.loc[(backend, ctrl)]
        assert row["trials"] == len(g)
        assert row["deadline_misses"] == g["deadline_misses"].sum()
        assert row["act_ms_median"] == pytest.approx(g["act_ms_median"].median())
        assert row["act_ms_max"] == pytest.approx(g["act_ms_max"].max())
        if ctrl == "bgs":
            assert math.isnan(row["solve_ms_median"])  # no solver: no solve times
        else:
            assert row["solve_ms_max_p95"] == pytest.approx(np.percentile(g["solve_ms_max"], 95))


def test_every_figure_and_table_file_is_produced(report):
    from PIL import Image

    out = report["out"]
    for name in ("catch_vs_speed", "catch_vs_yaw", "catch_sides", "latency", "training_curves",
                 "trajectories_sqp", "trajectories_bgs"):  # fmt: skip
        png, svg = out / "figures" / f"{name}.png", out / "figures" / f"{name}.svg"
        assert png.stat().st_size > 5000 and svg.stat().st_size > 5000, name
        with Image.open(png) as im:
            assert min(im.size) > 200
        assert f"figures/{name}.png" in (out / "report.md").read_text()
    gifs = sorted((out / "figures").glob("*.gif"))
    assert len(gifs) == 2  # --max-gifs 2: a catch and a miss of the first controller
    assert any("caught" in g.name for g in gifs) and any("missed" in g.name for g in gifs)
    for csv in (out / "tables").glob("*.csv"):
        tex = csv.with_suffix(".tex").read_text()
        assert "\\begin{tabular}" in tex and "\\bottomrule" in tex and "nan" not in tex
    assert {p.stem for p in (out / "tables").glob("*.csv")} >= {
        "catch_rate", "catch_matrix", "sides", "paired", "unpaired", "latency", "incomplete", "training"}


def test_broken_training_log_is_skipped_with_a_warning(report):
    assert "skipped training log" in report["stderr"] and "missing column(s)" in report["stderr"]
    training = pd.read_csv(report["out"] / "tables" / "training.csv")
    assert set(training["phase"]) == {"sim", "finetune"}
    sim = training.loc[training["phase"] == "sim"].iloc[0]
    assert sim["last_iteration"] == 59 and sim["episodes"] == 6000


# --------------------------------------------------------------------------------------------
# Refusals and edge cases
# --------------------------------------------------------------------------------------------


def _set_schema(job: Path, version: int) -> None:
    df = pd.read_parquet(job / "trials.parquet")
    df["schema_version"] = version
    df.to_parquet(job / "trials.parquet", index=False)


def test_other_schema_versions_are_refused(tmp_path):
    good = write_job(tmp_path / "sweep" / "sqp" / "mechanical" / "sim" / "seed0",
                     [make_record("sqp", "mechanical", "sim", 0, i) for i in range(4)])  # fmt: skip
    for ctrl, version in (("bgs", 0), ("hybrid", 99)):  # older and newer than SCHEMA_VERSION
        job = write_job(tmp_path / "sweep" / ctrl / "mechanical" / "sim" / "seed0",
                        [make_record(ctrl, "mechanical", "sim", 0, i) for i in range(4)])  # fmt: skip
        _set_schema(job, version)
    rc, _, err = run_cli(tmp_path / "sweep", "--format", "md", "--no-gifs")
    assert rc == 0, err
    for ctrl, version in (("bgs", 0), ("hybrid", 99)):
        assert f"refused {ctrl}/mechanical/sim/seed0" in err and f"schema_version [{version}]" in err
    md = (tmp_path / "sweep" / "report" / "report.md").read_text()
    assert "refused bgs/mechanical/sim/seed0" in md and "upgrade the package or re-run" in md
    assert not (tmp_path / "sweep" / "report" / "report.html").exists()  # --format md
    table = pd.read_csv(tmp_path / "sweep" / "report" / "tables" / "catch_rate.csv")
    assert set(table["controller"]) == {"sqp"}
    assert read_trials(good)["schema_version"].eq(1).all()
    # only refused records: nothing to report
    rc, _, err = run_cli(tmp_path / "sweep" / "bgs", "--out", tmp_path / "r2")
    assert rc == 2 and "schema_version [0]" in err and err.startswith("error:")
    assert not (tmp_path / "r2").exists()


def test_empty_directory_is_a_clear_error(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    proc = subprocess.run([sys.executable, "-m", "reports", str(empty)], capture_output=True, text=True,
                          cwd=ROOT, timeout=60)  # fmt: skip
    assert proc.returncode == 2
    assert "nothing to report" in proc.stderr and str(empty) in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (empty / "report").exists()
    rc, _, err = run_cli(tmp_path / "missing")
    assert rc == 2 and "no such directory" in err


def test_single_run_dir_and_missing_figures(tmp_path):
    run = write_job(tmp_path / "run", [make_record("hold", "mechanical", "sim", 0, i) for i in range(5)],
                    traces=5)  # fmt: skip
    rc, out, err = run_cli(run, "--no-gifs", "--traj", "hold:3", "--traj", "nope:1")
    assert rc == 0, err
    assert "trial 3" in (run / "report" / "report.md").read_text()
    assert "--traj 'nope:1': no trial 1" in err
    assert not list((run / "report" / "figures").glob("*.gif"))  # --no-gifs
    md = (run / "report" / "report.md").read_text()
    assert "no yaw-sweep records" in md  # figure not drawn, said why
    assert (run / "report" / "figures" / "catch_vs_speed.png").stat().st_size > 0
    assert not (run / "report" / "figures" / "catch_vs_yaw.png").exists()
    table = pd.read_csv(run / "report" / "tables" / "catch_rate.csv")
    assert set(table["controller"]) == {"hold"} and set(table["condition"]) == {"mechanical"}


def test_yaw_condition_from_override_or_median(tmp_path):
    from reports.load import label_job, parse_overrides  # parse_overrides lives in harness.sweep

    assert parse_overrides(Path("a/sqp/yaw/sim/seed0/thrower.yaw_deg=-9.5,ball=tennis")) == {
        "thrower.yaw_deg": "-9.5", "ball": "tennis"}
    recs = [make_record("sqp", "yaw", "sim", 0, i, yaw_cmd=8.0) for i in range(9)]
    df = pd.DataFrame([r.to_row() for r in recs])
    by_path = label_job(df, Path("sqp/yaw/sim/seed0/thrower.yaw_deg=8.0"))
    assert set(by_path["condition"]) == {"yaw +8.0°"} and set(by_path["yaw_source"]) == {"override"}
    by_median = label_job(df, Path("sqp/yaw/sim/seed0"))
    expected = round(float(np.median([r.yaw_deg for r in recs])), 1)
    assert by_median["yaw_cmd_deg"].iloc[0] == pytest.approx(expected)
    assert by_median["yaw_source"].iloc[0] == "median realised"
    ctrl = label_job(df, Path("sqp/yaw/sim/seed0/controller.horizon=5,thrower.yaw_deg=8.0"))
    assert set(ctrl["controller"]) == {"sqp [controller.horizon=5]"} and set(ctrl["condition"]) == {"yaw +8.0°"}


def test_training_log_reader_and_errors(tmp_path):
    from harness.training_log import TrainingLogError, read_training_log

    ok = tmp_path / "train_log.csv"
    ok.write_text("iteration,episodes,wall_s,mean_reward,eval_catch_rate\n0,100,1.0,-1.5,\n1,200,2.0,-1.0,0.4\n")
    log = read_training_log(ok)
    assert log.frame["eval_catch_rate"].isna().tolist() == [True, False]
    assert set(log.frame["phase"]) == {"sim"} and set(log.frame["backend"]) == {"sim"}
    js = tmp_path / "j" / "train_log.jsonl"
    js.parent.mkdir()
    js.write_text('{"iteration": 0, "episodes": 30, "wall_s": 5, "mean_reward": -1, "eval_catch_rate": null, '
                  '"phase": "finetune"}\n\n{"iteration": 1, "episodes": 60, "wall_s": 9, "mean_reward": -0.5, '
                  '"eval_catch_rate": 0.5, "eval_n": 30, "phase": "finetune"}\n')  # fmt: skip
    log = read_training_log(js)
    assert log.phases == ["finetune"] and log.frame["backend"].iloc[0] == "hardware"
    assert log.frame["eval_n"].iloc[1] == 30

    def bad(text: str, suffix: str = ".csv") -> str:
        p = tmp_path / f"bad{suffix}"
        p.write_text(text)
        with pytest.raises(TrainingLogError) as exc:
            read_training_log(p)
        return str(exc.value)

    head = "iteration,episodes,wall_s,mean_reward,eval_catch_rate"
    assert "missing column(s) ['wall_s'" in bad("iteration,episodes,mean_reward,eval_catch_rate\n0,1,0,\n")
    assert "no rows" in bad(head + "\n")
    assert ":2: column 'wall_s': expected a number" in bad(head + "\n0,1,abc,0,\n")
    assert "column 'phase' must be one of" in bad(head + ",phase\n0,1,0,0,,fine-tune\n")
    assert "fraction in [0, 1]" in bad(head + "\n0,1,0,0,85\n")
    assert ":3: iteration 0 does not follow 1" in bad(head + "\n1,1,0,0,\n0,2,0,0,\n")
    assert "column 'episodes' is empty" in bad(head + "\n0,,0,0,\n")
    assert "bad.jsonl:1: not a JSON object" in bad("{oops\n", ".jsonl")


def test_render_trace_gif_20_ticks(tmp_path):
    import imageio.v2 as imageio

    from sim.render import render_trace_gif

    rec = make_record("sqp", "mechanical", "sim", 0, 0)
    path = render_trace_gif(make_trace(rec, ticks=20), tmp_path / "replay.gif", title="sqp caught")
    frames = imageio.mimread(path)
    assert len(frames) == 10 and frames[0].shape[:2] == (240, 320)
    assert np.ptp(np.asarray(frames[5])[20:].astype(int)) > 50  # a drawn scene, not a blank frame
    with pytest.raises(ValueError, match="no ticks"):
        render_trace_gif(dataclasses.replace(make_trace(rec, 20), q=np.zeros((0, 7))), tmp_path / "x.gif")


def test_real_harness_run_reports(tmp_path):
    """A small real run of the harness CLI, then its report."""
    run = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "harness", "controller=hold", "thrower=mechanical", "trials=3",
         "progress=false", "save_trajectories=true", f"hydra.run.dir={run}"],
        capture_output=True, text=True, cwd=ROOT, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 0 and (run / "trials.parquet").exists(), proc.stderr[-2000:]
    rc, _, err = run_cli(run, "--max-gifs", "1")
    assert rc == 0, err
    table = pd.read_csv(run / "report" / "tables" / "catch_rate.csv")
    raw = read_trials(run)
    allrow = table.loc[table["split"] == "all"].iloc[0]
    reach = raw.loc[raw["reachable"] & (raw["outcome"] != "unreachable")]
    assert int(allrow["n"]) == len(reach) and int(allrow["caught"]) == int(reach["caught"].sum())
    assert (run / "report" / "figures" / "latency.png").stat().st_size > 0
