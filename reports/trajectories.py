"""Trajectory figures of chosen trials: top-down (x–y) and side (x–z) views of ball and head paths.

World frame (harness.protocols): the rail lies along y at x = 0, the thrower stands at +x, the
robot's left is +y. In both views x runs to the right (the ball comes in from the right); the
top view has the robot's left up.

Selection (:func:`select_trials`): by default, for each controller, the first caught and the
first missed (reachable, not caught) trial that has a saved trace, in report order (condition,
job, trial). ``--traj JOB:TRIAL`` picks trials instead: JOB is a controller name or a substring
of the job path (``sqp/mechanical/sim:3``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from harness.protocols import EpisodeTrace  # noqa: E402
from harness.records import load_trace  # noqa: E402
from reports.figures import Figure, save  # noqa: E402
from reports.load import ordered_conditions, reachable_mask, trace_path  # noqa: E402


@dataclass(frozen=True)
class Selected:
    controller: str
    job: str
    trial: int
    condition: str
    outcome: str
    caught: bool
    catch_side: str
    path: Path

    @property
    def title(self) -> str:
        pose = f", {self.catch_side} pose" if self.caught and self.catch_side else ""
        return f"{self.controller} · {self.condition} · trial {self.trial}: {self.outcome}{pose}"

    @property
    def slug(self) -> str:
        safe = "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in self.controller)
        return f"{safe}_{self.outcome}_t{self.trial:05d}"


def _ordered(trials: pd.DataFrame) -> pd.DataFrame:
    rank = {c: i for i, c in enumerate(ordered_conditions(trials))}
    t = trials.assign(_rank=trials["condition"].map(rank))
    return t.sort_values(["_rank", "job", "trial"], kind="stable").drop(columns="_rank")


def _selected(row) -> Selected:
    return Selected(str(row["controller"]), str(row["job"]), int(row["trial"]), str(row["condition"]),
                    str(row["outcome"]), bool(row["caught"]), str(row["catch_side"] or ""), trace_path(row))  # fmt: skip


def select_trials(trials: pd.DataFrame, specs: list[str] | None = None) -> tuple[list[Selected], list[str]]:
    """Trials to draw (see the module docstring) and problems with ``specs``."""
    if not len(trials):
        return [], []
    t = _ordered(trials)
    exists = np.array([trace_path(r).is_file() for _, r in t.iterrows()], dtype=bool)
    t = t.loc[exists]
    problems: list[str] = []
    if specs:
        out = []
        for spec in specs:
            job, sep, trial = spec.rpartition(":")
            if not sep or not trial.strip().isdigit():
                problems.append(f"--traj {spec!r}: expected JOB:TRIAL (e.g. sqp/mechanical/sim:3)")
                continue
            hit = t.loc[((t["controller"] == job) | t["job"].str.contains(job, regex=False))
                        & (t["trial"] == int(trial))]  # fmt: skip
            if not len(hit):
                problems.append(f"--traj {spec!r}: no trial {trial} with a saved trajectory in a job matching {job!r}")
                continue
            out.append(_selected(hit.iloc[0]))
        return out, problems
    out = []
    for ctrl in sorted(set(t["controller"])):
        g = t.loc[t["controller"] == ctrl]
        g = g.loc[reachable_mask(g)]
        for want in (True, False):
            hit = g.loc[g["caught"].astype(bool) == want]
            if len(hit):
                out.append(_selected(hit.iloc[0]))
    return out, problems


def _closest(trace: EpisodeTrace) -> int:
    d = np.linalg.norm(np.asarray(trace.head_pos) - np.asarray(trace.ball_pos), axis=1)
    return int(np.nanargmin(d)) if np.isfinite(d).any() else -1


def trajectory_figure(items: list[tuple[Selected, EpisodeTrace]], out_dir: Path, name: str) -> Figure:
    """One row per trial: top-down (x–y) and side (x–z) views."""
    fig, axes = plt.subplots(len(items), 2, figsize=(11.0, 3.3 * len(items)), squeeze=False, layout="constrained")
    legend: dict[str, object] = {}
    for row, (sel, tr) in enumerate(items):
        ball, head = np.asarray(tr.ball_pos, dtype=float), np.asarray(tr.head_pos, dtype=float)
        k = _closest(tr)
        pocket = np.asarray(tr.in_pocket, dtype=bool)
        for col, (j, ylabel) in enumerate(((1, "y (m, robot's left +)"), (2, "z (m)"))):
            ax = axes[row, col]
            ax.plot(ball[:, 0], ball[:, j], color="tab:orange", linewidth=1.5, label="ball")
            ax.plot(head[:, 0], head[:, j], color="tab:blue", linewidth=1.5, label="head")
            ax.scatter(ball[:1, 0], ball[:1, j], color="tab:orange", marker="s", s=20, label="release")
            ax.scatter(head[:1, 0], head[:1, j], color="tab:blue", marker="s", s=20, label="head start")
            if pocket.any():
                ax.scatter(ball[pocket, 0], ball[pocket, j], color="tab:green", s=8, zorder=4, label="in pocket")
            if k >= 0:
                ax.scatter([ball[k, 0]], [ball[k, j]], facecolor="none", edgecolor="k", s=60, zorder=5,
                           label="closest approach")  # fmt: skip
                ax.annotate(f"t={float(tr.t[k]):.2f} s", (ball[k, 0], ball[k, j]), xytext=(6, 6),
                            textcoords="offset points", fontsize=7)  # fmt: skip
            if j == 1:
                ax.plot([0, 0], [-0.9, 0.9], color="0.4", linewidth=4, alpha=0.5, label="rail")
                ax.set_title(f"top view — {sel.title}", fontsize=9)
            else:
                ax.axhline(0.0, color="0.5", linewidth=1)
                ax.set_title("side view", fontsize=9)
            ax.set_xlabel("x (m, toward the thrower)")
            ax.set_ylabel(ylabel)
            ax.set_aspect("equal", adjustable="datalim")
            ax.grid(True, alpha=0.3)
            for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
                legend.setdefault(lab.split(",")[0], h)
    fig.legend(list(legend.values()), list(legend.keys()), loc="outside right upper", fontsize=7)
    caption = ("Ball (orange) and head (blue) paths of " + "; ".join(s.title for s, _ in items)
               + ". Top view x–y (rail grey, at x = 0), side view x–z.")  # fmt: skip
    return save(fig, out_dir, name, caption)


def trajectory_figures(selected: list[Selected], out_dir: Path) -> tuple[list[Figure], dict[Selected, EpisodeTrace], list[str]]:
    """One figure per controller; returns figures, the loaded traces, and problems."""
    traces: dict[Selected, EpisodeTrace] = {}
    problems = []
    for sel in selected:
        try:
            traces[sel] = load_trace(sel.path)
        except Exception as exc:  # noqa: BLE001 - a broken trace file is reported, not fatal
            problems.append(f"could not read trajectory {sel.path}: {type(exc).__name__}: {exc}")
    figures = []
    by_ctrl: dict[str, list[Selected]] = {}
    for sel in traces:
        by_ctrl.setdefault(sel.controller, []).append(sel)
    for ctrl, sels in by_ctrl.items():
        safe = "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in ctrl)
        figures.append(trajectory_figure([(s, traces[s]) for s in sels], out_dir, f"trajectories_{safe}"))
    return figures, traces, problems
