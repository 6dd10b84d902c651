"""Perception: stereo measurement model + drag-aware Kalman filter -> ball estimate theta_o.

Three layers, pure core first (ARCHITECTURE.md, pattern 1):

* :class:`StereoCamera` -- the measurement model of a calibrated stereo rig (static parameters,
  randomness passed in). First-order stereo triangulation error: a disparity error moves the
  triangulated point along the viewing ray, an image-plane error moves it across, so in the rig
  frame (optical axis ``a``, depth ``Z = (p - rig) . a``)

      sigma_depth   = Z^2 sigma_d / (f b)    (parameters.md: 6.4 mm at 4 m)
      sigma_lateral = Z   sigma_d / f        (parameters.md: 1.6 mm at 4 m)

  and the noise is ``L xi`` with ``xi ~ N(0, I3)`` and columns of ``L``: ``(r / Z) sigma_depth``
  (along the ray r = p - rig, unit forward component), ``e_left sigma_lateral``,
  ``e_up sigma_lateral``. ``R = L L^T`` is exactly the covariance of the injected noise (the
  filter is told the truth about its sensor; dropouts and outliers are not in R). The same
  disparity sigma is used for the image-plane centroid noise, as in parameters.md.
  Dropouts and outliers are *not* the camera's business: :class:`Perception` injects them.

* :class:`BallKalmanFilter` -- a 6-state (p, v) EKF. Process model ``a = g - k |v| v`` with
  ``k = BallParams.drag_k`` (``filter_model="drag"``) or ``k = 0`` (``"ballistic"``); this is
  :func:`harness.ball.acceleration` with zero spin (perception cannot observe spin), written
  here on Python floats because ``acceleration`` costs ~60 us a call and the filter has a
  < 50 us budget per update; ``tests/test_perception.py`` holds the two equal. The mean is
  propagated with RK4 in sub-steps <= 1/rate_hz; the covariance with the first-order
  transition ``F = [[I, h I + h^2/2 J], [0, I + h J]]``, ``J = da/dv = -k(|v| I + v v^T/|v|)``,
  per sub-step. Process noise: continuous white acceleration with spectral density
  ``q = process_accel_sigma^2 / rate_hz`` (i.e. ``process_accel_sigma`` (m/s^2) is the std of
  a white acceleration held over one frame period, Bar-Shalom's DWNA reading, made
  rate-consistent across sub-steps and occlusion gaps), ``Q = q [[h^3/3, h^2/2], [h^2/2, h]]``.
  Initialisation: generalised least squares on the first ``init_frames`` measurements
  (constant-acceleration fit with the model acceleration at the finite-difference velocity),
  its covariance inflated by ``INIT_COV_INFLATION``; when the fit's chi^2 fails the gate, one
  more frame is taken and the best consistent leave-one-out subset starts the track (the frame
  left out counts as rejected), so an outlier can't seed the track. Mahalanobis gating: a measurement
  whose innovation ``y^T S^-1 y`` exceeds ``gate_chi2`` is rejected and counted; after
  ``max_rejects`` consecutive rejections the filter re-initialises from those measurements
  (the track was lost: bounce, catch, a wrong init). Out-of-order measurements: a measurement
  whose capture stamp is not newer than the last processed one is *dropped as stale* and
  counted (retrodiction is not worth it for one 8 ms frame); :class:`Perception` sorts each
  batch of newly available measurements by capture stamp before feeding them, so only a frame
  overtaken across two ``estimate`` calls is lost. The estimate is stamped at the latest fused
  measurement's capture time; the controller's :class:`harness.ball.Predictor` propagates it.

* :class:`Perception` -- the per-trial stateful shell the simulator backend drives: it receives
  the true ball state at each capture time plus an occlusion flag (the backend ray-casts from
  :meth:`StereoCamera.camera_positions`), injects dropouts/outliers, delays each measurement by
  the latency, and answers ``estimate(t_now)`` with what would be known at ``t_now``.
  ``perfect=True`` bypasses all of it (no noise, occlusion, dropout or latency): the truth of
  the latest capture at or before ``t_now``, zero covariance -- a debug switch for controllers.

Random numbers: every capture draws the same fixed set of variates (3 uniforms, 3 + 3 normals)
whatever happens to the frame, so configurations that differ in occlusion, dropout rate or
filter model see identical noise on the frames they share (paired comparisons).

Defaults (see :class:`PerceptionConfig`) come from parameters.md's Perception section; the
values marked *assumption* have no public figure: sweep them.
"""

from __future__ import annotations

import enum
import functools
import heapq
import math
from dataclasses import dataclass, fields

import numpy as np

from harness.ball import GRAVITY, BallParams
from harness.protocols import BallEstimate

_G_Z = float(GRAVITY[2])  # the filter's gravity (z component of harness.ball.GRAVITY)
INIT_COV_INFLATION = 4.0  # variance inflation of the least-squares initial covariance
_R_FLOOR_M2 = 1e-10  # (10 um)^2: keeps S invertible when noise_scale = 0
_EYE6 = np.eye(6)
_MIN_DEPTH_M = 0.1  # a ball nearer than this to the rig plane (or behind it) is out of view


# --------------------------------------------------------------------------------------------
# Config
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PerceptionConfig:
    """Hydra schema for the ``perception`` group (scalars only; tuples as x/y/z fields)."""

    perfect: bool = False  # debug: estimate = truth of the latest capture, zero cov, no latency
    rate_hz: float = 125.0  # stereo frame rate (parameters.md: ~125 Hz in related Google setups)
    latency_s: float = 0.006  # capture -> available: 5 ms processing (paper) + ~1 ms transport (assumption)
    latency_jitter_s: float = 0.0  # extra uniform [0, jitter] delay per frame (assumption; > 1/rate reorders)
    random_phase: bool = False  # True: the frame grid has a per-trial random phase w.r.t. release
    focal_px: float = 1250.0  # parameters.md
    baseline_m: float = 1.0  # parameters.md
    disparity_sigma_px: float = 0.5  # parameters.md (also used as the centroid noise)
    rig_x: float = -1.2  # m, stereo rig centre behind the robot (assumption: then the head and
    rig_y: float = 0.0  # m   arm occlude the last ~50-150 ms before the catch, parameters.md)
    rig_z: float = 1.9  # m   and above it (shoulder ~1.04 m), looking along +x at the thrower
    rig_pitch_deg: float = 12.0  # optical axis tilted down from +x, toward the mid-flight ball (assumption)
    dropout_prob: float = 0.02  # per frame, detector misses the ball (assumption)
    outlier_prob: float = 0.01  # per frame, detector locks onto something else (assumption)
    outlier_sigma_m: float = 0.2  # std of an outlier's offset from the ball (assumption)
    noise_scale: float = 1.0  # multiplies all noise (0: exact measurements, still latency/dropouts)
    process_accel_sigma: float = 0.3  # m/s^2, unmodelled accel. (Magnus ~0.1 at 10 Hz spin + C_D error; swept)
    gate_chi2: float = 16.27  # chi^2(3) 99.9 % quantile: Mahalanobis gate
    filter_model: str = "drag"  # "drag" (a = g - k|v|v, k from BallParams) | "ballistic" (k = 0)
    init_frames: int = 3  # measurements in the least-squares initialisation
    max_rejects: int = 5  # consecutive gated measurements before the track is re-initialised

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Raise ValueError naming ``perception.<field>`` and its allowed range."""
        ranges: dict[str, tuple[float, float, bool]] = {
            # name: (lo, hi, lo_open)
            "rate_hz": (0.0, 10_000.0, True),
            "latency_s": (0.0, 1.0, False),
            "latency_jitter_s": (0.0, 1.0, False),
            "focal_px": (0.0, 1e6, True),
            "baseline_m": (0.0, 10.0, True),
            "disparity_sigma_px": (0.0, 100.0, False),
            "rig_x": (-100.0, 100.0, False),
            "rig_y": (-100.0, 100.0, False),
            "rig_z": (-100.0, 100.0, False),
            "rig_pitch_deg": (-89.0, 89.0, False),
            "dropout_prob": (0.0, 1.0, False),
            "outlier_prob": (0.0, 1.0, False),
            "outlier_sigma_m": (0.0, 100.0, False),
            "noise_scale": (0.0, 1000.0, False),
            "process_accel_sigma": (0.0, 1000.0, True),
            "gate_chi2": (0.0, 1e12, True),
            "init_frames": (2, 50, False),
            "max_rejects": (1, 100_000, False),
        }
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ("perfect", "random_phase"):
                if not isinstance(value, bool):
                    raise ValueError(f"perception.{f.name} must be a bool, got {value!r}")
                continue
            if f.name == "filter_model":
                if value not in ("drag", "ballistic"):
                    raise ValueError(
                        f"perception.filter_model must be 'drag' or 'ballistic', got {value!r}"
                    )
                continue
            lo, hi, lo_open = ranges[f.name]
            integral = f.name in ("init_frames", "max_rejects")
            ok_type = (
                isinstance(value, int) and not isinstance(value, bool)
                if integral
                else isinstance(value, (int, float)) and not isinstance(value, bool)
            )
            lo_s = "(" if lo_open else "["
            if not ok_type or not math.isfinite(value) or not (
                (lo < value if lo_open else lo <= value) and value <= hi
            ):
                kind = "an integer" if integral else "a number"
                raise ValueError(
                    f"perception.{f.name} must be {kind} in {lo_s}{lo}, {hi}], got {value!r}"
                )


# --------------------------------------------------------------------------------------------
# Measurement model
# --------------------------------------------------------------------------------------------


class StereoCamera:
    """First-order stereo triangulation noise model of a rig looking along +x, pitched down.

    Rig frame axes (world): ``axis`` (optical, forward), ``left`` (+y, the baseline direction),
    ``up``. Static parameters only; ``measure`` takes the generator.
    """

    def __init__(
        self,
        position: np.ndarray,
        pitch_deg: float,
        focal_px: float,
        baseline_m: float,
        disparity_sigma_px: float,
        noise_scale: float = 1.0,
    ) -> None:
        self.position = np.asarray(position, dtype=float).reshape(3)
        c, s = math.cos(math.radians(pitch_deg)), math.sin(math.radians(pitch_deg))
        self.axis = np.array([c, 0.0, -s])  # pitched down by pitch_deg
        self.left = np.array([0.0, 1.0, 0.0])
        self.up = np.array([s, 0.0, c])
        self.focal_px = float(focal_px)
        self.baseline_m = float(baseline_m)
        self.sigma_px = float(disparity_sigma_px) * float(noise_scale)

    @classmethod
    def from_config(cls, cfg: PerceptionConfig) -> StereoCamera:
        return cls(
            np.array([cfg.rig_x, cfg.rig_y, cfg.rig_z]),
            cfg.rig_pitch_deg,
            cfg.focal_px,
            cfg.baseline_m,
            cfg.disparity_sigma_px,
            cfg.noise_scale,
        )

    def camera_positions(self) -> np.ndarray:
        """(2, 3) optical centres (left camera first): rig +- baseline/2 along the rig's y."""
        h = 0.5 * self.baseline_m * self.left
        return np.stack([self.position + h, self.position - h])

    def depth(self, p: np.ndarray) -> float:
        """Depth Z (m) of world point ``p`` along the optical axis."""
        return float((np.asarray(p, dtype=float) - self.position) @ self.axis)

    def in_view(self, p: np.ndarray) -> bool:
        """In front of the rig (no field-of-view limit is modelled)."""
        return self.depth(p) > _MIN_DEPTH_M

    def noise_factor(self, p: np.ndarray) -> np.ndarray:
        """(3, 3) ``L`` with noise = ``L @ xi``, ``xi ~ N(0, I3)``; ``R = L L^T``. Needs in_view."""
        r = np.asarray(p, dtype=float) - self.position
        z = float(r @ self.axis)
        sig_lat = z * self.sigma_px / self.focal_px
        sig_depth = z * z * self.sigma_px / (self.focal_px * self.baseline_m)
        lmat = np.empty((3, 3))
        lmat[:, 0] = r * (sig_depth / z)
        lmat[:, 1] = self.left * sig_lat
        lmat[:, 2] = self.up * sig_lat
        return lmat

    def covariance(self, p: np.ndarray) -> np.ndarray:
        """(3, 3) measurement covariance R at world point ``p``."""
        lmat = self.noise_factor(p)
        return lmat @ lmat.T

    def measure(self, p_true: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Noisy triangulated position (3,) and its covariance R (3, 3). Draws 3 normals.

        Dropouts, outliers and occlusion are handled by :class:`Perception`, not here.
        """
        xi = rng.standard_normal(3)
        lmat = self.noise_factor(p_true)
        return np.asarray(p_true, dtype=float) + lmat @ xi, lmat @ lmat.T


# --------------------------------------------------------------------------------------------
# Process model (pure) and the EKF
# --------------------------------------------------------------------------------------------


def drag_acceleration(v: np.ndarray, k: float) -> np.ndarray:
    """Filter process model a = g - k |v| v (m/s^2), shape (..., 3). k = 0: ballistic."""
    v = np.asarray(v, dtype=float)
    return GRAVITY - k * np.linalg.norm(v, axis=-1, keepdims=True) * v


def drag_jacobian(v: np.ndarray, k: float) -> np.ndarray:
    """da/dv = -k (|v| I + v v^T / |v|), (3, 3)."""
    v = np.asarray(v, dtype=float)
    s = float(np.linalg.norm(v))
    if s < 1e-12 or k == 0.0:
        return np.zeros((3, 3))
    return -k * (s * np.eye(3) + np.outer(v, v) / s)


def _rk4_drag(
    px: float, py: float, pz: float, vx: float, vy: float, vz: float, h: float, k: float
) -> tuple[float, float, float, float, float, float]:
    """One RK4 step of p' = v, v' = g - k|v|v on floats (the hot path: ~3 us)."""
    s = math.sqrt(vx * vx + vy * vy + vz * vz)
    a1x, a1y, a1z = -k * s * vx, -k * s * vy, _G_Z - k * s * vz
    hh = 0.5 * h
    ux, uy, uz = vx + hh * a1x, vy + hh * a1y, vz + hh * a1z
    s = math.sqrt(ux * ux + uy * uy + uz * uz)
    a2x, a2y, a2z = -k * s * ux, -k * s * uy, _G_Z - k * s * uz
    wx, wy, wz = vx + hh * a2x, vy + hh * a2y, vz + hh * a2z
    s = math.sqrt(wx * wx + wy * wy + wz * wz)
    a3x, a3y, a3z = -k * s * wx, -k * s * wy, _G_Z - k * s * wz
    ex, ey, ez = vx + h * a3x, vy + h * a3y, vz + h * a3z
    s = math.sqrt(ex * ex + ey * ey + ez * ez)
    a4x, a4y, a4z = -k * s * ex, -k * s * ey, _G_Z - k * s * ez
    h6 = h / 6.0
    return (
        px + h6 * (vx + 2.0 * ux + 2.0 * wx + ex),
        py + h6 * (vy + 2.0 * uy + 2.0 * wy + ey),
        pz + h6 * (vz + 2.0 * uz + 2.0 * wz + ez),
        vx + h6 * (a1x + 2.0 * a2x + 2.0 * a3x + a4x),
        vy + h6 * (a1y + 2.0 * a2y + 2.0 * a3y + a4y),
        vz + h6 * (a1z + 2.0 * a2z + 2.0 * a3z + a4z),
    )


@functools.lru_cache(maxsize=64)
def _process_noise(q: float, h: float) -> np.ndarray:
    """Q of a continuous white acceleration (spectral density q) over one sub-step h."""
    qm = np.zeros((6, 6))
    idx = np.arange(3)
    qm[idx, idx] = q * h**3 / 3.0
    qm[idx, idx + 3] = qm[idx + 3, idx] = q * h * h / 2.0
    qm[idx + 3, idx + 3] = q * h
    qm.setflags(write=False)
    return qm


def _transition(vx: float, vy: float, vz: float, h: float, k: float) -> np.ndarray:
    """First-order F = [[I, h I + h^2/2 J], [0, I + h J]] at velocity v (J = drag_jacobian)."""
    s = math.sqrt(vx * vx + vy * vy + vz * vz)
    if k == 0.0 or s < 1e-12:
        f = _EYE6.copy()
        f[0, 3] = f[1, 4] = f[2, 5] = h
        return f
    c = -k / s
    d = -k * s
    jxx, jyy, jzz = d + c * vx * vx, d + c * vy * vy, d + c * vz * vz
    jxy, jxz, jyz = c * vx * vy, c * vx * vz, c * vy * vz
    b = 0.5 * h * h
    # fmt: off
    return np.array([
        1.0, 0.0, 0.0, h + b * jxx, b * jxy, b * jxz,
        0.0, 1.0, 0.0, b * jxy, h + b * jyy, b * jyz,
        0.0, 0.0, 1.0, b * jxz, b * jyz, h + b * jzz,
        0.0, 0.0, 0.0, 1.0 + h * jxx, h * jxy, h * jxz,
        0.0, 0.0, 0.0, h * jxy, 1.0 + h * jyy, h * jyz,
        0.0, 0.0, 0.0, h * jxz, h * jyz, 1.0 + h * jzz,
    ]).reshape(6, 6)
    # fmt: on


def propagate(
    x: np.ndarray, cov: np.ndarray, dt: float, k: float, q: float, max_dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """Pure EKF prediction of state (6,) and covariance (6, 6) over ``dt`` >= 0 seconds.

    RK4 mean and first-order covariance (Jacobian at the sub-step's start) per sub-step
    (<= ``max_dt``); white-acceleration process noise of spectral density ``q`` (m^2/s^3).
    """
    if dt <= 0.0:
        return x.copy(), cov.copy()
    n = max(1, int(math.ceil(dt / max_dt - 1e-9)))
    h = dt / n
    qm = _process_noise(q, round(h, 12))
    px, py, pz, vx, vy, vz = x.tolist()
    p = cov
    for _ in range(n):
        f = _transition(vx, vy, vz, h, k)
        p = f @ p @ f.T + qm
        px, py, pz, vx, vy, vz = _rk4_drag(px, py, pz, vx, vy, vz, h, k)
    return np.array([px, py, pz, vx, vy, vz]), p


def _inv3(a: np.ndarray) -> np.ndarray:
    """Closed-form inverse of a symmetric positive-definite 3x3 (cheaper than np.linalg.inv)."""
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = a.tolist()
    c00 = a11 * a22 - a12 * a21
    c01 = a02 * a21 - a01 * a22
    c02 = a01 * a12 - a02 * a11
    det = a00 * c00 + a10 * c01 + a20 * c02
    if not det > 0.0:
        return np.linalg.pinv(a)
    inv = 1.0 / det
    return np.array(
        [
            [c00 * inv, c01 * inv, c02 * inv],
            [(a12 * a20 - a10 * a22) * inv, (a00 * a22 - a02 * a20) * inv, (a02 * a10 - a00 * a12) * inv],
            [(a10 * a21 - a11 * a20) * inv, (a01 * a20 - a00 * a21) * inv, (a00 * a11 - a01 * a10) * inv],
        ]
    )


class Fusion(str, enum.Enum):
    """What :meth:`BallKalmanFilter.update` did with a measurement."""

    BUFFERED = "buffered"  # kept for the initialisation fit (no track yet)
    INITIALISED = "initialised"  # the initialisation fit succeeded with this measurement
    ACCEPTED = "accepted"  # fused by the EKF update
    REJECTED = "rejected"  # failed the Mahalanobis gate
    REINITIALISED = "reinitialised"  # max_rejects consecutive rejections: new track from them
    STALE = "stale"  # capture stamp not newer than the last processed one: dropped



class BallKalmanFilter:
    """6-state (p, v) EKF with a drag-aware process model, gating and LS initialisation."""

    def __init__(
        self,
        ball: BallParams,
        model: str = "drag",
        process_accel_sigma: float = 0.3,
        gate_chi2: float = 16.27,
        init_frames: int = 3,
        max_rejects: int = 5,
        frame_period_s: float = 1.0 / 125.0,
    ) -> None:
        if model not in ("drag", "ballistic"):
            raise ValueError(f"perception.filter_model must be 'drag' or 'ballistic', got {model!r}")
        self.model = model
        self.k = ball.drag_k if model == "drag" else 0.0
        self.q = process_accel_sigma**2 * frame_period_s  # spectral density, m^2/s^3
        self.gate_chi2 = float(gate_chi2)
        self.init_frames = int(init_frames)
        self.max_rejects = int(max_rejects)
        self.max_dt = float(frame_period_s)
        self.reset()

    @classmethod
    def from_config(cls, cfg: PerceptionConfig, ball: BallParams) -> BallKalmanFilter:
        return cls(
            ball,
            cfg.filter_model,
            cfg.process_accel_sigma,
            cfg.gate_chi2,
            cfg.init_frames,
            cfg.max_rejects,
            1.0 / cfg.rate_hz,
        )

    def reset(self) -> None:
        self.x: np.ndarray | None = None
        self.P: np.ndarray | None = None
        self.stamp = -math.inf  # capture stamp of the state
        self.last_stamp = -math.inf  # latest processed capture stamp (fused, buffered or gated)
        self._buffer: list[tuple[float, np.ndarray, np.ndarray]] = []
        self._rejects: list[tuple[float, np.ndarray, np.ndarray]] = []
        self.n_fused = 0  # measurements in the current track
        self.n_fused_total = 0  # measurements used over all tracks since reset
        self.n_rejected = 0
        self.rejected_stamps: list[float] = []  # capture stamps of gated measurements
        self.n_stale = 0
        self.n_reinit = 0

    @property
    def initialised(self) -> bool:
        return self.x is not None

    # -- initialisation -----------------------------------------------------------------------

    def _fit(self, meas: list[tuple[float, np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray, float]:
        """GLS constant-acceleration fit at the newest stamp: (x (6,), cov (6, 6), chi^2)."""
        t_ref = meas[-1][0]
        t0, z0, _ = meas[0]
        v_rough = (meas[-1][1] - z0) / (t_ref - t0)
        acc = drag_acceleration(v_rough, self.k)
        nmat = np.zeros((6, 6))
        bvec = np.zeros(6)
        rows = []
        for t, z, r in meas:
            tau = t - t_ref
            h = np.hstack([np.eye(3), tau * np.eye(3)])
            w = _inv3(r + _R_FLOOR_M2 * np.eye(3))
            y = z - 0.5 * acc * tau * tau
            nmat += h.T @ w @ h
            bvec += h.T @ w @ y
            rows.append((h, w, y))
        cov = np.linalg.inv(nmat)
        x = cov @ bvec
        chi2 = float(sum((y - h @ x) @ w @ (y - h @ x) for h, w, y in rows))
        return x, 0.5 * (cov + cov.T), chi2

    def _chi2_ok(self, chi2: float, n: int) -> bool:
        """Fit consistency: chi^2 with 3n - 6 dof against the gate scaled from its 3 dof."""
        return chi2 <= self.gate_chi2 * max(1, 3 * n - 6) / 3.0

    def _start_track(self, meas: list, x: np.ndarray, cov: np.ndarray) -> None:
        self.x, self.P = x, cov * INIT_COV_INFLATION
        self.stamp = meas[-1][0]
        self.n_fused = len(meas)
        self.n_fused_total += len(meas)
        self._buffer = []
        self._rejects = []

    def _try_init(self) -> bool:
        """Start a track from the buffer if a consistent fit exists.

        ``init_frames`` frames: fit them; on failure wait for one more. ``init_frames + 1``
        frames: fit all, else every leave-one-out subset; the best consistent subset starts the
        track and the frame it leaves out is rejected (counted, stamped); if none is consistent
        the oldest frame is dropped and the filter waits for the next one.
        """
        buf, n0 = self._buffer, self.init_frames
        if len(buf) < n0:
            return False
        x, cov, chi2 = self._fit(buf)
        if self._chi2_ok(chi2, len(buf)):
            self._start_track(buf, x, cov)
            return True
        if len(buf) == n0:
            return False
        best = None
        for i in range(len(buf)):
            sub = buf[:i] + buf[i + 1 :]
            x, cov, chi2 = self._fit(sub)
            if self._chi2_ok(chi2, len(sub)) and (best is None or chi2 < best[0]):
                best = (chi2, i, sub, x, cov)
        if best is None:
            buf.pop(0)  # no consistent subset (two bad frames?): drop the oldest and wait
            return False
        _, i, sub, x, cov = best
        self.n_rejected += 1
        self.rejected_stamps.append(buf[i][0])
        self._start_track(sub, x, cov)
        return True

    # -- the update ---------------------------------------------------------------------------

    def update(self, stamp: float, z: np.ndarray, r: np.ndarray) -> Fusion:
        """Process one measurement: position ``z`` (3,) with covariance ``r`` (3, 3) at ``stamp``."""
        if stamp <= self.last_stamp:
            self.n_stale += 1
            return Fusion.STALE
        self.last_stamp = stamp
        if self.x is None:
            self._buffer.append((stamp, z, r))
            return Fusion.INITIALISED if self._try_init() else Fusion.BUFFERED
        x, p = propagate(self.x, self.P, stamp - self.stamp, self.k, self.q, self.max_dt)
        s = p[:3, :3] + r
        s[0, 0] += _R_FLOOR_M2
        s[1, 1] += _R_FLOOR_M2
        s[2, 2] += _R_FLOOR_M2
        s_inv = _inv3(s)
        y = z - x[:3]
        d2 = float(s_inv.dot(y).dot(y))
        if d2 > self.gate_chi2:
            self.n_rejected += 1
            self.rejected_stamps.append(stamp)
            self._rejects.append((stamp, z, r))
            if len(self._rejects) >= self.max_rejects:
                self.n_reinit += 1
                self.x = self.P = None
                self._buffer = self._rejects[-self.init_frames :]
                self._rejects = []
                self.n_fused = 0
                if self._try_init():
                    return Fusion.REINITIALISED
            return Fusion.REJECTED
        self._rejects = []
        kg = p[:, :3] @ s_inv  # (6, 3)
        ikh = _EYE6.copy()
        ikh[:, :3] -= kg
        self.x = x + kg @ y
        self.P = ikh @ p @ ikh.T + kg @ (s - p[:3, :3]) @ kg.T  # Joseph form
        self.stamp = stamp
        self.n_fused += 1
        self.n_fused_total += 1
        return Fusion.ACCEPTED

    def estimate(self) -> BallEstimate | None:
        """The state at the latest fused measurement's capture stamp; None before initialisation."""
        if self.x is None:
            return None
        pos, vel, cov = self.x[:3].copy(), self.x[3:].copy(), self.P.copy()
        for a in (pos, vel, cov):
            a.setflags(write=False)  # Perception hands the same estimate to several readers
        return BallEstimate(
            stamp=self.stamp, position=pos, velocity=vel, covariance=cov, n_measurements=self.n_fused
        )


# --------------------------------------------------------------------------------------------
# The per-trial shell
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PerceptionStats:
    """Per-trial perception counters (what a trial record stores)."""

    frames: int  # capture calls
    occluded: int  # a camera ray was blocked (backend's ray cast)
    out_of_view: int  # ball behind / too near the rig plane
    dropped: int  # detector dropouts
    outliers_injected: int  # measurements replaced by an outlier (sim only)
    gated: int  # measurements rejected by the Mahalanobis gate (all causes)
    outliers_rejected: int  # gated measurements that were injected outliers (sim only)
    stale: int  # arrived after a newer frame had been processed: dropped
    fused: int  # measurements used by the filter (initialisation + updates)
    reinits: int  # track re-initialisations after max_rejects consecutive gated frames


class Perception:
    """Stateful per-trial perception: the simulator backend drives ``capture``; the loop asks
    ``estimate(t_now)`` at each control tick.

    The backend should call ``capture`` only while the ball is in flight (t > 0); frames of a
    ball at rest in the thrower would seed a wrong track (recovered by re-initialisation after
    ``max_rejects`` frames).
    """

    def __init__(self, cfg: PerceptionConfig, ball: BallParams) -> None:
        self.cfg = cfg
        self.ball = ball
        self.camera = StereoCamera.from_config(cfg)
        self.filter = BallKalmanFilter.from_config(cfg, ball)
        self._noise_on = cfg.noise_scale > 0.0
        self.reset(np.random.default_rng(0))

    def reset(self, rng: np.random.Generator) -> None:
        """Start a trial: clear the track and counters; ``rng`` supplies all of its randomness."""
        self.rng = rng
        self.phase_s = float(rng.uniform(0.0, 1.0 / self.cfg.rate_hz)) if self.cfg.random_phase else 0.0
        self.filter.reset()
        self._pending: list[tuple[float, float, int, np.ndarray, np.ndarray]] = []  # (avail, t, seq, z, R)
        self._seq = 0
        self._truth: tuple[float, np.ndarray, np.ndarray] | None = None  # perfect mode
        self._perfect_buffer: list[tuple[float, np.ndarray, np.ndarray]] = []
        self._cached: BallEstimate | None = None
        self._dirty = False
        self.frames = 0
        self.occluded = 0
        self.out_of_view = 0
        self.dropped = 0
        self.outliers_injected = 0
        self._outlier_stamps: set[float] = set()

    def camera_positions(self) -> np.ndarray:
        """(2, 3) optical centres for the backend's occlusion ray casts."""
        return self.camera.camera_positions()

    def frame_times(self, t_start: float, t_end: float) -> np.ndarray:
        """Capture times in (t_start, t_end] on the frame grid ``phase + n / rate_hz``."""
        rate = self.cfg.rate_hz
        n0 = math.floor((t_start - self.phase_s) * rate + 1e-9) + 1
        n1 = math.floor((t_end - self.phase_s) * rate + 1e-9)
        if n1 < n0:
            return np.empty(0)
        return self.phase_s + np.arange(n0, n1 + 1) / rate

    def capture(self, t: float, p_true: np.ndarray, v_true: np.ndarray, occluded: bool) -> None:
        """A frame captured at ``t`` of the true ball; available at ``t + latency``."""
        self.frames += 1
        if self.cfg.perfect:
            self._perfect_buffer.append(
                (float(t), np.array(p_true, dtype=float), np.array(v_true, dtype=float))
            )
            return
        cfg = self.cfg
        u = self.rng.random(3)  # dropout, outlier, latency jitter
        xi_out = self.rng.standard_normal(3)
        if occluded:
            self.rng.standard_normal(3)  # keep the stream aligned across configurations
            self.occluded += 1
            return
        if not self.camera.in_view(p_true):
            self.rng.standard_normal(3)
            self.out_of_view += 1
            return
        z, r = self.camera.measure(p_true, self.rng)
        if u[0] < cfg.dropout_prob:
            self.dropped += 1
            return
        is_outlier = bool(u[1] < cfg.outlier_prob)
        if is_outlier:
            z = z + (cfg.outlier_sigma_m * cfg.noise_scale) * xi_out
            self.outliers_injected += 1
            self._outlier_stamps.add(float(t))
        avail = float(t) + cfg.latency_s + cfg.latency_jitter_s * float(u[2])
        heapq.heappush(self._pending, (avail, float(t), self._seq, z, r))
        self._seq += 1

    def estimate(self, t_now: float) -> BallEstimate | None:
        """Fuse every measurement available by ``t_now``; the estimate, or None (no track yet)."""
        if self.cfg.perfect:
            return self._perfect_estimate(t_now)
        pending = self._pending
        if pending and pending[0][0] <= t_now + 1e-12:
            batch = []
            while pending and pending[0][0] <= t_now + 1e-12:
                batch.append(heapq.heappop(pending))
            batch.sort(key=lambda m: m[1])  # capture-time order
            update = self.filter.update
            for _, stamp, _, z, r in batch:
                update(stamp, z, r)
            self._dirty = True
        if self._dirty:
            self._cached = self.filter.estimate()
            self._dirty = False
        return self._cached

    def _perfect_estimate(self, t_now: float) -> BallEstimate | None:
        buf = self._perfect_buffer
        i = 0
        while i < len(buf) and buf[i][0] <= t_now + 1e-12:
            i += 1
        if i:
            self._truth = buf[i - 1]
            del buf[:i]
        if self._truth is None:
            return None
        t, p, v = self._truth
        return BallEstimate(
            stamp=t,
            position=p.copy(),
            velocity=v.copy(),
            covariance=np.zeros((6, 6)),
            n_measurements=self.frames - len(buf),
        )

    def stats(self) -> PerceptionStats:
        f = self.filter
        return PerceptionStats(
            frames=self.frames,
            occluded=self.occluded,
            out_of_view=self.out_of_view,
            dropped=self.dropped,
            outliers_injected=self.outliers_injected,
            gated=f.n_rejected,
            outliers_rejected=sum(s in self._outlier_stamps for s in f.rejected_stamps),
            stale=f.n_stale,
            fused=f.n_fused_total,
            reinits=f.n_reinit,
        )
