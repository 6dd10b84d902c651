"""Catch detection and per-trial metrics: pure functions over an :class:`EpisodeTrace`.

Backends never judge success; everything here is computed from what a backend reported.

* caught: the ball stays in the pocket's sensor volume continuously for more than ``hold_s``
  (0.25 s, the paper's proximity-sensor criterion). ``source="truth"`` uses the simulator's
  ground truth, ``source="proximity"`` the sensor reading (what hardware has).
* why a reachable trial failed (:func:`failure_outcome`), from the per-tick contact flags
  (``touched_frame``: the rigid frame or the back of the pocket; ``touched_net``: the inside of
  the pocket) and the in-pocket flags: ``missed`` never touched the head; ``rim_hit`` first
  touched the head but not the pocket's inside (the frame, or the pocket from behind);
  ``bounce_out`` entered the pocket first (touched its inside or was in the sensor volume; a
  tick touching both counts as the pocket) and left without ever being held; ``dropped`` was
  held, then lost while cradling. Held: in the pocket and slower than ``SETTLED_MPS``
  relative to the head for ``SETTLED_TICKS`` consecutive ticks (a rebound turns around in the
  mesh within ~30 ms, so two ticks 13 ms apart never both see it slow); where the ball's
  velocity is unknown (hardware), in the pocket continuously for ``HELD_S``. Hardware has no
  per-tick contact truth: its ``touched_frame`` comes from the backend's
  :class:`~harness.protocols.ContactEvidence` (:func:`with_contact_evidence`); a trace without
  contact flags (old traces) has no ``rim_hit``. ``fault`` (the backend reported
  one) outranks all of these; the loop adds ``solver_fail``.
* catch_side: the side of the arm's base on which the head is at the catch, i.e. the sign of the
  head's lateral offset from the rail carriage, ``head_y - q_rail`` (+ = robot's left); "" when
  that offset is under 1 cm (no side).
* the hold: samples arrive once per control period; a catch needs in-pocket samples whose first
  and last are more than 0.25 s apart (20 samples at 75 Hz).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from harness.protocols import CONTROL_PERIOD_S, ContactEvidence, EpisodeTrace, Outcome

CLOSE_DISTANCE_M = 0.20  # the paper's "within 20 cm of the net"
HOLD_S = 0.25  # the paper's proximity-sensor hold time
# Held in the pocket (a later loss is a drop, not a bounce-out): resting relative to the head
SETTLED_MPS = 0.3  # m/s, relative ball speed
SETTLED_TICKS = 3  # consecutive ticks (27 ms at 75 Hz)
# ... or, without ball velocity (hardware), this long in the pocket continuously: longer than
# a rebound's stay in the sensor volume, <= 160 ms at 1-8 m/s into a still head
# (benchmarks/net_response.py, in_volume_s, the calibrated pocket)
HELD_S = 0.2


@dataclass(frozen=True)
class CatchResult:
    caught: bool
    entered: bool  # the ball was in the pocket at some tick
    catch_time_s: float  # first tick of the run that held (nan if not caught)
    catch_index: int  # index of that tick (-1 if not caught)


@dataclass(frozen=True)
class TrialMetrics:
    outcome: Outcome
    caught: bool
    catch_time_s: float
    catch_side: str  # "left" / "right" / "" (nothing caught)
    closest_distance_m: float
    orientation_score: float  # cos(angle) between net normal and ball velocity at first < 20 cm
    stability_speed_mps: float  # mean ball speed relative to the head over 0.25 s in the pocket
    position_violations: int  # ticks with a commanded joint position outside its limits
    velocity_violations: int  # ticks with a commanded joint velocity above its limit
    acceleration_violations: int  # ticks with commanded acceleration above its limit


def longest_run_start(flags: np.ndarray, min_len: int) -> int:
    """Index where the first run of >= ``min_len`` consecutive True values starts, else -1."""
    run = 0
    for i, f in enumerate(np.asarray(flags, dtype=bool)):
        run = run + 1 if f else 0
        if run >= min_len:
            return i - min_len + 1
    return -1


SIDE_DEAD_BAND_M = 0.01  # |head_y - rail| below this is no side ("")


def sample_period(trace: EpisodeTrace) -> float:
    """The trace's sample period, s: the loop records one sample per control tick, so a median
    interval within 20 % of ``CONTROL_PERIOD_S`` is that period (a wall-clock trace's jitter must
    not change how many samples a hold needs: the loop stops a catch after
    ``hold_ticks(CONTROL_PERIOD_S)`` samples); any other median (a trace at another rate) is used
    as it is."""
    dt = float(np.median(np.diff(trace.t)))
    return CONTROL_PERIOD_S if abs(dt - CONTROL_PERIOD_S) < 0.2 * CONTROL_PERIOD_S else dt


def hold_ticks(dt: float, hold_s: float = HOLD_S) -> int:
    """Consecutive in-pocket samples (period ``dt``) whose first and last lie more than
    ``hold_s`` apart: at 75 Hz, 20 samples = 0.253 s."""
    return int(np.floor(hold_s / dt + 1e-9)) + 2


def detect_catch(trace: EpisodeTrace, hold_s: float = HOLD_S, source: str = "truth") -> CatchResult:
    """Caught = in the sensor volume continuously for more than ``hold_s`` seconds."""
    flags = trace.in_pocket if source == "truth" else trace.proximity
    flags = np.asarray(flags, dtype=bool)
    if len(trace.t) < 2:
        return CatchResult(False, bool(flags.any()), float("nan"), -1)
    dt = sample_period(trace)
    need = hold_ticks(dt, hold_s)
    start = longest_run_start(flags, need)
    if start < 0:
        return CatchResult(False, bool(flags.any()), float("nan"), -1)
    return CatchResult(True, True, float(trace.t[start]), start)


def first_index(flags: np.ndarray | None) -> int:
    """Index of the first True in ``flags`` (None or none True: -1)."""
    if flags is None:
        return -1
    idx = np.flatnonzero(np.asarray(flags, dtype=bool))
    return int(idx[0]) if idx.size else -1


def with_contact_evidence(trace: EpisodeTrace, evidence: ContactEvidence) -> EpisodeTrace:
    """``trace`` with ``touched_frame`` set at the first tick at or after
    ``evidence.frame_struck_s`` (a tick's flags cover the period up to it); unchanged when the
    evidence has no strike or the strike is after the last tick."""
    t_hit = evidence.frame_struck_s
    if not np.isfinite(t_hit) or len(trace.t) == 0:
        return trace
    after = np.flatnonzero(np.asarray(trace.t) >= t_hit)
    if after.size == 0:
        return trace
    frame = np.zeros(len(trace.t), dtype=bool) if trace.touched_frame is None else np.array(trace.touched_frame, dtype=bool)
    frame[after[0]] = True
    return replace(trace, touched_frame=frame)


def failure_outcome(trace: EpisodeTrace, source: str = "truth") -> Outcome:
    """Why a trial that was not caught failed: MISSED, RIM_HIT, BOUNCE_OUT or DROPPED (see the
    module docstring)."""
    flags = np.asarray(trace.in_pocket if source == "truth" else trace.proximity, dtype=bool)
    i_frame = first_index(trace.touched_frame)
    enters = [i for i in (first_index(trace.touched_net), first_index(flags)) if i >= 0]
    i_enter = min(enters) if enters else -1
    if i_frame < 0 and i_enter < 0:
        return Outcome.MISSED
    if i_frame >= 0 and (i_enter < 0 or i_frame < i_enter):
        return Outcome.RIM_HIT
    return Outcome.DROPPED if was_held(trace, flags) else Outcome.BOUNCE_OUT


def was_held(trace: EpisodeTrace, in_pocket: np.ndarray) -> bool:
    """Did the ball rest in the pocket at some point (see the module docstring)?"""
    if len(trace.t) < 2:
        return False
    if np.isfinite(trace.ball_vel).all():
        head_vel = np.gradient(trace.head_pos, trace.t, axis=0)
        slow = np.linalg.norm(trace.ball_vel - head_vel, axis=1) < SETTLED_MPS
        return longest_run_start(in_pocket & slow, SETTLED_TICKS) >= 0
    dt = sample_period(trace)
    return longest_run_start(in_pocket, int(np.ceil(HELD_S / dt - 1e-9)) + 1) >= 0


def head_ball_distance(trace: EpisodeTrace) -> np.ndarray:
    """(T,) distance from the head frame origin to the ball centre, m (NaN where unknown)."""
    return np.linalg.norm(trace.head_pos - trace.ball_pos, axis=1)


def first_close_index(trace: EpisodeTrace, radius: float = CLOSE_DISTANCE_M) -> int:
    """First tick at which the ball is within ``radius`` of the head, else -1."""
    d = head_ball_distance(trace)
    idx = np.flatnonzero(np.nan_to_num(d, nan=np.inf) < radius)
    return int(idx[0]) if idx.size else -1


def orientation_alignment(trace: EpisodeTrace, index: int) -> float:
    """cos of the angle between the net normal (head y) and the ball's velocity at ``index``."""
    if index < 0:
        return float("nan")
    v = trace.ball_vel[index]
    speed = np.linalg.norm(v)
    if not np.isfinite(speed) or speed < 1e-9:
        return float("nan")
    return float(trace.head_rot[index, :, 1] @ (v / speed))


def limit_violations(
    trace: EpisodeTrace, q_min: np.ndarray, q_max: np.ndarray, qd_max: np.ndarray, qdd_max: np.ndarray
) -> tuple[int, int, int]:
    """Counts of ticks whose *commanded* position / velocity / acceleration exceed the limits."""
    tol = 1e-6
    pos = np.any((trace.q_cmd < q_min - tol) | (trace.q_cmd > q_max + tol), axis=1)
    vel = np.any(np.abs(trace.qd_cmd) > qd_max + tol, axis=1)
    if len(trace.t) > 1:
        acc = np.abs(np.diff(trace.qd_cmd, axis=0)) / np.diff(trace.t)[:, None]
        acc_bad = np.any(acc > qdd_max * (1 + 1e-3) + tol, axis=1)
    else:
        acc_bad = np.zeros(0, dtype=bool)
    return int(pos.sum()), int(vel.sum()), int(acc_bad.sum())


def net_speed(trace: EpisodeTrace, source: str = "truth", hold_s: float = HOLD_S) -> float:
    """Mean speed of the ball relative to the head (m/s) over ``hold_s`` from the first tick
    it is in the pocket; nan if it never is. Low = the ball settled in the net."""
    flags = np.asarray(trace.in_pocket if source == "truth" else trace.proximity, dtype=bool)
    idx = np.flatnonzero(flags)
    if idx.size == 0 or len(trace.t) < 2:
        return float("nan")
    dt = sample_period(trace)
    i0 = int(idx[0])
    window = slice(i0, min(len(trace.t), i0 + max(1, int(round(hold_s / dt)))))
    head_vel = np.gradient(trace.head_pos, trace.t, axis=0)
    rel = trace.ball_vel[window] - head_vel[window]
    return float(np.nanmean(np.linalg.norm(rel, axis=1)))


def trial_metrics(
    trace: EpisodeTrace,
    q_min: np.ndarray,
    q_max: np.ndarray,
    qd_max: np.ndarray,
    qdd_max: np.ndarray,
    source: str = "truth",
) -> TrialMetrics:
    """All per-trial metrics of one episode."""
    catch = detect_catch(trace, source=source)
    if trace.fault.any() and not catch.caught:
        outcome = Outcome.FAULT
    elif catch.caught:
        outcome = Outcome.CAUGHT
    else:
        outcome = failure_outcome(trace, source)
    side = ""
    if catch.caught:
        lateral = trace.head_pos[catch.catch_index, 1] - trace.q[catch.catch_index, 0]
        if abs(lateral) >= SIDE_DEAD_BAND_M:
            side = "left" if lateral > 0 else "right"
    d = head_ball_distance(trace)
    closest = float(np.nanmin(d)) if np.isfinite(d).any() else float("nan")
    i_close = first_close_index(trace)
    pos_v, vel_v, acc_v = limit_violations(trace, q_min, q_max, qd_max, qdd_max)
    return TrialMetrics(
        outcome=outcome,
        caught=catch.caught,
        catch_time_s=catch.catch_time_s,
        catch_side=side,
        closest_distance_m=closest,
        orientation_score=orientation_alignment(trace, i_close),
        stability_speed_mps=net_speed(trace, source),
        position_violations=pos_v,
        velocity_violations=vel_v,
        acceleration_violations=acc_v,
    )
