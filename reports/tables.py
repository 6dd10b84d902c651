"""Report tables: built with :mod:`harness.stats` (never re-implemented here) and written as CSV
(raw numbers, machine-readable), LaTeX (formatted cells, booktabs) and Markdown.

Every formatted cell (percentages, "95% CI", p-values, "—" for empty bins) comes from
:func:`harness.stats.format_markdown`; the LaTeX and HTML writers parse its output back into
cells, so the three renderings always agree. ``pandas.DataFrame.to_latex`` needs jinja2, which
the project does not depend on, hence the small tabular writer :func:`latex_tabular`.

Tables
    catch_rate      long: backend, controller, condition, thrower, yaw_cmd_deg, split, n, caught,
                    rate, ci_low, ci_high (:func:`harness.stats.sweep_table` per cell)
    catch_matrix    controller (× backend) by condition: catch rate, CP 95% CI and n
    sides           per cell: rate by throw side, share of catches by catch pose
    outcomes        per cell: how the reachable trials ended, caught and every failure kind
    paired          exact McNemar on throws shared by two controllers (same backend, thrower,
                    condition, (seed, trial)); Holm across conditions per controller pair
    unpaired        Fisher (or Barnard) exact, where two samples share no throws: two
                    controllers that ran different ledgers, or one controller on two backends
    latency         per controller: solve / act time, deadline misses vs the 13.3 ms budget
    sensitivity     catch rate vs each numeric override a series of jobs sweeps (>= 3 values)
    incomplete      jobs that did not complete
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from harness.protocols import CONTROL_PERIOD_S
from harness.records import atomic_write_text
from harness.stats import (
    OUTCOME_COLUMNS,
    clopper_pearson,
    format_markdown,
    holm,
    mcnemar_table,
    reachable_mask,
    sweep_table,
    unpaired_test,
)
from reports.load import Incomplete, ordered_conditions

BUDGET_MS = 1000.0 * CONTROL_PERIOD_S  # 13.33 ms at 75 Hz
DASH = "—"


# --------------------------------------------------------------------------------------------
# Builders
# --------------------------------------------------------------------------------------------


def _condition_meta(trials: pd.DataFrame) -> pd.DataFrame:
    return trials.drop_duplicates("condition")[["condition", "thrower", "yaw_cmd_deg"]]


def _order(df: pd.DataFrame, conditions: list[str], extra: list[str]) -> pd.DataFrame:
    rank = {c: i for i, c in enumerate(conditions)}
    df = df.copy()
    df["_rank"] = df["condition"].map(rank)
    df = df.sort_values(["_rank", *extra], kind="stable").drop(columns="_rank")
    return df.reset_index(drop=True)


def catch_rate_table(trials: pd.DataFrame) -> pd.DataFrame:
    """:func:`harness.stats.sweep_table` per (backend, controller, condition), in figure order."""
    table = sweep_table(trials, by=["backend", "controller", "condition"])
    table = table.merge(_condition_meta(trials), on="condition", how="left")
    cols = ["backend", "controller", "condition", "thrower", "yaw_cmd_deg",
            "split", "n", "caught", "rate", "ci_low", "ci_high", *OUTCOME_COLUMNS]  # fmt: skip
    table = table[cols]
    split_rank = {s: i for i, s in enumerate(table["split"].drop_duplicates())}
    table["_s"] = table["split"].map(split_rank)
    out = _order(table, ordered_conditions(trials), ["backend", "controller", "_s"])
    return out.drop(columns="_s")


def rate_cell(row: pd.Series | dict) -> str:
    """'85.0% (78.1–90.3%, n=120)' for a summary row; '—' for an empty bin."""
    if int(row["n"]) == 0:
        return DASH
    header, rows = formatted_cells(pd.DataFrame([dict(row)])[["n", "rate", "ci_low", "ci_high"]])
    cells = dict(zip(header, rows[0], strict=True))
    return f"{cells['rate']} ({cells['95% CI']}, n={int(row['n'])})"


def catch_matrix(catch: pd.DataFrame) -> pd.DataFrame:
    """Wide table of the ``split == "all"`` rows: one row per (backend, controller), one column
    per condition; a condition a controller never ran is "—"."""
    allrows = catch.loc[catch["split"] == "all"]
    conditions = list(dict.fromkeys(allrows["condition"]))
    rows = []
    for (backend, controller), g in allrows.groupby(["backend", "controller"], sort=True):
        cells = {r["condition"]: rate_cell(r) for _, r in g.iterrows()}
        rows.append({"backend": backend, "controller": controller,
                     **{c: cells.get(c, DASH) for c in conditions}})  # fmt: skip
    return pd.DataFrame(rows, columns=["backend", "controller", *conditions])


def sides_table(catch: pd.DataFrame) -> pd.DataFrame:
    """Per cell: overall rate, rate by throw side, share of catches by catch pose, unreachable."""
    labels = {
        "all": "all throws",
        "throw_side=left": "thrown left",
        "throw_side=right": "thrown right",
        "catch_side=left": "caught left (share)",
        "catch_side=right": "caught right (share)",
    }
    rows = []
    for (cond, backend, controller), g in catch.groupby(["condition", "backend", "controller"], sort=False):
        by = {r["split"]: r for _, r in g.iterrows()}
        row = {"backend": backend, "controller": controller, "condition": cond}
        for split, name in labels.items():
            row[name] = rate_cell(by[split]) if split in by else DASH
        row["unreachable"] = int(by["unreachable"]["n"]) if "unreachable" in by else 0
        rows.append(row)
    return pd.DataFrame(rows)


def outcome_table(catch: pd.DataFrame) -> pd.DataFrame:
    """Per cell (the ``split == "all"`` rows): n reachable trials, then caught and each failure
    kind of the taxonomy (harness.metrics) as 'count (share of n)'."""
    rows = []
    for _, r in catch.loc[catch["split"] == "all"].iterrows():
        n = int(r["n"])
        row = {"backend": r["backend"], "controller": r["controller"], "condition": r["condition"], "n": n}
        for kind in ("caught", *OUTCOME_COLUMNS):
            k = int(r[kind])
            row[kind] = f"{k} ({100.0 * k / n:.1f}%)" if n else DASH
        rows.append(row)
    return pd.DataFrame(rows, columns=["backend", "controller", "condition", "n", "caught", *OUTCOME_COLUMNS])


def paired_comparisons(trials: pd.DataFrame) -> pd.DataFrame:
    """:func:`harness.stats.mcnemar_table` within (backend, thrower, condition).

    Conditions where the two controllers share no throw (n_pairs = 0) are dropped here (they are
    compared by :func:`unpaired_comparisons`) and ``p_holm`` is recomputed with
    :func:`harness.stats.holm` over the remaining conditions of each controller pair, so an empty
    comparison (p = 1) does not inflate the Holm family.
    """
    table = mcnemar_table(trials, by=("backend", "thrower", "condition"))
    if not len(table):
        return table
    table = table.loc[table["n_pairs"] > 0].copy()
    for _, idx in table.groupby(["controller_a", "controller_b"], sort=False).groups.items():
        table.loc[idx, "p_holm"] = holm(table.loc[idx, "p_value"].to_numpy(dtype=float))
    return _order(table, ordered_conditions(trials), ["backend", "controller_a", "controller_b"])


def unpaired_comparisons(
    trials: pd.DataFrame, catch: pd.DataFrame, paired: pd.DataFrame, method: str = "fisher"
) -> pd.DataFrame:
    """Exact unpaired tests where no throw is shared (:func:`harness.stats.unpaired_test`):

    * two controllers on the same backend and condition whose ledgers share no (seed, trial);
    * one controller on two backends under the same condition (e.g. sim vs hardware).

    ``p_holm``: Holm across conditions for the same pair of samples.
    """
    allrows = catch.loc[catch["split"] == "all"].set_index(["backend", "controller", "condition"])
    shared = set()
    if len(paired):
        for r in paired.itertuples():
            if r.n_pairs > 0:
                shared.add((r.backend, r.condition, r.controller_a, r.controller_b))
    rows = []

    def add(kind: str, cond: str, ka: tuple, kb: tuple, label_a: str, label_b: str) -> None:
        ra, rb = allrows.loc[ka], allrows.loc[kb]
        res = unpaired_test(int(ra["caught"]), int(ra["n"]), int(rb["caught"]), int(rb["n"]), method=method)
        rows.append({
            "comparison": kind, "condition": cond, "a": label_a, "b": label_b,
            "caught_a": res.k1, "n_a": res.n1, "rate_a": res.rate1,
            "caught_b": res.k2, "n_b": res.n2, "rate_b": res.rate2,
            "p_value": res.p_value, "method": res.method,
        })  # fmt: skip

    for cond in ordered_conditions(trials):
        sub = allrows.xs(cond, level="condition", drop_level=False)
        keys = list(sub.index)
        for backend in sorted({k[0] for k in keys}):
            ctrls = sorted(k[1] for k in keys if k[0] == backend)
            for i, ca in enumerate(ctrls):
                for cb in ctrls[i + 1:]:
                    if (backend, cond, ca, cb) in shared:
                        continue
                    add("controllers, no shared throws", cond, (backend, ca, cond), (backend, cb, cond),
                        f"{ca} @ {backend}", f"{cb} @ {backend}")
        for ctrl in sorted({k[1] for k in keys}):
            backends = sorted(k[0] for k in keys if k[1] == ctrl)
            for i, ba in enumerate(backends):
                for bb in backends[i + 1:]:
                    add("backends", cond, (ba, ctrl, cond), (bb, ctrl, cond), f"{ctrl} @ {ba}", f"{ctrl} @ {bb}")
    cols = ["comparison", "condition", "a", "b", "caught_a", "n_a", "rate_a", "caught_b", "n_b",
            "rate_b", "p_value", "p_holm", "method"]  # fmt: skip
    if not rows:
        return pd.DataFrame(columns=cols)
    out = pd.DataFrame(rows)
    out["p_holm"] = math.nan
    for _, idx in out.groupby(["a", "b"], sort=False).groups.items():
        out.loc[idx, "p_holm"] = holm(out.loc[idx, "p_value"].to_numpy(dtype=float))
    return out[cols]


LATENCY_COLUMNS = ("solve_ms_median", "solve_ms_max", "act_ms_median", "act_ms_max")


def latency_table(trials: pd.DataFrame) -> pd.DataFrame:
    """Per (backend, controller): distribution summaries of the per-trial latency statistics
    (ms; NaN trials, e.g. a controller without a solver, are left out) and deadline misses."""
    rows = []
    for (backend, controller), g in trials.groupby(["backend", "controller"], sort=True):
        row = {"backend": backend, "controller": controller, "trials": len(g)}
        for col in LATENCY_COLUMNS:
            x = pd.to_numeric(g[col], errors="coerce").to_numpy(dtype=float)
            x = x[np.isfinite(x)]
            stat = "median" if col.endswith("median") else "max"
            base = col.rsplit("_", 1)[0]  # solve_ms / act_ms
            if stat == "median":
                row[f"{base}_median"] = float(np.median(x)) if x.size else math.nan
            else:
                row[f"{base}_max_p95"] = float(np.percentile(x, 95)) if x.size else math.nan
                row[f"{base}_max"] = float(np.max(x)) if x.size else math.nan
        act_max = pd.to_numeric(g["act_ms_max"], errors="coerce").to_numpy(dtype=float)
        row["trials_act_over_budget"] = int(np.sum(act_max > BUDGET_MS))
        misses = pd.to_numeric(g["deadline_misses"], errors="coerce").fillna(0).to_numpy()
        ticks = pd.to_numeric(g["n_ticks"], errors="coerce").fillna(0).to_numpy()
        row["deadline_misses"] = int(misses.sum())
        row["trials_with_miss"] = int(np.sum(misses > 0))
        row["ticks"] = int(ticks.sum())
        row["missed_ticks_pct"] = 100.0 * misses.sum() / ticks.sum() if ticks.sum() else math.nan
        rows.append(row)
    return pd.DataFrame(rows)


SENSITIVITY_MIN_VALUES = 3  # a series needs this many distinct values of its key
SENSITIVITY_SKIP_KEYS = ("thrower.yaw_deg", "seed")  # yaw has its own figure; seeds are replicates
SENSITIVITY_COLUMNS = ["key", "value", "controller", "backend", "thrower", "fixed",
                       "n", "caught", "rate", "ci_low", "ci_high"]  # fmt: skip


def _numeric(text: str) -> float | None:
    try:
        value = float(text)
    except ValueError:
        return None
    return value if math.isfinite(value) else None


def sensitivity_table(trials: pd.DataFrame, overrides: dict[str, dict[str, str]]) -> pd.DataFrame:
    """Catch rate against every override key that a series of jobs sweeps.

    ``overrides``: job -> its overrides (``_job.json``). A series is the jobs of one backend,
    thrower and controller (the record's own name, ``controller_name``) whose overrides agree
    except for one key with a numeric value; it is kept when that key takes at least
    :data:`SENSITIVITY_MIN_VALUES` distinct values (:data:`SENSITIVITY_SKIP_KEYS` excepted).
    One row per (series, value): ``fixed`` is the series' other overrides (``k=v,...``), then n
    reachable throws, caught, rate and the Clopper–Pearson 95 % interval (jobs of the same
    value pooled). Sorted by key, controller, backend, thrower, fixed, value.
    """
    if not len(trials):
        return pd.DataFrame(columns=SENSITIVITY_COLUMNS)
    jobs = trials.drop_duplicates("job")
    series: dict[tuple, dict[float, list[str]]] = {}
    for job, backend, thrower, ctrl in zip(jobs["job"], jobs["backend"], jobs["thrower"], jobs["controller_name"],
                                           strict=True):  # fmt: skip
        own = overrides.get(job, {})
        for key, text in own.items():
            value = _numeric(str(text))
            if value is None or key in SENSITIVITY_SKIP_KEYS:
                continue
            fixed = ",".join(f"{k}={v}" for k, v in sorted(own.items()) if k != key)
            series.setdefault((key, str(ctrl), str(backend), str(thrower), fixed), {}).setdefault(value, []).append(job)
    rows = []
    for (key, ctrl, backend, thrower, fixed), points in sorted(series.items()):
        if len(points) < SENSITIVITY_MIN_VALUES:
            continue
        for value, members in sorted(points.items()):
            sub = trials.loc[trials["job"].isin(members)]
            sub = sub.loc[reachable_mask(sub)]
            k, n = int(sub["caught"].astype(bool).sum()), len(sub)
            lo, hi = clopper_pearson(k, n)
            rows.append({"key": key, "value": value, "controller": ctrl, "backend": backend, "thrower": thrower,
                         "fixed": fixed, "n": n, "caught": k, "rate": k / n if n else math.nan,
                         "ci_low": lo, "ci_high": hi})  # fmt: skip
    return pd.DataFrame(rows, columns=SENSITIVITY_COLUMNS)


def incomplete_table(incomplete: list[Incomplete]) -> pd.DataFrame:
    rows = []
    for i in incomplete:
        err = i.error.strip().splitlines()[0] if i.error.strip() else ""
        rows.append({"job": i.job, "status": i.status,
                     "finished_trials": pd.NA if i.finished_trials is None else i.finished_trials,
                     "error": err[:200]})  # fmt: skip
    return pd.DataFrame(rows, columns=["job", "status", "finished_trials", "error"])


# --------------------------------------------------------------------------------------------
# Writers
# --------------------------------------------------------------------------------------------


def _split_md_row(line: str) -> list[str]:
    inner = line.strip()[1:-1]  # drop the outer pipes
    cells, cur, i = [], [], 0
    while i < len(inner):
        ch = inner[i]
        if ch == "\\" and i + 1 < len(inner) and inner[i + 1] == "|":
            cur.append("|")
            i += 2
            continue
        if ch == "|":
            cells.append("".join(cur).strip())
            cur = []
        else:
            cur.append(ch)
        i += 1
    cells.append("".join(cur).strip())
    return cells


def formatted_cells(table: pd.DataFrame) -> tuple[list[str], list[list[str]]]:
    """(header, rows) of the formatted cells of :func:`harness.stats.format_markdown`."""
    lines = format_markdown(table).strip().splitlines()
    header = _split_md_row(lines[0])
    rows = [_split_md_row(line) for line in lines[2:]]
    return header, rows


def _display(table: pd.DataFrame) -> pd.DataFrame:
    """Round long floats for display (rates/p/CI columns are formatted by format_markdown)."""
    t = table.copy()
    for c in t.columns:
        if c in ("rate", "rate_a", "rate_b", "ci_low", "ci_high", "p_value", "p_holm"):
            continue
        if pd.api.types.is_float_dtype(t[c]):
            t[c] = t[c].map(lambda v: v if not isinstance(v, float) or math.isnan(v) else round(v, 2))
    return t


_TEX_ESCAPES = {
    "\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_",
    "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}",
}  # fmt: skip


def tex_escape(text: str) -> str:
    out = "".join(_TEX_ESCAPES.get(ch, ch) for ch in text)
    out = out.replace("—", "---").replace("–", "--").replace("°", r"$^\circ$")
    out = out.replace("<", r"$<$").replace(">", r"$>$").replace("×", r"$\times$")
    return out


def latex_tabular(header: list[str], rows: list[list[str]], caption: str | None = None) -> str:
    """A booktabs ``tabular`` (in a ``table`` float when ``caption`` is given)."""
    numeric = [bool(rows) and all(_looks_numeric(r[j]) for r in rows) for j in range(len(header))]
    spec = "".join("r" if num else "l" for num in numeric)
    lines = [f"\\begin{{tabular}}{{{spec}}}", "\\toprule",
             " & ".join(tex_escape(h) for h in header) + r" \\", "\\midrule"]  # fmt: skip
    lines += [" & ".join(tex_escape(c) for c in r) + r" \\" for r in rows]
    lines += ["\\bottomrule", "\\end{tabular}"]
    body = "\n".join(lines)
    if caption:
        body = "\\begin{table}[htb]\n\\centering\n\\small\n" + body + f"\n\\caption{{{tex_escape(caption)}}}\n\\end{{table}}"
    return body + "\n"


def _looks_numeric(cell: str) -> bool:
    s = cell.replace("%", "").replace("<", "").strip()
    if s in ("", DASH):
        return True
    try:
        float(s)
        return True
    except ValueError:
        return False


@dataclass(frozen=True)
class WrittenTable:
    name: str
    markdown: str
    header: list[str]
    rows: list[list[str]]
    csv: Path
    tex: Path


def write_table(out_dir: Path, name: str, table: pd.DataFrame, caption: str | None = None,
                csv_table: pd.DataFrame | None = None) -> WrittenTable:
    """Write ``tables/<name>.csv`` (``csv_table`` or ``table``, raw numbers) and
    ``tables/<name>.tex`` (formatted cells); return the renderings."""
    tdir = Path(out_dir) / "tables"
    tdir.mkdir(parents=True, exist_ok=True)
    raw = table if csv_table is None else csv_table
    atomic_write_text(tdir / f"{name}.csv", raw.to_csv(index=False))
    shown = _display(table)
    if len(shown):
        header, rows = formatted_cells(shown)
        md = format_markdown(shown)
    else:
        header, rows = [str(c) for c in shown.columns], []
        md = "_(no rows)_\n"
    atomic_write_text(tdir / f"{name}.tex", latex_tabular(header, rows, caption))
    return WrittenTable(name, md, header, rows, tdir / f"{name}.csv", tdir / f"{name}.tex")


# --------------------------------------------------------------------------------------------
# Sim vs hardware parity (benchmarks/hw_parity.py, docs/hardware.md)
# --------------------------------------------------------------------------------------------

PARITY_HARDWARE = "hardware"
# the ball was in the pocket at some tick (what the emulator's kinematic pocket counts as a catch:
# sim's bounce-outs and drops are then the compliant mesh's extra failures)
ENTERED_OUTCOMES = ("caught", "bounce_out", "dropped")
PARITY_COLUMNS = ["controller", "condition", "thrower", "sim_backend", "dead_time_ms", "n", "sim_caught",
                  "sim_entered", "hw_caught", "compared_with", "hw_inside_sim_ci", "sim_inside_hw_ci", "p_value",
                  "head_gap_mm_median", "head_gap_n", "sim_dead_time_cost_pts", "hw_dead_time_cost_pts"]


def actuator_dead_time_s(extra: str) -> float:
    """The dead time (s) a record's backend applied between command and servo
    (``extra.timing.actuator.dead_time_s``: sim and the emulated cell record it); nan if absent."""
    import json

    try:
        value = json.loads(extra or "{}").get("timing", {}).get("actuator", {}).get("dead_time_s")
        return float(value) if value is not None else math.nan
    except (ValueError, TypeError, AttributeError):
        return math.nan


def emulated_pocket_model(extra: str) -> str:
    """The emulated head's pocket a hardware record was caught in (``extra.emulated_pocket``:
    "mesh", sim's compliant mesh and the emulator's default since session 6, or "kinematic", which
    holds every ball that reaches the pocket volume); "mesh" when absent (a real cell: its own net)."""
    import json

    try:
        return str(json.loads(extra or "{}").get("emulated_pocket", "mesh"))
    except (ValueError, TypeError, AttributeError):
        return "mesh"


def head_gap_at_entry_m(sim, hw, fk) -> float:
    """|head_sim - head_hw| (m) when the ball first entered sim's pocket (its ground truth), else
    when hardware's proximity sensor first saw it: both heads by ``fk`` of the measured joints,
    linearly interpolated to that time, so both sides are measured alike. nan if it never
    entered. ``sim``, ``hw``: :class:`harness.protocols.EpisodeTrace`."""
    for trace, flags in ((sim, sim.in_pocket), (hw, hw.proximity)):
        hits = np.flatnonzero(np.asarray(flags, dtype=bool))
        if hits.size:
            t_entry = float(trace.t[hits[0]])
            break
    else:
        return math.nan
    heads = []
    for trace in (sim, hw):
        if not trace.t[0] <= t_entry <= trace.t[-1]:
            return math.nan
        q = np.array([np.interp(t_entry, trace.t, trace.q[:, j]) for j in range(trace.q.shape[1])])
        heads.append(fk(q)[0])
    return float(np.linalg.norm(heads[0] - heads[1]))


def _saved_trace_gap(sim_row, hw_row) -> float:
    """:func:`head_gap_at_entry_m` from the two trials' saved trajectories (nan if one is missing)."""
    from harness.records import load_trace
    from harness.robot import load_robot
    from reports.load import has_trace, trace_path

    if not (has_trace(sim_row) and has_trace(hw_row)):
        return math.nan
    return head_gap_at_entry_m(load_trace(trace_path(sim_row)), load_trace(trace_path(hw_row)), load_robot().fk)


def parity_table(trials: pd.DataFrame, head_gap=_saved_trace_gap) -> pd.DataFrame:
    """Sim vs hardware on the same throws: per (controller, condition, sim backend) with
    hardware trials of the same (seed, thrower, trial) and the same actuator dead time, the
    reachable pairs' counts (sim caught, sim entered the pocket, hardware caught), the sim side
    hardware's catch is compared with (``compared_with``: sim caught, or sim entered when the
    hardware records were caught by the emulator's kinematic pocket, :func:`emulated_pocket_model`),
    whether the hardware rate lies inside that side's Clopper-Pearson 95 % interval and the reverse,
    their exact McNemar p, the median of ``head_gap(sim_row, hw_row)`` (m ->
    mm) over the pairs where it is finite, and what the dead time costs each side in catch-rate
    points against the smallest dead time of the same controller, sim backend and thrower (sim:
    its catch rate). Empty without such pairs."""
    from harness.stats import clopper_pearson, paired_table, reachable_mask

    if not len(trials) or PARITY_HARDWARE not in set(trials["backend"]):
        return pd.DataFrame(columns=PARITY_COLUMNS)
    df = trials.copy()
    df["_dead"] = [actuator_dead_time_s(e) for e in df.get("extra", pd.Series([""] * len(df), index=df.index))]
    df["_ok"] = reachable_mask(df)
    key = ["controller", "condition", "seed", "thrower", "trial"]
    hw = df.loc[df["backend"] == PARITY_HARDWARE]
    rows = []
    for sim_backend in sorted(set(df["backend"]) - {PARITY_HARDWARE}):
        pairs = df.loc[df["backend"] == sim_backend].merge(hw, on=key, suffixes=("_s", "_h"))
        pairs = pairs.loc[pairs["_ok_s"] & pairs["_ok_h"] & np.isclose(pairs["_dead_s"], pairs["_dead_h"])]
        for (ctrl, cond, thrower), g in pairs.groupby(["controller", "condition", "thrower"], sort=True):
            sim_caught = g["caught_s"].astype(bool).to_numpy()
            entered = g["outcome_s"].isin(ENTERED_OUTCOMES).to_numpy()
            hw_caught = g["caught_h"].astype(bool).to_numpy()
            kinematic = any(emulated_pocket_model(e) == "kinematic" for e in g.get("extra_h", []))
            compared = entered if kinematic else sim_caught
            n = len(g)
            lo_s, hi_s = clopper_pearson(int(compared.sum()), n)
            lo_h, hi_h = clopper_pearson(int(hw_caught.sum()), n)
            gaps = []
            for _, r in g.iterrows():
                sim_row = {c[:-2]: v for c, v in r.items() if c.endswith("_s")} | {k: r[k] for k in key}
                hw_row = {c[:-2]: v for c, v in r.items() if c.endswith("_h")} | {k: r[k] for k in key}
                gaps.append(head_gap(sim_row, hw_row))
            gaps = np.asarray(gaps, dtype=float)
            finite = gaps[np.isfinite(gaps)]
            rows.append({
                "controller": ctrl, "condition": cond, "thrower": thrower, "sim_backend": sim_backend,
                "dead_time_ms": 1000.0 * float(g["_dead_s"].iloc[0]), "n": n,
                "sim_caught": int(sim_caught.sum()), "sim_entered": int(entered.sum()),
                "hw_caught": int(hw_caught.sum()), "compared_with": "sim_entered" if kinematic else "sim_caught",
                "hw_inside_sim_ci": bool(lo_s <= hw_caught.mean() <= hi_s),
                "sim_inside_hw_ci": bool(lo_h <= compared.mean() <= hi_h),
                "p_value": paired_table(compared, hw_caught).p_value,
                "head_gap_mm_median": 1000.0 * float(np.median(finite)) if finite.size else math.nan,
                "head_gap_n": int(finite.size),
            })
    out = pd.DataFrame(rows, columns=PARITY_COLUMNS[:-2])
    for side, col in (("sim", "sim_caught"), ("hw", "hw_caught")):
        rate = out[col] / out["n"]
        base = out.groupby(["controller", "sim_backend", "thrower"])["dead_time_ms"].transform("min")
        ref = {k: r for k, r in zip(zip(out["controller"], out["sim_backend"], out["thrower"], out["dead_time_ms"]), rate)}
        out[f"{side}_dead_time_cost_pts"] = [
            math.nan if d == b else 100.0 * (ref.get((c, s, t, b), math.nan) - r)
            for c, s, t, d, b, r in zip(out["controller"], out["sim_backend"], out["thrower"], out["dead_time_ms"],
                                        base, rate)]  # fmt: skip
    return out.sort_values(["sim_backend", "controller", "dead_time_ms"], kind="stable").reset_index(drop=True)


def parity_display(table: pd.DataFrame) -> pd.DataFrame:
    """:func:`parity_table` for reading: rates with their CP 95 % intervals, the dead-time cost."""
    from harness.stats import clopper_pearson

    def cell(k: int, n: int) -> str:
        lo, hi = clopper_pearson(int(k), int(n))
        return rate_cell({"n": n, "rate": k / n if n else math.nan, "ci_low": lo, "ci_high": hi})

    rows = []
    for r in table.itertuples():
        inside = {(True, True): "both", (True, False): "hw in sim's", (False, True): "sim in hw's"}
        rows.append({
            "controller": r.controller, "sim backend": r.sim_backend, "dead time ms": f"{r.dead_time_ms:g}",
            "sim caught": cell(r.sim_caught, r.n), "sim entered pocket": cell(r.sim_entered, r.n),
            "hardware caught": cell(r.hw_caught, r.n), "compared with": r.compared_with.replace("_", " "),
            "inside each other's CI": inside.get((r.hw_inside_sim_ci, r.sim_inside_hw_ci), "neither"),
            "p_value": r.p_value,
            "median head gap at entry (mm)": DASH if not math.isfinite(r.head_gap_mm_median)
            else f"{r.head_gap_mm_median:.1f} (n={r.head_gap_n})",
            "dead-time cost sim / hw (pts)": DASH if not math.isfinite(r.sim_dead_time_cost_pts)
            else f"{r.sim_dead_time_cost_pts:+.0f} / {r.hw_dead_time_cost_pts:+.0f}",
        })
    return pd.DataFrame(rows)
