"""The trial loop: the only place where a controller meets a backend.

``backend.reset(throw)`` (home -> arm -> release; the t = 0 observation), ``controller.reset(obs)``,
then at 75 Hz: observation -> ``controller.act`` -> ``backend.step``, until the outcome is
decided or the time limit. Anything that raises calls ``backend.abort(reason)`` (safe stop)
first; a controller exception is recorded (the trial's ``error``), everything else propagates.

Time is the backend's clock (``backend.clock``, :mod:`harness.clock`); the loop asks it:

* **simulated** (sim): latency is charged to the clock. The previous command keeps running
  while the controller computes (``compute_time_s`` passed to ``Backend.step``). A call longer
  than one control period is a deadline miss: the loop then holds the previous command for the
  whole periods the call overran (the observations of those ticks are never seen by the
  controller, as on a synchronous robot loop) and applies the late command in the following
  period. ``latency_mode="measured"`` charges the measured wall time of each call;
  ``"modelled"`` charges a fixed ``modelled_latency_s`` so runs are bit-reproducible.
* **wall** (hardware): time passes on its own, so nothing is charged (``compute_time_s = 0``)
  and nothing is replayed: ``step`` sends the command and returns the observation at the next
  tick boundary. A deadline miss is a gap of more than ``DEADLINE_GAP_PERIODS`` control periods
  between consecutive observation stamps.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from harness.metrics import HOLD_S, hold_ticks, trial_metrics, with_contact_evidence
from harness.protocols import (
    CONTROL_PERIOD_S,
    Backend,
    Command,
    Controller,
    EpisodeTrace,
    Observation,
    Outcome,
    ThrowSpec,
)
from harness.records import TrialRecord, finite_or_nan, git_commit, package_version
from harness.throws import trial_rng

STREAM_CONTROLLER = 201  # trial_rng stream id handed to a controller's seed_trial

DEADLINE_GAP_PERIODS = 1.5  # wall clock: an observation this many periods after the last is late


@dataclass(frozen=True)
class LoopConfig:
    """Hydra schema ``loop``."""

    time_limit_s: float = 1.6  # s after release; the ball passes the robot at ~0.8-1.0 s
    latency_mode: str = "measured"  # "measured" | "modelled"
    modelled_latency_s: float = 0.001  # s charged per controller call in "modelled" mode
    catch_source: str = "truth"  # "truth" (sim) | "proximity" (the sensor; hardware)
    floor_stop_s: float = 0.1  # stop once the ball has lain on the floor this long

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        if not all(math.isfinite(v) for v in (self.time_limit_s, self.modelled_latency_s, self.floor_stop_s)):
            raise ValueError(
                "loop.time_limit_s, loop.modelled_latency_s and loop.floor_stop_s must be finite, got "
                f"{self.time_limit_s}, {self.modelled_latency_s}, {self.floor_stop_s}"
            )
        if not (0.1 <= self.time_limit_s <= 10.0):
            raise ValueError(f"loop.time_limit_s must be in [0.1, 10] s, got {self.time_limit_s}")
        if self.latency_mode not in ("measured", "modelled"):
            raise ValueError(
                f"loop.latency_mode must be one of ['measured', 'modelled'], got {self.latency_mode!r}"
            )
        if not (0.0 <= self.modelled_latency_s <= 1.0):
            raise ValueError(
                f"loop.modelled_latency_s must be in [0, 1] s, got {self.modelled_latency_s}"
            )
        if self.catch_source not in ("truth", "proximity"):
            raise ValueError(
                f"loop.catch_source must be one of ['truth', 'proximity'], got {self.catch_source!r}"
            )
        if not (0.0 <= self.floor_stop_s <= 10.0):
            raise ValueError(f"loop.floor_stop_s must be in [0, 10] s, got {self.floor_stop_s}")


@dataclass(frozen=True)
class RunIdentity:
    """What a record says about the run it belongs to."""

    seed: int
    controller: str
    thrower: str
    backend: str
    config_hash: str
    yaw_cmd_deg: float = float("nan")  # the thrower's fixed commanded yaw, nan for a range


class _TraceBuilder:
    def __init__(self, fk):
        self._fk = fk
        self.rows: dict[str, list] = {k: [] for k in EpisodeTrace.__dataclass_fields__}

    def add(self, obs: Observation, cmd: Command, backend: Backend) -> None:
        truth = backend.ground_truth()
        r = self.rows
        r["t"].append(obs.t)
        r["q_cmd"].append(np.asarray(cmd.q, dtype=float))
        r["qd_cmd"].append(np.asarray(cmd.qd, dtype=float))
        r["q"].append(obs.q)
        r["qd"].append(obs.qd)
        if truth is not None:
            r["head_pos"].append(truth.head_pos)
            r["head_rot"].append(truth.head_rot)
            r["ball_pos"].append(truth.ball_pos)
            r["ball_vel"].append(truth.ball_vel)
            r["in_pocket"].append(truth.ball_in_pocket)
            r["touched_frame"].append(truth.touched_frame)
            r["touched_net"].append(truth.touched_net)
        else:
            p, rot = self._fk(obs.q)
            r["head_pos"].append(p)
            r["head_rot"].append(rot)
            r["ball_pos"].append(np.full(3, np.nan))
            r["ball_vel"].append(np.full(3, np.nan))
            r["in_pocket"].append(obs.proximity)
            r["touched_frame"].append(False)  # no contact truth on hardware
            r["touched_net"].append(False)
        r["proximity"].append(obs.proximity)
        r["fault"].append(obs.fault is not None)

    def build(self) -> EpisodeTrace:
        return EpisodeTrace(**{k: np.asarray(v) for k, v in self.rows.items()})


@dataclass(frozen=True)
class EpisodeResult:
    """One throw's run: the trace and what the loop measured."""

    trace: EpisodeTrace
    act_times_s: tuple[float, ...]  # per controller call: its (foreground) wall time, s
    deadline_misses: int  # calls that overran their control period (see the module docstring)
    error: str  # "Type: message" of the controller exception that ended the episode, "" if none


def _timed_act(controller: Controller, obs: Observation) -> tuple[Command, float]:
    """The controller's command and the wall time (s) of its foreground part.

    A controller that runs its planner inside ``act`` only to simulate a background thread
    (SQP's ``async_mode=simulated``) reports the foreground part (``last_foreground_s``)."""
    start = time.perf_counter()
    cmd = controller.act(obs)
    measured = time.perf_counter() - start
    foreground = getattr(controller, "last_foreground_s", None)
    if foreground is not None:
        measured = min(measured, float(foreground))
    return cmd, measured


def _after_tick(obs: Observation, backend: Backend, held: int, floor_ticks: int, cfg: LoopConfig) -> tuple[bool, int, int]:
    """After a tick: (stop now, ticks the ball has been in the pocket, ticks on the floor)."""
    if obs.fault is not None:
        return True, held, floor_ticks
    truth = backend.ground_truth()
    in_pocket = truth.ball_in_pocket if (truth is not None and cfg.catch_source == "truth") else obs.proximity
    held = held + 1 if in_pocket else 0
    if held >= hold_ticks(CONTROL_PERIOD_S):
        return True, held, floor_ticks  # caught: the outcome is decided
    if truth is not None:
        floor_ticks = floor_ticks + 1 if truth.ball_on_floor else 0
        if floor_ticks * CONTROL_PERIOD_S >= cfg.floor_stop_s or truth.ball_pos[0] < -1.5:
            return True, held, floor_ticks
    return False, held, floor_ticks


def _running(obs: Observation, held: int, cfg: LoopConfig) -> bool:
    """Within the time limit, or past it only while a ball in the pocket awaits its hold decision."""
    return obs.t < cfg.time_limit_s - 1e-9 or (0 < held and obs.t < cfg.time_limit_s + HOLD_S + 2 * CONTROL_PERIOD_S)


def run_episode(
    controller: Controller,
    backend: Backend,
    throw: ThrowSpec,
    fk,
    cfg: LoopConfig,
) -> EpisodeResult:
    """Run one throw (see the module docstring for time, latency and deadline misses).

    ``fk`` (q (7,) -> (p, R)) gives the head pose for the trace when the backend has no ground
    truth. Any exception, including Ctrl-C, calls ``backend.abort`` before it propagates; a
    controller exception ends the episode with ``error`` set (and ``abort`` called).
    """
    try:
        return _episode(controller, backend, throw, fk, cfg)
    except BaseException as exc:
        backend.abort(f"{type(exc).__name__}: {exc}")
        raise


def _episode(controller: Controller, backend: Backend, throw: ThrowSpec, fk, cfg: LoopConfig) -> EpisodeResult:
    simulated = backend.clock.simulated
    obs = backend.reset(throw)
    seed_trial = getattr(controller, "seed_trial", None)  # optional: see Controller
    if seed_trial is not None:
        seed_trial(trial_rng(throw.seed, throw.thrower, throw.trial, STREAM_CONTROLLER))
    controller.reset(obs)
    trace = _TraceBuilder(fk)
    prev = Command(q=np.asarray(obs.q, dtype=float).copy(), qd=np.zeros_like(obs.q))
    trace.add(obs, prev, backend)
    act_times: list[float] = []
    deadline_misses = 0
    error = ""
    held = floor_ticks = 0
    while _running(obs, held, cfg):
        try:
            cmd, measured = _timed_act(controller, obs)
        except Exception as exc:  # a controller bug must not crash a sweep: record it
            error = f"{type(exc).__name__}: {exc}"
            backend.abort(f"controller raised {error}")
            break
        act_times.append(measured)
        if simulated:
            obs, missed = _advance_simulated(backend, trace, prev, cmd, measured, cfg)
        else:
            obs, missed = _advance_wall(backend, trace, cmd, obs.t)
        deadline_misses += missed
        prev = cmd
        stop, held, floor_ticks = _after_tick(obs, backend, held, floor_ticks, cfg)
        if stop:
            break
    return EpisodeResult(trace=trace.build(), act_times_s=tuple(act_times), deadline_misses=deadline_misses, error=error)


def _advance_simulated(
    backend: Backend, trace: _TraceBuilder, prev: Command, cmd: Command, measured: float, cfg: LoopConfig
) -> tuple[Observation, int]:
    """Simulated clock: charge the call's compute time; an overrun holds ``prev`` for the whole
    periods it cost (ticks the controller never sees), then applies ``cmd``. (obs, missed 0/1)."""
    compute = measured if cfg.latency_mode == "measured" else cfg.modelled_latency_s
    overrun = int(compute // CONTROL_PERIOD_S)
    if overrun:
        for _ in range(overrun):
            trace.add(backend.step(prev, CONTROL_PERIOD_S), prev, backend)
        compute -= overrun * CONTROL_PERIOD_S
    obs = backend.step(cmd, compute)
    trace.add(obs, cmd, backend)
    return obs, int(overrun > 0)


def _advance_wall(backend: Backend, trace: _TraceBuilder, cmd: Command, t_prev: float) -> tuple[Observation, int]:
    """Wall clock: the backend sends ``cmd`` now and returns the next tick's observation; a gap
    of more than 1.5 control periods since the previous observation is a deadline miss."""
    obs = backend.step(cmd, 0.0)
    trace.add(obs, cmd, backend)
    return obs, int(obs.t - t_prev > DEADLINE_GAP_PERIODS * CONTROL_PERIOD_S)


class TrialResult(NamedTuple):
    """What :func:`run_trial` returns (named fields; unpacks as ``record, trace``)."""

    record: TrialRecord
    trace: EpisodeTrace | None  # None for an unreachable throw (recorded, not run)


def run_trial(
    controller: Controller,
    backend: Backend,
    throw: ThrowSpec,
    robot,
    cfg: LoopConfig,
    identity: RunIdentity,
) -> TrialResult:
    """One trial -> its record (and trace). Unreachable throws are recorded, not run."""
    wall = time.perf_counter()
    trace = None
    episode: EpisodeResult | None = None
    extra: dict = {}
    if throw.reachable:
        episode = run_episode(controller, backend, throw, robot.fk, cfg)
        extra = backend.diagnostics()
        trace = with_contact_evidence(episode.trace, backend.contact_evidence())
        m = trial_metrics(trace, robot.q_min, robot.q_max, robot.qd_max, robot.qdd_max, cfg.catch_source)
        stats = controller.stats()
        outcome = m.outcome
        if outcome == Outcome.FAULT:
            pass  # a backend fault outranks everything the controller reports
        elif episode.error:
            outcome = Outcome.SOLVER_FAIL  # the controller raised: recorded with its error text
        elif stats.failed and not m.caught:
            outcome = Outcome.SOLVER_FAIL
    else:
        m = None
        stats = None
        outcome = Outcome.UNREACHABLE
    solve_ms = np.asarray(stats.solve_times_s if stats else [], dtype=float) * 1e3
    latency_ms = np.asarray(stats.latencies_s if stats else [], dtype=float) * 1e3
    act_ms = np.asarray(episode.act_times_s if episode else (), dtype=float) * 1e3
    v = np.asarray(throw.release_vel)
    record = TrialRecord(
        trial=throw.trial,
        seed=identity.seed,
        controller=identity.controller,
        thrower=identity.thrower,
        backend=identity.backend,
        outcome=outcome.value,
        caught=outcome == Outcome.CAUGHT,
        throw_side=throw.throw_side,
        catch_side=m.catch_side if (m is not None and outcome == Outcome.CAUGHT) else "",
        closest_distance_m=finite_or_nan(m.closest_distance_m) if m else float("nan"),
        catch_time_s=finite_or_nan(m.catch_time_s) if m else float("nan"),
        reachable=bool(throw.reachable),
        release_x=throw.release_pos[0],
        release_y=throw.release_pos[1],
        release_z=throw.release_pos[2],
        release_vx=float(v[0]),
        release_vy=float(v[1]),
        release_vz=float(v[2]),
        spin_x=throw.spin[0],
        spin_y=throw.spin[1],
        spin_z=throw.spin[2],
        yaw_deg=throw.yaw_deg,
        yaw_cmd_deg=identity.yaw_cmd_deg,
        speed_mps=float(np.hypot(v[0], v[1])),
        intercept_t0=throw.intercept_t0,
        intercept_t1=throw.intercept_t1,
        intercept_x=throw.intercept_pos[0],
        intercept_y=throw.intercept_pos[1],
        intercept_z=throw.intercept_pos[2],
        orientation_score=finite_or_nan(m.orientation_score) if m else float("nan"),
        stability_speed_mps=finite_or_nan(m.stability_speed_mps) if m else float("nan"),
        position_violations=m.position_violations if m else 0,
        velocity_violations=m.velocity_violations if m else 0,
        acceleration_violations=m.acceleration_violations if m else 0,
        controller_mode=stats.mode if stats else "",
        switch_time_s=stats.switch_time_s if stats else float("nan"),
        n_solves=len(solve_ms),
        solve_ms_median=float(np.median(solve_ms)) if solve_ms.size else float("nan"),
        solve_ms_max=float(np.max(solve_ms)) if solve_ms.size else float("nan"),
        planner_latency_ms_median=float(np.median(latency_ms)) if latency_ms.size else float("nan"),
        planner_latency_ms_max=float(np.max(latency_ms)) if latency_ms.size else float("nan"),
        act_ms_median=float(np.median(act_ms)) if act_ms.size else float("nan"),
        act_ms_max=float(np.max(act_ms)) if act_ms.size else float("nan"),
        deadline_misses=episode.deadline_misses if episode else 0,
        n_ticks=int(len(trace.t)) if trace is not None else 0,
        status_counts=json.dumps(dict(sorted((stats.status_counts if stats else {}).items()))),
        error=episode.error if episode else "",
        wall_s=time.perf_counter() - wall,
        config_hash=identity.config_hash,
        package_version=package_version(),
        git_commit=git_commit(),
        extra=json.dumps(extra, sort_keys=True, default=float),
    )
    return TrialResult(record, trace)
