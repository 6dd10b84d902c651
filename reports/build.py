"""Assemble the report from loaded data: tables, figures, trajectories, GIFs, report.md/.html."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from harness.records import SCHEMA_VERSION, atomic_write_text
from reports import figures as F
from reports import tables as T
from reports.document import Doc
from reports.load import ReportData, ordered_conditions
from reports.trajectories import select_trials, trajectory_figures


@dataclass(frozen=True)
class Options:
    formats: tuple[str, ...] = ("md", "html")
    gifs: bool | None = None  # None: render when trajectories exist
    max_gifs: int = 4
    gif_stride: int = 2
    gif_size: tuple[int, int] = (320, 240)
    traj: tuple[str, ...] = ()
    unpaired_method: str = "fisher"
    reference: str = "sqp"
    train_x: str = "iteration"


@dataclass
class Result:
    out_dir: Path
    files: list[Path] = field(default_factory=list)
    figures: list[F.Figure] = field(default_factory=list)
    gifs: list[Path] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)  # figures not drawn, and why
    problems: list[str] = field(default_factory=list)


def _training_summary(data: ReportData) -> pd.DataFrame:
    rows = []
    for log in data.logs:
        for phase in log.phases:
            f = log.frame.loc[log.frame["phase"] == phase]
            ev = f.loc[f["eval_catch_rate"].notna()]
            best = ev.loc[ev["eval_catch_rate"].idxmax()] if len(ev) else None
            rows.append({
                "run": log.run, "phase": phase, "backend": ", ".join(sorted(set(f["backend"]))),
                "iterations": len(f), "last_iteration": int(f["iteration"].iloc[-1]),
                "episodes": int(f["episodes"].iloc[-1]), "wall_s": float(f["wall_s"].iloc[-1]),
                "final_mean_reward": float(f["mean_reward"].dropna().iloc[-1]) if f["mean_reward"].notna().any() else math.nan,
                "last_eval_rate": float(ev["eval_catch_rate"].iloc[-1]) if len(ev) else math.nan,
                "best_eval_rate": float(best["eval_catch_rate"]) if best is not None else math.nan,
                "best_at_iteration": int(best["iteration"]) if best is not None else pd.NA,
            })  # fmt: skip
    return pd.DataFrame(rows)


def _percent_strings(df: pd.DataFrame, columns: list[str]) -> pd.DataFrame:
    out = df.copy()
    for c in columns:
        out[c] = [T.DASH if pd.isna(v) else f"{100.0 * float(v):.1f}%" for v in df[c]]
    return out


def build_report(data: ReportData, out_dir: Path, opts: Options = Options()) -> Result:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    res = Result(out_dir=out_dir, problems=list(data.problems))
    trials = data.trials
    doc = Doc("Agile catching — evaluation report")

    # ---------------------------------------------------------------- provenance
    lines = [f"Sources: {', '.join(f'`{s}`' for s in data.sources)}."]
    if data.has_trials:
        jobs = trials["job"].nunique()
        lines.append(
            f"{len(trials)} trials in {jobs} job(s); controllers: {', '.join(sorted(set(trials['controller'])))}; "
            f"backends: {', '.join(sorted(set(trials['backend'])))}; conditions: {', '.join(ordered_conditions(trials))}."
        )
        prov = sorted(set(zip(trials["package_version"].astype(str), trials["git_commit"].astype(str))))
        lines.append("Records written by " + "; ".join(f"agile-catching {v} at commit `{c}`" for v, c in prov)
                     + f" (schema version {SCHEMA_VERSION}).")  # fmt: skip
    if data.logs:
        lines.append(f"{len(data.logs)} training log(s): {', '.join(f'`{log.run}`' for log in data.logs)}.")
    doc.para(" ".join(lines))

    if data.incomplete or data.problems:
        doc.heading(1, "Incomplete data")
        if data.incomplete:
            doc.para("Jobs that did not complete (the trials they finished are included below):")
            doc.table(T.write_table(out_dir, "incomplete", T.incomplete_table(data.incomplete)))
        if data.problems:
            doc.para("Problems found while reading (these records or logs are not in the report):")
            doc.bullets(data.problems)

    # ---------------------------------------------------------------- tables
    if data.has_trials:
        catch = T.catch_rate_table(trials)
        doc.heading(1, "Catch rate")
        doc.para("Catch rate per controller and condition, Clopper–Pearson 95% intervals, n = reachable "
                 "throws (unreachable throws are excluded from every denominator). A cell a controller "
                 "never ran is —.")  # fmt: skip
        doc.table(T.write_table(out_dir, "catch_matrix", T.catch_matrix(catch), caption="Catch rate (CP 95\u0025 CI, n)"))
        doc.heading(2, "Left/right breakdown")
        doc.para("By throw side (catch rate among reachable throws to that side) and by catch pose (share "
                 "of the controller's catches made in that pose: n = all catches). The full numeric "
                 "table, one row per split, is `tables/catch_rate.csv`.")  # fmt: skip
        sides = T.sides_table(catch)
        doc.table(T.write_table(out_dir, "sides", sides, caption="Left/right breakdown"))
        T.write_table(out_dir, "catch_rate", catch, caption="Catch rate by split")

        paired = T.paired_comparisons(trials)
        doc.heading(1, "Comparisons")
        doc.heading(2, "Paired (same throws): exact McNemar")
        doc.para("Controllers that faced the same throw ledger: trials paired on (seed, trial) within the "
                 "same backend, thrower and condition, reachable for both. a_only / b_only are the "
                 "discordant counts (caught by one controller only); p_holm is Holm-adjusted across the "
                 "conditions of the same controller pair.")  # fmt: skip
        shown = paired.drop(columns=["thrower"]) if "thrower" in paired else paired
        doc.table(T.write_table(out_dir, "paired", shown, caption="Exact McNemar", csv_table=paired))
        unpaired = T.unpaired_comparisons(trials, catch, paired, method=opts.unpaired_method)
        doc.heading(2, "Unpaired (no shared throws)")
        doc.para(f"Two-sided exact test (method column: {opts.unpaired_method}) where two samples share no "
                 "throw: controllers that ran different ledgers of the same condition, or one controller "
                 "on two backends (e.g. sim vs hardware). p_holm: Holm across conditions per pair.")  # fmt: skip
        doc.table(T.write_table(out_dir, "unpaired", unpaired, caption="Unpaired exact tests"))

        # ------------------------------------------------------------ figures
        style = F.Style(trials)
        doc.heading(1, "Robustness to distribution shifts")
        for make, why in (
            (lambda: F.catch_vs_speed(catch, trials, style, out_dir), "no slow / mechanical / fast records"),
            (lambda: F.catch_vs_yaw(catch, style, out_dir), "no yaw-sweep records (no commanded yaw)"),
            (lambda: F.catch_sides(catch, trials, style, out_dir), "no mechanical or hand_lob records"),
        ):
            fig = make()
            if fig is None:
                res.skipped.append(why)
                doc.para(f"_(figure not drawn: {why})_")
            else:
                res.figures.append(fig)
                doc.figure(fig)

        doc.heading(1, "Latency")
        doc.para(f"Per-trial solve time (`solve_ms_median`, `solve_ms_max`) and action time (`act_ms_median`, "
                 f"`act_ms_max`) against the {T.BUDGET_MS:.1f} ms control period (75 Hz). Columns: median of "
                 "the per-trial medians, 95th percentile and maximum of the per-trial maxima (ms); trials "
                 "whose slowest action exceeded the budget; deadline misses (calls that overran a period) "
                 "in total, trials with at least one, and as % of control ticks.")  # fmt: skip
        doc.table(T.write_table(out_dir, "latency", T.latency_table(trials), caption="Latency"))
        fig = F.latency(trials, style, out_dir)
        if fig is not None:
            res.figures.append(fig)
            doc.figure(fig)

    # ---------------------------------------------------------------- training
    if data.logs:
        doc.heading(1, "BGS training")
        summary = _training_summary(data)
        doc.para("Per log and phase: the last row's iteration, episodes and wall time, the last mean reward, "
                 "the last and the best eval catch rate.")  # fmt: skip
        shown = _percent_strings(summary, ["last_eval_rate", "best_eval_rate"])
        doc.table(T.write_table(out_dir, "training", shown, caption="Training logs", csv_table=summary))
        fig = F.training_curves(data.logs, trials, out_dir, x=opts.train_x, reference=opts.reference)
        if fig is not None:
            res.figures.append(fig)
            doc.figure(fig)
        if not (data.has_trials and (trials["controller_name"] == opts.reference).any()):
            doc.para(f"_(no {opts.reference} records: no reference line)_")

    # ---------------------------------------------------------------- trajectories
    if data.has_trials:
        selected, problems = select_trials(trials, list(opts.traj))
        if selected or problems:
            doc.heading(1, "Trajectories")
        if selected and not opts.traj:
            doc.para("The first caught and the first missed trial with a saved trajectory, per controller.")
        figs, traces, more = trajectory_figures(selected, out_dir) if selected else ([], {}, [])
        problems += more
        for fig in figs:
            res.figures.append(fig)
            doc.figure(fig)
        if opts.gifs is not False and traces:
            from reports.render import render_trace_gif

            for sel, trace in list(traces.items())[: max(opts.max_gifs, 0)]:
                path = out_dir / "figures" / f"replay_{sel.slug}.gif"
                try:
                    render_trace_gif(trace, path, width=opts.gif_size[0], height=opts.gif_size[1],
                                     stride=opts.gif_stride,
                                     title=f"{sel.controller} · {sel.condition} · trial {sel.trial}: {sel.outcome}")  # fmt: skip
                except Exception as exc:  # noqa: BLE001 - a renderer problem must not lose the report
                    problems.append(f"GIF of {sel.title} failed: {type(exc).__name__}: {exc}")
                    continue
                res.gifs.append(path)
                doc.gif(path, f"Kinematic replay (PyBullet) of {sel.title}")
        doc.bullets(problems)
        res.problems += problems

    # ---------------------------------------------------------------- notes
    doc.heading(1, "How the numbers are made")
    doc.bullets([
        "Rates, intervals and tests come from `harness.stats` (Clopper–Pearson, exact McNemar with Holm, "
        "Fisher/Barnard exact); nothing is re-run, only records and logs are read.",
        "Unreachable throws (outcome `unreachable`, or `reachable` false) are excluded from every "
        "denominator; dropped, missed, solver_fail and fault count as not caught.",
        "Condition = thrower, plus the commanded yaw for yaw sweeps: the job path's override "
        "`thrower.yaw_deg=...`, else (thrower `yaw`) the median realised `yaw_deg` of the job rounded to "
        "0.1°; other overrides in the job path are appended in brackets, `controller.*` overrides go to "
        "the controller's label instead. Seeds of one controller × condition are pooled.",
        "Left/right follow the robot's own frame: left = +y (harness.protocols).",
    ])  # fmt: skip
    if res.skipped:
        doc.para("Figures not drawn: " + "; ".join(res.skipped) + ".")

    if "md" in opts.formats:
        path = out_dir / "report.md"
        atomic_write_text(path, doc.to_markdown(out_dir))
        res.files.append(path)
    if "html" in opts.formats:
        path = out_dir / "report.html"
        atomic_write_text(path, doc.to_html(out_dir))
        res.files.append(path)
    return res
