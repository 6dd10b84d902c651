"""Episode rewards / tuning objectives (paper sec. 4.1): pure functions over an EpisodeTrace.

A framework piece: any tuner or training loop scores rollouts with :func:`episode_reward`
(BGS policy training today; SQP weights, cradle gains or a hybrid's switch later), whatever
controller produced the trace.

Every term lies in [0, 1]; the episode reward is the weighted sum of the terms of its kind.

``kind="sim"`` (training in simulation; reads the simulator's ball truth):

* **position** — closest head-ball distance d over the episode: 1 for d < ``close_radius_m``
  (20 cm), else ``exp(-(d - 0.2) / position_scale_m)``.
* **orientation** — at the first tick the ball is within 20 cm: the cosine c between the ball's
  velocity direction and the net axis head-y (``head_rot[:, :, 1]``; the SQP's e2 alignment,
  ball moving *along* +y_head into the net), scaled to ``(1 + c) / 2``; 0 if never close.
* **stability** — ``stability_flat`` (0.2) if the ball enters the 20 cm zone and stays in it to
  the end of the episode, plus ``1 - stability_flat`` (0.8) times the mean, over the
  ``stability_window_s`` (0.25 s = 19 ticks at 75 Hz) starting at the first close tick, of a
  per-tick score: 1 if the ball speed is ≤ ``stability_speed_m_s`` (0.2 m/s), else
  ``exp(-(speed - 0.2) / stability_speed_scale_m_s)``; ticks where the ball is not close, and
  window ticks past the end of the episode, score 0. Speed is world-frame, as in the paper.
* **position / velocity / acceleration / jerk limits** — each 1.0 while inside the limits and
  ``exp(-V / limit_scale)`` otherwise, with V = Σ_ticks Σ_joints (relative excess) · dt, so the
  term falls with both the amount and the duration of the violation. Relative excess is the
  amount outside the bound divided by the bound (velocity, acceleration, jerk) or by the joint's
  range ``q_max - q_min`` (position). Sources: position and velocity use the *worse* of the
  commanded (``q_cmd``, ``qd_cmd``) and measured (``q``, ``qd``) trajectories; acceleration and
  jerk are first and second finite differences of the **commanded** velocity ``qd_cmd`` over
  ``t`` (``derivative_source="commanded"``, default) because double-differencing measured
  joint data at 75 Hz mostly amplifies sensor noise (1 mrad noise → ~400 rad/s³ of "jerk");
  ``derivative_source="measured"`` differences ``qd`` instead.

``kind="real"`` (fine-tuning on hardware): **position** (as above; needs ``ball_pos`` in the
trace — a hardware backend that leaves it NaN gets 0 for this term), **catch** (1 if the
proximity sensor reads true continuously for more than ``catch_hold_s`` = 0.25 s, via
:func:`harness.metrics.detect_catch`), **fault** (1 if ``trace.fault`` never fires, else 0).

Terms outside the kind are reported as NaN in :class:`RewardBreakdown` and do not enter the
total. Catch, close-zone and orientation definitions are shared with :mod:`harness.metrics`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from harness.limits import JointLimits
from harness.metrics import CLOSE_DISTANCE_M, HOLD_S, detect_catch, first_close_index, head_ball_distance, orientation_alignment
from harness.protocols import EpisodeTrace

KINDS = ("sim", "real")
DERIVATIVE_SOURCES = ("commanded", "measured")
SIM_TERMS = ("position", "orientation", "stability", "position_limit", "velocity_limit", "acceleration_limit", "jerk_limit")
REAL_TERMS = ("position", "catch", "fault")


@dataclass(frozen=True)
class RewardConfig:
    """Hydra schema ``reward``: weights per term and the shape of each curve."""

    kind: str = "sim"  # "sim" | "real"
    close_radius_m: float = CLOSE_DISTANCE_M
    position_scale_m: float = 0.3
    stability_window_s: float = HOLD_S
    stability_flat: float = 0.2
    stability_speed_m_s: float = 0.2
    stability_speed_scale_m_s: float = 1.0
    catch_hold_s: float = HOLD_S
    limit_scale: float = 0.05  # V (s x relative excess) at which a limit term is exp(-1)
    derivative_source: str = "commanded"  # acceleration / jerk from "commanded" | "measured" qd
    w_position: float = 1.0
    w_orientation: float = 1.0
    w_stability: float = 1.0
    w_catch: float = 1.0
    w_position_limit: float = 1.0
    w_velocity_limit: float = 1.0
    w_acceleration_limit: float = 1.0
    w_jerk_limit: float = 1.0
    w_fault: float = 1.0

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        def bad(name: str, allowed: str) -> ValueError:
            return ValueError(f"reward.{name} must be {allowed}, got {getattr(self, name)!r}")

        if self.kind not in KINDS:
            raise bad("kind", f"one of {KINDS}")
        if self.derivative_source not in DERIVATIVE_SOURCES:
            raise bad("derivative_source", f"one of {DERIVATIVE_SOURCES}")
        for name in (
            "close_radius_m",
            "position_scale_m",
            "stability_window_s",
            "stability_speed_scale_m_s",
            "catch_hold_s",
            "limit_scale",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise bad(name, "a finite float > 0")
        if not self.stability_speed_m_s >= 0:
            raise bad("stability_speed_m_s", ">= 0")
        if not 0.0 <= self.stability_flat <= 1.0:
            raise bad("stability_flat", "in [0, 1]")
        for name in self.__dataclass_fields__:
            if name.startswith("w_") and not math.isfinite(getattr(self, name)):
                raise bad(name, "finite")


@dataclass(frozen=True)
class RewardBreakdown:
    """Each term in [0, 1] (NaN: not part of this kind) and the weighted ``total``."""

    kind: str
    total: float
    position: float
    orientation: float
    stability: float
    catch: float
    position_limit: float
    velocity_limit: float
    acceleration_limit: float
    jerk_limit: float
    fault: float
    closest_distance_m: float  # diagnostic (NaN if the ball was never known)


# ----------------------------------------------------------------------------- terms


def _dt(trace: EpisodeTrace) -> float:
    return float(np.median(np.diff(trace.t))) if len(trace.t) > 1 else 1.0 / 75.0


def closest_distance(trace: EpisodeTrace) -> float:
    d = head_ball_distance(trace)
    return float(np.nanmin(d)) if np.isfinite(d).any() else float("nan")


def position_reward(trace: EpisodeTrace, cfg: RewardConfig) -> float:
    d = closest_distance(trace)
    if not math.isfinite(d):
        return 0.0
    if d < cfg.close_radius_m:
        return 1.0
    return float(math.exp(-(d - cfg.close_radius_m) / cfg.position_scale_m))


def orientation_reward(trace: EpisodeTrace, cfg: RewardConfig) -> float:
    i = first_close_index(trace, cfg.close_radius_m)
    c = orientation_alignment(trace, i)
    return 0.0 if not math.isfinite(c) else float(np.clip(0.5 * (1.0 + c), 0.0, 1.0))


def speed_score(speed: np.ndarray, cfg: RewardConfig) -> np.ndarray:
    """Per-tick stability score: 1 at or below ``stability_speed_m_s``, exponential above; NaN -> 0."""
    speed = np.asarray(speed, dtype=float)
    s = np.exp(-np.maximum(speed - cfg.stability_speed_m_s, 0.0) / cfg.stability_speed_scale_m_s)
    return np.where(np.isfinite(speed), s, 0.0)


def stability_reward(trace: EpisodeTrace, cfg: RewardConfig) -> float:
    i0 = first_close_index(trace, cfg.close_radius_m)
    if i0 < 0:
        return 0.0
    close = np.nan_to_num(head_ball_distance(trace), nan=np.inf) < cfg.close_radius_m
    flat = cfg.stability_flat if bool(close[i0:].all()) else 0.0
    n_window = max(1, int(round(cfg.stability_window_s / _dt(trace))))
    idx = np.arange(i0, min(i0 + n_window, len(trace.t)))
    speed = np.linalg.norm(trace.ball_vel[idx], axis=1)
    per_tick = np.where(close[idx], speed_score(speed, cfg), 0.0)
    return float(flat + (1.0 - cfg.stability_flat) * per_tick.sum() / n_window)


def catch_reward(trace: EpisodeTrace, cfg: RewardConfig) -> float:
    return 1.0 if detect_catch(trace, hold_s=cfg.catch_hold_s, source="proximity").caught else 0.0


def fault_reward(trace: EpisodeTrace) -> float:
    return 0.0 if bool(np.asarray(trace.fault, dtype=bool).any()) else 1.0


def limit_term(relative_excess: np.ndarray, dt: np.ndarray | float, cfg: RewardConfig) -> float:
    """exp(-V / limit_scale) with V = Σ_t Σ_j excess[t, j] · dt[t]; 1.0 when nothing exceeds."""
    e = np.nan_to_num(np.asarray(relative_excess, dtype=float), nan=0.0)
    if e.size == 0:
        return 1.0
    v = float((e.sum(axis=1) * np.broadcast_to(dt, e.shape[:1])).sum())
    return float(math.exp(-v / cfg.limit_scale))


def _bound_excess(x: np.ndarray, lo: np.ndarray, hi: np.ndarray, scale: np.ndarray) -> np.ndarray:
    return np.maximum(np.maximum(x - hi, lo - x), 0.0) / scale


def limit_excesses(trace: EpisodeTrace, limits: JointLimits, cfg: RewardConfig) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Relative excess per (tick, joint) and the tick durations, for each limit kind."""
    t = np.asarray(trace.t, dtype=float)
    n = len(t)
    dt_tick = np.full(n, _dt(trace))
    span = limits.q_max - limits.q_min
    pos = np.fmax(
        _bound_excess(trace.q_cmd, limits.q_min, limits.q_max, span),
        _bound_excess(trace.q, limits.q_min, limits.q_max, span),
    )
    vel = np.fmax(
        _bound_excess(trace.qd_cmd, -limits.qd_max, limits.qd_max, limits.qd_max),
        _bound_excess(trace.qd, -limits.qd_max, limits.qd_max, limits.qd_max),
    )
    qd = trace.qd_cmd if cfg.derivative_source == "commanded" else trace.qd
    if n >= 2:
        h = np.diff(t)
        acc = np.diff(qd, axis=0) / h[:, None]
        acc_x = _bound_excess(acc, -limits.qdd_max, limits.qdd_max, limits.qdd_max)
    else:
        h, acc, acc_x = np.zeros(0), np.zeros((0, 7)), np.zeros((0, 7))
    if n >= 3:
        h2 = 0.5 * (h[1:] + h[:-1])
        jerk = np.diff(acc, axis=0) / h2[:, None]
        jerk_x = _bound_excess(jerk, -limits.jerk_max, limits.jerk_max, limits.jerk_max)
    else:
        h2, jerk_x = np.zeros(0), np.zeros((0, 7))
    return {
        "position_limit": (pos, dt_tick),
        "velocity_limit": (vel, dt_tick),
        "acceleration_limit": (acc_x, h),
        "jerk_limit": (jerk_x, h2),
    }


def limit_rewards(trace: EpisodeTrace, limits: JointLimits, cfg: RewardConfig) -> dict[str, float]:
    return {name: limit_term(x, dt, cfg) for name, (x, dt) in limit_excesses(trace, limits, cfg).items()}


# ----------------------------------------------------------------------------- total


def episode_reward(trace: EpisodeTrace, cfg: RewardConfig, limits: JointLimits) -> RewardBreakdown:
    """All terms of ``cfg.kind`` and their weighted sum."""
    nan = float("nan")
    terms = dict.fromkeys(SIM_TERMS + REAL_TERMS, nan)
    terms["position"] = position_reward(trace, cfg)
    if cfg.kind == "sim":
        terms["orientation"] = orientation_reward(trace, cfg)
        terms["stability"] = stability_reward(trace, cfg)
        terms.update(limit_rewards(trace, limits, cfg))
        used = SIM_TERMS
    else:
        terms["catch"] = catch_reward(trace, cfg)
        terms["fault"] = fault_reward(trace)
        used = REAL_TERMS
    total = float(sum(getattr(cfg, f"w_{name}") * terms[name] for name in used))
    return RewardBreakdown(kind=cfg.kind, total=total, closest_distance_m=closest_distance(trace), **terms)
