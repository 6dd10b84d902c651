"""The report's "Sim vs hardware parity" section (reports.tables.parity_table), from tiny
synthetic records written by the harness's own writer: sim and hardware runs of the same throws
at two dead times, with saved trajectories for the head gap."""

from __future__ import annotations

import dataclasses
import json
import math

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pandas as pd

from harness.protocols import CONTROL_PERIOD_S, EpisodeTrace
from harness.records import RunRecords
from harness.robot import load_robot
from reports.build import Options, build_report
from reports.load import load_dirs
from reports.tables import head_gap_at_entry_m, parity_table
from tests.test_reports import make_record

ROBOT = load_robot()
N = 6


def _trace(t_entry: float, rail_offset_m: float) -> EpisodeTrace:
    """The arm at home with the rail shifted by ``rail_offset_m``; the ball enters the pocket at ``t_entry``."""
    t = np.arange(90) * CONTROL_PERIOD_S
    q = np.tile(ROBOT.home + np.array([rail_offset_m, 0, 0, 0, 0, 0, 0]), (len(t), 1))
    head_pos, head_rot = ROBOT.fk_pose_batch(q)
    flags = t >= t_entry
    return EpisodeTrace(t=t, q_cmd=q, qd_cmd=np.zeros_like(q), q=q, qd=np.zeros_like(q), head_pos=head_pos,
                        head_rot=head_rot, ball_pos=np.zeros_like(head_pos), ball_vel=np.zeros_like(head_pos),
                        in_pocket=flags, proximity=flags.copy(), fault=np.zeros(len(t), bool))


# (backend, dead time s) -> outcomes of the N throws; hardware's head sits 4 mm along the rail
OUTCOMES = {
    ("sim", 0.0): ["caught", "caught", "bounce_out", "caught", "missed", "caught"],
    ("hardware", 0.0): ["caught", "caught", "caught", "caught", "missed", "caught"],
    ("sim", 0.04): ["caught", "missed", "bounce_out", "missed", "missed", "caught"],
    ("hardware", 0.04): ["caught", "missed", "caught", "missed", "missed", "missed"],
}


def _write(root, backend: str, dead: float, pocket: str | None = None) -> None:
    run = root / backend / "sqp" / f"dead{round(dead * 1000)}ms"
    rr = RunRecords(run, "h", identity={"overrides": {"parity.dead_time_s": f"{dead:g}"}})
    for trial, outcome in enumerate(OUTCOMES[(backend, dead)]):
        extra = {"timing": {"actuator": {"dead_time_s": dead}}} | ({"emulated_pocket": pocket} if pocket else {})
        rec = make_record("sqp", "mechanical", backend, 0, trial, outcome=outcome, caught=outcome == "caught",
                          reachable=True, extra=json.dumps(extra))
        entered = outcome in ("caught", "bounce_out")
        trace = _trace(0.8 if entered else math.inf, 0.004 if backend == "hardware" else 0.0)
        rr.add(rec, trace)
    rr.close("complete")


def test_head_gap_is_measured_at_sims_entry_by_fk_of_both():
    sim, hw = _trace(0.8, 0.0), _trace(0.9, 0.003)
    assert math.isclose(head_gap_at_entry_m(sim, hw, ROBOT.fk), 0.003, rel_tol=1e-6)  # the rail is a prismatic x axis
    never = _trace(math.inf, 0.0)
    assert math.isclose(head_gap_at_entry_m(never, hw, ROBOT.fk), 0.003, rel_tol=1e-6)  # hardware's entry then
    assert math.isnan(head_gap_at_entry_m(never, dataclasses.replace(never), ROBOT.fk))


def test_parity_section_from_sim_and_hardware_records(tmp_path):
    for backend in ("sim", "hardware"):
        for dead in (0.0, 0.04):
            _write(tmp_path, backend, dead)
    data = load_dirs([tmp_path / "sim", tmp_path / "hardware"])
    table = parity_table(data.trials)
    assert list(table["dead_time_ms"]) == [0.0, 40.0] and set(table["n"]) == {N}
    zero, forty = table.iloc[0], table.iloc[1]
    # sim: caught 4, entered 5 (a bounce-out); hardware 5; then 2 / 3 vs 2 at 40 ms
    assert (zero.sim_caught, zero.sim_entered, zero.hw_caught) == (4, 5, 5)
    assert (forty.sim_caught, forty.sim_entered, forty.hw_caught) == (2, 3, 2)
    assert zero.compared_with == "sim_caught"  # the mesh pocket (no extra.emulated_pocket: the default)
    assert zero.hw_inside_sim_ci and zero.sim_inside_hw_ci and zero.p_value == 1.0
    assert math.isnan(zero.sim_dead_time_cost_pts)
    assert math.isclose(forty.sim_dead_time_cost_pts, 100 * (4 - 2) / N)
    assert math.isclose(forty.hw_dead_time_cost_pts, 100 * (5 - 2) / N)
    assert math.isclose(zero.head_gap_mm_median, 4.0, rel_tol=1e-6) and zero.head_gap_n == 5
    res = build_report(data, tmp_path / "report", Options(formats=("md",), gifs=False))
    md = (tmp_path / "report" / "report.md").read_text()
    assert "# Sim vs hardware parity" in md and "4.0 (n=5)" in md and "+33 / +50" in md
    csv = pd.read_csv(tmp_path / "report" / "tables" / "parity.csv")
    assert len(csv) == 2 and res.files


def test_no_parity_section_without_hardware_records(tmp_path):
    _write(tmp_path, "sim", 0.0)
    data = load_dirs([tmp_path / "sim"])
    assert parity_table(data.trials).empty
    build_report(data, tmp_path / "report", Options(formats=("md",), gifs=False))
    assert "Sim vs hardware parity" not in (tmp_path / "report" / "report.md").read_text()


def test_a_kinematic_emulated_pocket_is_compared_with_sims_entries(tmp_path):
    """Records caught by the emulator's kinematic pocket (every ball that reaches the volume is
    held) are compared with sim's *entered*, the mesh's with sim's *caught*."""
    by_pocket = {}
    for pocket in ("kinematic", "mesh"):
        root = tmp_path / pocket
        _write(root, "sim", 0.0)
        _write(root, "hardware", 0.0, pocket=pocket)
        by_pocket[pocket] = parity_table(load_dirs([root / "sim", root / "hardware"]).trials).iloc[0]
    assert by_pocket["kinematic"].compared_with == "sim_entered"
    assert by_pocket["mesh"].compared_with == "sim_caught"
    assert by_pocket["kinematic"].hw_caught == by_pocket["kinematic"].sim_entered == 5
