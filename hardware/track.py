"""What the tracker's ball track says about how a throw met the head: the rim-hit evidence a real
cell has (the catch sensor says only caught or not).

A ball that strikes the rigid frame turns back out of the mouth; one that misses the head flies
on past it; one that enters the pocket is seen by the catch sensor. So, from the tracker's
detections (trial time, position) and the head pose by forward kinematics of the joint feedback
at each 75 Hz tick, around the track's closest approach to the head: the ball's speed along the
head's y axis (into the pocket) relative to the head, by a least-squares line through up to
``FIT_FRAMES`` detections before and after the approach. ``struck_head`` is True when the ball
came within ``CLOSE_DISTANCE_M`` (0.20 m, the frame's far corner plus a ball radius) of the head
origin approaching the mouth and left it moving back out, the catch sensor never having seen it:
a rim hit. False when it flew on (or the sensor saw it); None when the track cannot tell (too
few detections either side, as when the arm hides the ball near the head, or a turn farther
than that from the head). It uses only what a real cell records.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from harness.metrics import CLOSE_DISTANCE_M

FIT_FRAMES = 6  # detections either side of the closest approach (48 ms at 125 Hz)
FIT_WINDOW_S = 0.15  # ... taken within this of the approach
MIN_FRAMES = 2
TURNED_MPS = 0.5  # the normal speed that counts as moving in / out (tracker noise: ~0.05 m/s)


@dataclass(frozen=True)
class TrackAtHead:
    """The track around its closest approach to the head (see the module docstring)."""

    closest_m: float  # smallest detected ball-to-head-origin distance (nan: no detection)
    closest_t_s: float  # trial time of that detection
    approach_mps: float  # speed into the mouth before it (head y, relative to the head; nan: unknown)
    leave_mps: float  # the same after it (< 0: moving back out)
    struck_head: bool | None  # the rim-hit evidence (None: the track cannot tell)

    def as_record(self) -> dict:
        return {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in asdict(self).items()}


def _normal_speed(t: np.ndarray, rel: np.ndarray, axis: np.ndarray) -> float:
    """Least-squares slope (m/s) of ``rel`` (N, 3) projected on ``axis`` over ``t`` (N,)."""
    if len(t) < MIN_FRAMES:
        return float("nan")
    return float(np.polyfit(t - t.mean(), rel @ axis, 1)[0])


def track_at_head(det_t: np.ndarray, det_p: np.ndarray, tick_t: np.ndarray, head_p: np.ndarray,
                  head_y: np.ndarray, sensor_saw_ball: bool) -> TrackAtHead:
    """``det_t`` (N,) s and ``det_p`` (N, 3) m: the tracker's detections; ``tick_t`` (M,),
    ``head_p`` (M, 3), ``head_y`` (M, 3): the head origin and its y axis (into the pocket) by FK
    of the joint feedback at each tick; ``sensor_saw_ball``: the catch sensor fired in the trial."""
    det_t, det_p = np.asarray(det_t, float).reshape(-1), np.asarray(det_p, float).reshape(-1, 3)
    tick_t = np.asarray(tick_t, float).reshape(-1)
    keep = (det_t >= tick_t[0]) & (det_t <= tick_t[-1]) if len(tick_t) else np.zeros(len(det_t), bool)
    det_t, det_p = det_t[keep], det_p[keep]
    nan = float("nan")
    if len(det_t) == 0:
        return TrackAtHead(nan, nan, nan, nan, None)
    head_at = np.stack([np.interp(det_t, tick_t, head_p[:, k]) for k in range(3)], axis=1)
    rel = det_p - head_at
    dist = np.linalg.norm(rel, axis=1)
    i = int(np.argmin(dist))
    t_c = float(det_t[i])
    axis = np.array([np.interp(t_c, tick_t, head_y[:, k]) for k in range(3)])
    axis /= np.linalg.norm(axis)
    before = np.flatnonzero((det_t <= t_c) & (det_t >= t_c - FIT_WINDOW_S))[-FIT_FRAMES:]
    after = np.flatnonzero((det_t >= t_c) & (det_t <= t_c + FIT_WINDOW_S))[:FIT_FRAMES]
    v_in = _normal_speed(det_t[before], rel[before], axis)
    v_out = _normal_speed(det_t[after], rel[after], axis)
    if sensor_saw_ball:
        struck = False  # it reached the pocket: what happened there is the catch rule's
    elif not (np.isfinite(v_in) and np.isfinite(v_out)):
        struck = None
    elif v_in > TURNED_MPS and v_out < -TURNED_MPS:  # turned back: by the head if it was there
        struck = True if dist[i] <= CLOSE_DISTANCE_M else None
    else:
        struck = False  # flew on past the head
    return TrackAtHead(float(dist[i]), t_c, v_in, v_out, struck)
