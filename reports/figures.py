"""Figures after the paper's (Agg backend; each saved as ``figures/<name>.png`` and ``.svg``).

* ``catch_vs_speed``   Figure 3 left: catch rate on the slow / mechanical (training) / fast
                       throwers per controller, Clopper–Pearson 95% error bars.
* ``catch_vs_yaw``     Figure 3 middle: catch rate vs commanded yaw, the training range
                       −6°…6.3° between dashed lines.
* ``catch_sides``      Figure 3 right: share of catches made in the left / right catch pose on
                       mechanical and hand_lob throws per controller (CP error bars), with the
                       share of throws to each side as a reference tick.
* ``latency``          solve time and action time per trial (medians and maxima) per controller,
                       the 13.3 ms (75 Hz) budget dashed; deadline misses per controller.
* ``training_curves``  Figure 2: BGS mean reward and eval catch rate vs iteration (or episodes),
                       one column per phase (sim, finetune), SQP's catch rate on the same
                       backend and thrower as a horizontal reference (band: its CP interval).
* ``sensitivity``      catch rate vs each swept numeric override (``tables.sensitivity_table``),
                       one panel per key, one line per controller, CP 95% error bars.

A condition a controller never ran is a gap (NaN), never an error. A figure without any data
is not drawn; :func:`make_figures` says why in its ``skipped`` list.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.ticker import PercentFormatter  # noqa: E402

from harness.stats import clopper_pearson  # noqa: E402
from reports.load import reachable_mask  # noqa: E402
from reports.tables import BUDGET_MS  # noqa: E402
from harness.training_log import TrainingLog  # noqa: E402

SPEED_THROWERS = (("slow", "slow"), ("mechanical", "mechanical\n(training)"), ("fast", "fast"))
SIDE_THROWERS = ("mechanical", "hand_lob")
TRAIN_YAW_DEG = (-6.0, 6.3)
DPI = 130


@dataclass(frozen=True)
class Figure:
    name: str
    png: Path
    svg: Path
    caption: str


def save(fig, out_dir: Path, name: str, caption: str) -> Figure:
    fdir = Path(out_dir) / "figures"
    fdir.mkdir(parents=True, exist_ok=True)
    png, svg = fdir / f"{name}.png", fdir / f"{name}.svg"
    fig.savefig(png, dpi=DPI)
    fig.savefig(svg)
    plt.close(fig)
    return Figure(name, png, svg, caption)


# One colour per controller in every figure of every report (not by position in the data).
CONTROLLER_COLOURS = {"sqp": "tab:blue", "bgs": "tab:orange", "hold": "tab:gray", "hybrid": "tab:green",
                      "sqp_tuned": "tab:purple", "bgs_finetuned": "tab:red", "hybrid_tuned": "tab:olive"}
_OTHER_COLOURS = ("tab:brown", "tab:pink", "tab:cyan", "gold", "navy", "teal")


def controller_colour(controller: str) -> str:
    """The controller's colour: fixed for the known names; any other label (a new controller,
    ``sqp [controller.n_stages=3]``) gets one of the remaining colours by a stable hash of it."""
    if controller in CONTROLLER_COLOURS:
        return CONTROLLER_COLOURS[controller]
    return _OTHER_COLOURS[zlib.crc32(controller.encode()) % len(_OTHER_COLOURS)]


class Style:
    """Colours per controller (the same in every figure and report), line style per backend."""

    def __init__(self, trials: pd.DataFrame):
        controllers = sorted(set(trials["controller"])) if len(trials) else []
        self.backends = sorted(set(trials["backend"])) if len(trials) else []
        self.colour = {c: controller_colour(str(c)) for c in controllers}
        styles = ["-", "--", ":", "-."]
        order = sorted(self.backends, key=lambda b: (b != "sim", b))
        self.line = {b: styles[i % len(styles)] for i, b in enumerate(order)}

    def label(self, controller: str, backend: str) -> str:
        return controller if len(self.backends) <= 1 else f"{controller} ({backend})"

    def colour_of(self, controller: str):
        return self.colour.get(controller, "k")

    def face(self, controller: str, backend: str):
        """Filled markers in sim, open markers on other backends."""
        return self.colour_of(controller) if backend == "sim" else "white"


def _series(catch: pd.DataFrame) -> list[tuple[str, str]]:
    rows = catch.drop_duplicates(["backend", "controller"])
    return sorted(zip(rows["backend"], rows["controller"]), key=lambda k: (k[0] != "sim", k[0], k[1]))


def _yerr(rate: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return np.vstack([np.clip(rate - lo, 0, None), np.clip(hi - rate, 0, None)])


def _percent_axis(ax, label: str = "catch rate") -> None:
    ax.set_ylim(-0.02, 1.05)
    ax.yaxis.set_major_formatter(PercentFormatter(1.0))
    ax.set_ylabel(label)
    ax.grid(True, alpha=0.3)


def catch_vs_speed(catch: pd.DataFrame, trials: pd.DataFrame, style: Style, out_dir: Path) -> Figure | None:
    allrows = catch.loc[(catch["split"] == "all") & catch["condition"].isin([t for t, _ in SPEED_THROWERS])]
    if not len(allrows) or not (allrows["n"] > 0).any():
        return None
    fig, ax = plt.subplots(figsize=(9.5, 4.2), layout="constrained")
    series = _series(allrows)
    x = np.arange(len(SPEED_THROWERS), dtype=float)
    width = 0.08 * (len(series) - 1)
    for i, (backend, ctrl) in enumerate(series):
        g = allrows.loc[(allrows["backend"] == backend) & (allrows["controller"] == ctrl)].set_index("condition")
        g = g.reindex([t for t, _ in SPEED_THROWERS])  # missing condition -> NaN -> a gap
        rate = g["rate"].to_numpy(dtype=float)
        lo, hi = g["ci_low"].to_numpy(dtype=float), g["ci_high"].to_numpy(dtype=float)
        dx = (i / max(len(series) - 1, 1) - 0.5) * width if len(series) > 1 else 0.0
        ax.errorbar(x + dx, rate, yerr=_yerr(rate, lo, hi), marker="o", capsize=4,
                    color=style.colour_of(ctrl), markerfacecolor=style.face(ctrl, backend),
                    linestyle=style.line.get(backend, "-"), label=style.label(ctrl, backend))  # fmt: skip
    speeds = []
    for t, name in SPEED_THROWERS:
        s = pd.to_numeric(trials.loc[trials["condition"] == t, "speed_mps"], errors="coerce").dropna()
        speeds.append(f"{name}\n~{s.median():.1f} m/s" if len(s) else f"{name}\n(no runs)")
    ax.set_xticks(x, speeds)
    ax.set_xlim(-0.5, len(SPEED_THROWERS) - 0.5)
    _percent_axis(ax)
    ax.set_title("Catch rate vs thrower speed")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    return save(fig, out_dir, "catch_vs_speed",
                "Catch rate vs thrower speed (slow / mechanical = training / fast) per controller, "
                "Clopper–Pearson 95% intervals (paper Fig. 3 left). Speeds are the median horizontal "
                "release speed of the records.")  # fmt: skip


def catch_vs_yaw(catch: pd.DataFrame, style: Style, out_dir: Path) -> Figure | None:
    allrows = catch.loc[(catch["split"] == "all") & np.isfinite(catch["yaw_cmd_deg"].astype(float))]
    if not len(allrows) or not (allrows["n"] > 0).any():
        return None
    fig, ax = plt.subplots(figsize=(9.5, 4.2), layout="constrained")
    xs = np.array(sorted(set(allrows["yaw_cmd_deg"].astype(float))))
    keys = allrows.drop_duplicates(["backend", "controller", "thrower"])
    multi_thrower = keys["thrower"].nunique() > 1
    for backend, ctrl, thrower in sorted(zip(keys["backend"], keys["controller"], keys["thrower"])):
        g = allrows.loc[(allrows["backend"] == backend) & (allrows["controller"] == ctrl)
                        & (allrows["thrower"] == thrower)]  # fmt: skip
        g = g.groupby("yaw_cmd_deg").first().reindex(xs)  # angles it never ran -> gaps
        rate = g["rate"].to_numpy(dtype=float)
        lo, hi = g["ci_low"].to_numpy(dtype=float), g["ci_high"].to_numpy(dtype=float)
        label = style.label(ctrl, backend) + (f", {thrower}" if multi_thrower else "")
        ax.errorbar(xs, rate, yerr=_yerr(rate, lo, hi), marker="o", capsize=4, color=style.colour_of(ctrl),
                    markerfacecolor=style.face(ctrl, backend), linestyle=style.line.get(backend, "-"),
                    label=label)  # fmt: skip
    for i, v in enumerate(TRAIN_YAW_DEG):
        ax.axvline(v, color="k", linestyle="--", linewidth=1.0, label="training range" if i == 0 else None)
    ax.set_xlabel("commanded yaw (deg, + = robot's left)")
    _percent_axis(ax)
    ax.set_title("Catch rate vs thrower yaw")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    return save(fig, out_dir, "catch_vs_yaw",
                "Catch rate vs commanded thrower yaw per controller, Clopper–Pearson 95% intervals; the "
                "training distribution's range −6°…6.3° between the dashed lines (paper Fig. 3 middle).")  # fmt: skip


def catch_sides(catch: pd.DataFrame, trials: pd.DataFrame, style: Style, out_dir: Path) -> Figure | None:
    present = [t for t in SIDE_THROWERS if (catch["condition"] == t).any()]
    if not present:
        return None
    fig, axes = plt.subplots(1, len(present), figsize=(4.4 * len(present), 4.4), squeeze=False, sharey=True,
                             layout="constrained")  # fmt: skip
    legend: dict[str, object] = {}
    for ax, thrower in zip(axes[0], present, strict=True):
        sub = catch.loc[catch["condition"] == thrower]
        series = _series(sub)
        width = 0.8 / max(len(series), 1)
        counts = []
        for i, (backend, ctrl) in enumerate(series):
            g = sub.loc[(sub["backend"] == backend) & (sub["controller"] == ctrl)].set_index("split")
            x = np.arange(2) + (i - (len(series) - 1) / 2) * width
            share = np.array([g.loc[f"catch_side={s}", "rate"] for s in ("left", "right")], dtype=float)
            lo = np.array([g.loc[f"catch_side={s}", "ci_low"] for s in ("left", "right")], dtype=float)
            hi = np.array([g.loc[f"catch_side={s}", "ci_high"] for s in ("left", "right")], dtype=float)
            n = int(g.loc["catch_side=left", "n"])
            ax.bar(x, np.nan_to_num(share), width * 0.9, color=style.colour_of(ctrl),
                   hatch=None if backend == "sim" else "//", edgecolor="white",
                   label=style.label(ctrl, backend))  # fmt: skip
            counts.append(f"{style.label(ctrl, backend)}: {n}")
            ax.errorbar(x, share, yerr=_yerr(share, lo, hi), fmt="none", ecolor="k", capsize=3, linewidth=1)
            if n == 0:
                for xi in x:
                    ax.text(xi, 0.02, "no\ncatches", ha="center", va="bottom", fontsize=7)
            # the throws' own side distribution (reachable throws), for comparison
            tr = trials.loc[(trials["condition"] == thrower) & (trials["backend"] == backend)
                            & (trials["controller"] == ctrl)]  # fmt: skip
            tr = tr.loc[reachable_mask(tr)]
            if len(tr):
                thrown = np.array([(tr["throw_side"] == s).mean() for s in ("left", "right")])
                ax.scatter(x, thrown, marker="D", s=22, facecolor="white", edgecolor="k", zorder=5,
                           label="share of reachable throws to that side")  # fmt: skip
        ax.set_xticks([0, 1], ["left pose\n(robot's +y)", "right pose\n(robot's −y)"])
        _percent_axis(ax, "share of catches")
        ax.set_title(f"{thrower} throws")
        ax.text(0.02, 0.98, "catches\n" + "\n".join(counts), transform=ax.transAxes, va="top", fontsize=7,
                bbox={"facecolor": "white", "alpha": 0.8, "edgecolor": "0.8"})  # fmt: skip
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            legend.setdefault(lab, h)
    fig.legend(list(legend.values()), list(legend.keys()), loc="outside lower center", ncols=2, fontsize=8)
    return save(fig, out_dir, "catch_sides",
                "Left/right distribution of catches (share of a controller's catches made in each catch "
                "pose, Clopper–Pearson 95% intervals) on mechanical and hand_lob throws; black ticks: the "
                "share of reachable throws to that side (paper Fig. 3 right).")  # fmt: skip


def latency(trials: pd.DataFrame, style: Style, out_dir: Path) -> Figure | None:
    if not len(trials):
        return None
    keys = sorted(set(zip(trials["backend"], trials["controller"])), key=lambda k: (k[0] != "sim", k[0], k[1]))
    fig, axes = plt.subplots(1, 3, figsize=(13.0, 4.2), gridspec_kw={"width_ratios": [1, 1, 0.8]},
                             layout="constrained")  # fmt: skip
    labels = [style.label(c, b) for b, c in keys]
    for ax, what, title in ((axes[0], "solve", "solve time per trial"), (axes[1], "act", "action time per trial")):
        any_data = False
        for i, (backend, ctrl) in enumerate(keys):
            g = trials.loc[(trials["backend"] == backend) & (trials["controller"] == ctrl)]
            for j, (stat, alpha) in enumerate((("median", 0.85), ("max", 0.35))):
                x = pd.to_numeric(g[f"{what}_ms_{stat}"], errors="coerce").to_numpy(dtype=float)
                x = x[np.isfinite(x) & (x > 0)]
                pos = i + (j - 0.5) * 0.36
                if not x.size:
                    if j == 0:  # no timings (e.g. no solver): say so once per controller
                        ax.text(i, 0.02, "n/a", ha="center", va="bottom", fontsize=7,
                                transform=ax.get_xaxis_transform())  # fmt: skip
                    continue
                any_data = True
                bp = ax.boxplot(x, positions=[pos], widths=0.3, patch_artist=True, showfliers=True,
                                flierprops={"markersize": 2}, medianprops={"color": "k"})  # fmt: skip
                for patch in bp["boxes"]:
                    patch.set_facecolor(style.colour_of(ctrl))
                    patch.set_alpha(alpha)
        ax.axhline(BUDGET_MS, color="r", linestyle="--", linewidth=1.2, label=f"{BUDGET_MS:.1f} ms budget (75 Hz)")
        ax.set_yscale("log")
        ax.set_xticks(range(len(keys)), labels, rotation=20, ha="right")
        ax.set_xlim(-0.6, len(keys) - 0.4)
        ax.set_ylabel("ms (log)")
        ax.set_title(f"{title}\n(solid: per-trial median, pale: per-trial max)", fontsize=9)
        ax.grid(True, axis="y", alpha=0.3, which="both")
        if not any_data:
            ax.text(0.5, 0.5, "no timings recorded", transform=ax.transAxes, ha="center")
        ax.legend(fontsize=7, loc="upper left")
    ax = axes[2]
    pct, totals = [], []
    for backend, ctrl in keys:
        g = trials.loc[(trials["backend"] == backend) & (trials["controller"] == ctrl)]
        m = pd.to_numeric(g["deadline_misses"], errors="coerce").fillna(0).sum()
        t = pd.to_numeric(g["n_ticks"], errors="coerce").fillna(0).sum()
        pct.append(100.0 * m / t if t else math.nan)
        totals.append(int(m))
    bars = ax.bar(range(len(keys)), np.nan_to_num(pct), color=[style.colour_of(c) for _, c in keys])
    for b, total, p in zip(bars, totals, pct, strict=True):
        ax.text(b.get_x() + b.get_width() / 2, b.get_height(), f"{total}" if math.isfinite(p) else "—",
                ha="center", va="bottom", fontsize=8)  # fmt: skip
    ax.set_xticks(range(len(keys)), labels, rotation=20, ha="right")
    ax.set_ylabel("% of control ticks")
    ax.set_title("deadline misses (count on the bar)", fontsize=9)
    ax.grid(True, axis="y", alpha=0.3)
    return save(fig, out_dir, "latency",
                "Controller latency per trial: solve time (asynchronous planner) and action time "
                "(the synchronous 75 Hz call), per-trial medians (solid) and maxima (pale), log scale, "
                "13.3 ms budget dashed; deadline misses as % of control ticks.")  # fmt: skip


def _series_labels(panel: pd.DataFrame) -> dict[tuple, str]:
    """Line label per (controller, backend, thrower, fixed) of one panel: the controller, plus
    whatever else tells two lines of the same controller apart."""
    keys = list(dict.fromkeys(zip(panel["controller"], panel["backend"], panel["thrower"], panel["fixed"])))
    labels = {}
    for key in keys:
        ctrl = key[0]
        same = [k for k in keys if k[0] == ctrl]
        parts = [f"{name}" for i, name in ((1, key[1]), (2, key[2])) if len({k[i] for k in same}) > 1]
        if len({k[3] for k in same}) > 1:
            parts.append(key[3] or "no other overrides")
        labels[key] = ctrl + (f" ({'; '.join(parts)})" if parts else "")
    return labels


@dataclass(frozen=True)
class AxisNote:
    """What the values of one swept key mean, e.g. the restitution each pocket damping gives."""

    label: str  # what the texts are, for the caption
    by_value: dict[float, str]  # value -> text written under its tick


def sensitivity(table: pd.DataFrame, out_dir: Path, notes: dict[str, AxisNote] | None = None) -> Figure | None:
    """Catch rate vs each swept key of ``table`` (:func:`reports.tables.sensitivity_table`);
    ``notes``: key -> :class:`AxisNote`, its texts under the ticks and its label in the caption."""
    if not len(table):
        return None
    notes = notes or {}
    keys = list(dict.fromkeys(table["key"]))
    ncols = min(len(keys), 2)
    nrows = math.ceil(len(keys) / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(5.6 * ncols, 3.7 * nrows), squeeze=False, layout="constrained")
    styles = ["-", "--", ":", "-."]
    for ax, key in zip(axes.flat, keys, strict=False):
        panel = table.loc[table["key"] == key]
        labels = _series_labels(panel)
        seen: dict[str, int] = {}
        span = float(panel["value"].max() - panel["value"].min()) or 1.0
        for i, (skey, label) in enumerate(labels.items()):
            g = panel.loc[(panel["controller"] == skey[0]) & (panel["backend"] == skey[1])
                          & (panel["thrower"] == skey[2]) & (panel["fixed"] == skey[3])].sort_values("value")  # fmt: skip
            rate = g["rate"].to_numpy(dtype=float)
            lo, hi = g["ci_low"].to_numpy(dtype=float), g["ci_high"].to_numpy(dtype=float)
            line = styles[seen.get(skey[0], 0) % len(styles)]
            seen[skey[0]] = seen.get(skey[0], 0) + 1
            dodge = (i - (len(labels) - 1) / 2) * 0.012 * span  # side by side, so the bars stay readable
            ax.errorbar(g["value"].to_numpy(dtype=float) + dodge, rate, yerr=_yerr(rate, lo, hi), marker="o", capsize=3,
                        color=controller_colour(skey[0]), linestyle=line,
                        label=f"{label}, n={int(g['n'].min())}–{int(g['n'].max())}"
                        if g["n"].nunique() > 1 else f"{label}, n={int(g['n'].iloc[0])}")  # fmt: skip
        values = sorted(set(panel["value"].astype(float)))
        key_notes = notes[key].by_value if key in notes else {}
        ticks = [f"{v:g}" + (f"\n{key_notes[v]}" if v in key_notes else "") for v in values]
        ax.set_xticks(values, ticks, fontsize=7 if key_notes else 8)
        ax.set_xlabel(key, fontsize=9)
        _percent_axis(ax)
        ax.legend(fontsize=7, loc="best")
    for ax in list(axes.flat)[len(keys):]:
        ax.set_visible(False)
    noted = [f"{k}: {notes[k].label}" for k in keys if k in notes]
    return save(fig, out_dir, "sensitivity",
                "Catch rate vs each configuration value a sweep varied (override keys that take at least "
                "3 numeric values across the jobs of one controller, backend and thrower, all other "
                "overrides the same), Clopper–Pearson 95% intervals, one line per controller"
                + (f"; under the ticks ({'; '.join(noted)})" if noted else "") + ".")  # fmt: skip


def _reference(trials: pd.DataFrame, ref: str, backend: str, thrower: str) -> list[tuple[str, int, int]]:
    """(label, caught, n) of the reference controller's reachable trials on (backend, thrower)."""
    if not len(trials):
        return []
    sel = (trials["controller_name"] == ref) & (trials["backend"] == backend) & (trials["condition"] == thrower)
    sub = trials.loc[sel]
    sub = sub.loc[reachable_mask(sub)]
    out = []
    for ctrl, g in sub.groupby("controller", sort=True):
        out.append((ctrl, int(g["caught"].astype(bool).sum()), len(g)))
    return out


def training_curves(logs: list[TrainingLog], trials: pd.DataFrame, out_dir: Path, x: str = "iteration",
                    reference: str = "sqp") -> Figure | None:  # fmt: skip
    if not logs:
        return None
    phases = [p for p in ("sim", "finetune") if any(p in log.phases for log in logs)]
    fig, axes = plt.subplots(2, len(phases), figsize=(5.4 * len(phases), 6.2), squeeze=False, sharex="col",
                             layout="constrained")  # fmt: skip
    cmap = plt.get_cmap("Dark2")
    runs = sorted({log.run for log in logs})
    colour = {r: cmap(i % 8) for i, r in enumerate(runs)}
    for col, phase in enumerate(phases):
        ax_r, ax_e = axes[0, col], axes[1, col]
        refs_done = set()
        for log in logs:
            f = log.frame.loc[log.frame["phase"] == phase]
            if not len(f):
                continue
            c = colour[log.run]
            ax_r.plot(f[x], f["mean_reward"], color=c, linewidth=1.2, label=log.run)
            ev = f.loc[f["eval_catch_rate"].notna()]
            if len(ev):
                rate = ev["eval_catch_rate"].to_numpy(dtype=float)
                yerr = None
                if ev["eval_n"].notna().all():
                    n = ev["eval_n"].astype(int).to_numpy()
                    ci = np.array([clopper_pearson(int(round(r * k)), int(k)) for r, k in zip(rate, n, strict=True)])
                    yerr = _yerr(rate, ci[:, 0], ci[:, 1])
                ax_e.errorbar(ev[x], rate, yerr=yerr, color=c, marker="o", markersize=3, capsize=2,
                              linewidth=1.2, label=f"{log.run} (eval)")  # fmt: skip
            for backend, thrower in set(zip(f["backend"], f["thrower"])):
                if (backend, thrower) in refs_done:
                    continue
                refs_done.add((backend, thrower))
                for label, k, n in _reference(trials, reference, backend, thrower):
                    if n == 0:
                        continue
                    lo, hi = clopper_pearson(k, n)
                    line = ax_e.axhline(k / n, color="k", linestyle="--", linewidth=1.2,
                                        label=f"{label} ({backend}, {thrower}): {100 * k / n:.1f}% (n={n})")  # fmt: skip
                    ax_e.axhspan(lo, hi, color=line.get_color(), alpha=0.08)
        ax_r.set_title({"sim": "BGS training in simulation", "finetune": "BGS fine-tuning"}.get(phase, phase))
        ax_r.set_ylabel("mean reward")
        ax_r.grid(True, alpha=0.3)
        ax_r.legend(fontsize=7)
        _percent_axis(ax_e, "eval catch rate")
        ax_e.set_xlabel(x)
        ax_e.legend(fontsize=7, loc="lower right")
    return save(fig, out_dir, "training_curves",
                f"BGS training curves (paper Fig. 2): mean episode reward and evaluation catch rate vs {x}, "
                "per phase; error bars: Clopper–Pearson 95% where the log has eval_n; dashed: the "
                f"{reference} controller's catch rate on the same backend and thrower (band: its 95% CI).")  # fmt: skip
