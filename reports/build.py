"""Assemble the report from loaded data: tables, figures, trajectories, GIFs, report.md/.html."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from harness.records import SCHEMA_VERSION, atomic_write_text, read_identity
from harness.sweep import parse_overrides
from reports import figures, tables
from reports.document import Doc
from reports.figures import Figure, Style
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
    figures: list[Figure] = field(default_factory=list)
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
        out[c] = [tables.DASH if pd.isna(v) else f"{100.0 * float(v):.1f}%" for v in df[c]]
    return out


def build_report(data: ReportData, out_dir: Path, opts: Options = Options()) -> Result:
    """Write the report of ``data`` into ``out_dir`` (tables, figures, GIFs, report.md/.html)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    res = Result(out_dir=out_dir, problems=list(data.problems))
    doc = Doc("Agile catching — evaluation report")
    _provenance(doc, data)
    _incomplete(doc, data, out_dir)
    if data.has_trials:
        catch = tables.catch_rate_table(data.trials)
        _catch_rate(doc, catch, out_dir)
        _comparisons(doc, data.trials, catch, out_dir, opts)
        _parity(doc, data.trials, out_dir)
        style = Style(data.trials)
        _robustness(doc, res, data.trials, catch, style, out_dir)
        _latency(doc, res, data.trials, style, out_dir)
        _sensitivity(doc, res, data, out_dir)
    if data.logs:
        _training(doc, res, data, out_dir, opts)
    if data.has_trials:
        _trajectories(doc, res, data.trials, out_dir, opts)
    _notes(doc, res)
    _write(doc, res, out_dir, opts)
    return res


def _provenance(doc: Doc, data: ReportData) -> None:
    trials = data.trials
    lines = [f"Sources: {', '.join(f'`{s}`' for s in data.sources)}."]
    if data.has_trials:
        jobs = trials["job"].nunique()
        lines.append(
            f"{len(trials)} trials in {jobs} job(s); controllers: {', '.join(sorted(set(trials['controller'])))}; "
            f"backends: {', '.join(sorted(set(trials['backend'])))}; conditions: {', '.join(ordered_conditions(trials))}."
        )
        if data.common_overrides:
            lines.append(f"Every job ran with {', '.join(f'`{o}`' for o in data.common_overrides)} "
                         "(left out of the condition labels).")  # fmt: skip
        if data.controller_overrides:
            lines.append("Controllers that ran with one set of overrides throughout, labelled by name: "
                         + "; ".join(f"`{o}`" for o in data.controller_overrides) + ".")  # fmt: skip
        prov = sorted(set(zip(trials["package_version"].astype(str), trials["git_commit"].astype(str))))
        lines.append("Records written by " + "; ".join(f"agile-catching {v} at commit `{c}`" for v, c in prov)
                     + f" (schema version {SCHEMA_VERSION}).")  # fmt: skip
    if data.logs:
        lines.append(f"{len(data.logs)} training log(s): {', '.join(f'`{log.run}`' for log in data.logs)}.")
    doc.para(" ".join(lines))


def _incomplete(doc: Doc, data: ReportData, out_dir: Path) -> None:
    if not (data.incomplete or data.problems):
        return
    doc.heading(1, "Incomplete data")
    if data.incomplete:
        doc.para("Jobs that did not complete (the trials they finished are included below):")
        doc.table(tables.write_table(out_dir, "incomplete", tables.incomplete_table(data.incomplete)))
    if data.problems:
        doc.para("Problems found while reading (these records or logs are not in the report):")
        doc.bullets(data.problems)


def _catch_rate(doc: Doc, catch: pd.DataFrame, out_dir: Path) -> None:
    doc.heading(1, "Catch rate")
    doc.para("Catch rate per controller and condition, Clopper–Pearson 95% intervals, n = reachable "
             "throws (unreachable throws are excluded from every denominator). A cell a controller "
             "never ran is —.")  # fmt: skip
    doc.table(tables.write_table(out_dir, "catch_matrix", tables.catch_matrix(catch), caption="Catch rate (CP 95\u0025 CI, n)"))
    doc.heading(2, "Left/right breakdown")
    doc.para("By throw side (catch rate among reachable throws to that side) and by catch pose (share "
             "of the controller's catches made in that pose: n = all catches). The full numeric "
             "table, one row per split, is `tables/catch_rate.csv`.")  # fmt: skip
    doc.table(tables.write_table(out_dir, "sides", tables.sides_table(catch), caption="Left/right breakdown"))
    doc.heading(2, "Why trials failed")
    doc.para("How each reachable trial ended (harness.metrics): missed (never touched the head), "
             "rim_hit (first touched the frame), bounce_out (entered the pocket, never held), dropped "
             "(held, then lost while cradling), solver_fail, fault; count and share of n.")  # fmt: skip
    doc.table(tables.write_table(out_dir, "outcomes", tables.outcome_table(catch), caption="Outcomes"))
    tables.write_table(out_dir, "catch_rate", catch, caption="Catch rate by split")


def _comparisons(doc: Doc, trials: pd.DataFrame, catch: pd.DataFrame, out_dir: Path, opts: Options) -> None:
    paired = tables.paired_comparisons(trials)
    doc.heading(1, "Comparisons")
    doc.heading(2, "Paired (same throws): exact McNemar")
    doc.para("Controllers that faced the same throw ledger: trials paired on (seed, trial) within the "
             "same backend, thrower and condition, reachable for both. a_only / b_only are the "
             "discordant counts (caught by one controller only); p_holm is Holm-adjusted across the "
             "conditions of the same controller pair.")  # fmt: skip
    shown = paired.drop(columns=["thrower"]) if "thrower" in paired else paired
    doc.table(tables.write_table(out_dir, "paired", shown, caption="Exact McNemar", csv_table=paired))
    unpaired = tables.unpaired_comparisons(trials, catch, paired, method=opts.unpaired_method)
    doc.heading(2, "Unpaired (no shared throws)")
    doc.para(f"Two-sided exact test (method column: {opts.unpaired_method}) where two samples share no "
             "throw: controllers that ran different ledgers of the same condition, or one controller "
             "on two backends (e.g. sim vs hardware). p_holm: Holm across conditions per pair.")  # fmt: skip
    doc.table(tables.write_table(out_dir, "unpaired", unpaired, caption="Unpaired exact tests"))


def _parity(doc: Doc, trials: pd.DataFrame, out_dir: Path) -> None:
    """Sim vs hardware on the same throws (benchmarks/hw_parity.py), when the records hold both."""
    parity = tables.parity_table(trials)
    if not len(parity):
        return
    doc.heading(1, "Sim vs hardware parity")
    doc.para("The same reachable throws (seed, thrower, trial) of one controller on a simulated backend and on "
             "`hardware` (the loopback emulators, or the cell) with the same actuator dead time "
             "(`extra.timing.actuator.dead_time_s`). Hardware's catch is compared with sim's catch (*compared "
             "with*): the emulated head has sim's frame and compliant mesh pocket (`backend.emulator."
             "pocket_model=mesh`, `extra.emulated_pocket`); records of the emulator's kinematic pocket, which "
             "holds every ball that reaches the pocket volume, are compared with sim's *entered the pocket* "
             "(caught, bounce_out or dropped) instead. Inside each other's CI: each rate against the other's "
             "Clopper–Pearson 95% interval; p_value: exact McNemar of the compared pair. Head gap: |head_sim − "
             "head_hw| when the ball first entered sim's pocket (else hardware's), both by FK of the "
             "measured joints from the saved trajectories. Dead-time cost: catch-rate points lost "
             "against the smallest dead time of the same controller (sim: its catch rate).")  # fmt: skip
    doc.table(tables.write_table(out_dir, "parity", tables.parity_display(parity), caption="Sim vs hardware parity",
                                 csv_table=parity))


def _robustness(doc: Doc, res: Result, trials: pd.DataFrame, catch: pd.DataFrame, style: Style, out_dir: Path) -> None:
    doc.heading(1, "Robustness to distribution shifts")
    for make, why in (
        (lambda: figures.catch_vs_speed(catch, trials, style, out_dir), "no slow / mechanical / fast records"),
        (lambda: figures.catch_vs_yaw(catch, style, out_dir), "no yaw-sweep records (no commanded yaw)"),
        (lambda: figures.catch_sides(catch, trials, style, out_dir), "no mechanical or hand_lob records"),
    ):
        fig = make()
        if fig is None:
            res.skipped.append(why)
            doc.para(f"_(figure not drawn: {why})_")
        else:
            res.figures.append(fig)
            doc.figure(fig)


def _latency(doc: Doc, res: Result, trials: pd.DataFrame, style: Style, out_dir: Path) -> None:
    doc.heading(1, "Latency")
    doc.para(f"Per-trial solve time (`solve_ms_median`, `solve_ms_max`) and action time (`act_ms_median`, "
             f"`act_ms_max`) against the {tables.BUDGET_MS:.1f} ms control period (75 Hz). Columns: median of "
             "the per-trial medians, 95th percentile and maximum of the per-trial maxima (ms); trials "
             "whose slowest action exceeded the budget; deadline misses (calls that overran a period) "
             "in total, trials with at least one, and as % of control ticks.")  # fmt: skip
    doc.table(tables.write_table(out_dir, "latency", tables.latency_table(trials), caption="Latency"))
    fig = figures.latency(trials, style, out_dir)
    if fig is not None:
        res.figures.append(fig)
        doc.figure(fig)


AXIS_NOTES = "_axis_notes.json"  # in a source directory: {key: {"label": ..., "values": {value: text}}}


def _job_overrides(trials: pd.DataFrame) -> dict[str, dict[str, str]]:
    """job -> its overrides: the run's ``_job.json``, else the ``key=value`` segments of its path."""
    out = {}
    for job, job_dir in trials.drop_duplicates("job")[["job", "_job_dir"]].itertuples(index=False):
        try:
            ident = read_identity(Path(job_dir))
        except ValueError:  # damaged: reports.load has listed it already
            ident = None
        own = ident.get("overrides") if ident else None
        out[job] = {str(k): str(v) for k, v in own.items()} if isinstance(own, dict) else parse_overrides(job)
    return out


def _axis_notes(sources: list[str], res: Result) -> dict[str, figures.AxisNote]:
    """The :data:`AXIS_NOTES` of the source directories (a broken file is a problem line)."""
    notes: dict[str, figures.AxisNote] = {}
    for src in sources:
        path = Path(src) / AXIS_NOTES
        if not path.is_file():
            continue
        try:
            for key, note in json.loads(path.read_text()).items():
                notes[key] = figures.AxisNote(str(note["label"]),
                                              {float(v): str(t) for v, t in note["values"].items()})  # fmt: skip
        except (OSError, ValueError, TypeError, KeyError, AttributeError) as exc:
            res.problems.append(f"{path}: unreadable axis notes ({type(exc).__name__}: {exc}); ticks left bare")
    return notes


def _sensitivity(doc: Doc, res: Result, data: ReportData, out_dir: Path) -> None:
    table = tables.sensitivity_table(data.trials, _job_overrides(data.trials))
    if not len(table):
        return
    doc.heading(1, "Sensitivity")
    doc.para("Catch rate against every configuration value a sweep varied: an override key that takes "
             f"at least {tables.SENSITIVITY_MIN_VALUES} numeric values across jobs of the same controller, "
             "backend and thrower whose other overrides (`fixed`) agree; n = reachable throws, "
             "Clopper–Pearson 95% intervals.")  # fmt: skip
    fig = figures.sensitivity(table, out_dir, _axis_notes(data.sources, res))
    res.figures.append(fig)
    doc.figure(fig)
    shown = table.copy()
    shown["value"] = [f"{v:g}" for v in table["value"]]
    doc.table(tables.write_table(out_dir, "sensitivity", shown, caption="Sensitivity", csv_table=table))


def _training(doc: Doc, res: Result, data: ReportData, out_dir: Path, opts: Options) -> None:
    doc.heading(1, "BGS training")
    summary = _training_summary(data)
    doc.para("Per log and phase: the last row's iteration, episodes and wall time, the last mean reward, "
             "the last and the best eval catch rate.")  # fmt: skip
    shown = _percent_strings(summary, ["last_eval_rate", "best_eval_rate"])
    doc.table(tables.write_table(out_dir, "training", shown, caption="Training logs", csv_table=summary))
    fig = figures.training_curves(data.logs, data.trials, out_dir, x=opts.train_x, reference=opts.reference)
    if fig is not None:
        res.figures.append(fig)
        doc.figure(fig)
    if not (data.has_trials and (data.trials["controller_name"] == opts.reference).any()):
        doc.para(f"_(no {opts.reference} records: no reference line)_")


def _trace_renderer():
    """The registered trace renderer (the sim plugin's PyBullet replay), or None."""
    from harness import plugins

    found = plugins.discover().entries(plugins.TRACE_RENDERER)
    return found[0].load() if found else None


def _trajectories(doc: Doc, res: Result, trials: pd.DataFrame, out_dir: Path, opts: Options) -> None:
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
        problems += _gifs(doc, res, traces, out_dir, opts)
    doc.bullets(problems)
    res.problems += problems


def _gifs(doc: Doc, res: Result, traces: dict, out_dir: Path, opts: Options) -> list[str]:
    """Kinematic replays of the selected traces; the problems met."""
    render = _trace_renderer()
    if render is None:
        return ["no trace renderer registered (the sim plugin provides one): GIFs skipped"]
    problems = []
    for sel, trace in list(traces.items())[: max(opts.max_gifs, 0)]:
        path = out_dir / "figures" / f"replay_{sel.slug}.gif"
        try:
            render(trace, path, width=opts.gif_size[0], height=opts.gif_size[1], stride=opts.gif_stride,
                   title=f"{sel.controller} · {sel.condition} · trial {sel.trial}: {sel.outcome}")  # fmt: skip
        except Exception as exc:  # noqa: BLE001 - a renderer problem must not lose the report
            problems.append(f"GIF of {sel.title} failed: {type(exc).__name__}: {exc}")
            continue
        res.gifs.append(path)
        doc.gif(path, f"Kinematic replay (PyBullet) of {sel.title}")
    return problems


def _notes(doc: Doc, res: Result) -> None:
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


def _write(doc: Doc, res: Result, out_dir: Path, opts: Options) -> None:
    if "md" in opts.formats:
        path = out_dir / "report.md"
        atomic_write_text(path, doc.to_markdown(out_dir))
        res.files.append(path)
    if "html" in opts.formats:
        path = out_dir / "report.html"
        atomic_write_text(path, doc.to_html(out_dir))
        res.files.append(path)
