"""Ball state estimation: a drag-aware EKF with chi^2 gating, fed :class:`Measurement` s.

The framework's estimator: it takes 3-D ball positions with their covariance from *anything*
(the simulated stereo rig in :mod:`sim.stereo`, a real tracker in ``hardware/``) and answers
the ball estimate theta_o (:class:`harness.protocols.BallEstimate`) the controllers use.

* :class:`Measurement` -- one observation: capture ``stamp`` (s, the backend's clock),
  position ``z`` (3,) m world, covariance ``R`` (3, 3) m^2.
* :class:`BallKalmanFilter` -- a 6-state (p, v) EKF. Process model ``a = g - k |v| v`` with
  ``k = BallParams.drag_k`` (``model="drag"``) or ``k = 0`` (``"ballistic"``); this is
  :func:`harness.ball.acceleration` with zero spin (a position sensor cannot observe spin),
  written here on Python floats because ``acceleration`` costs ~60 us a call and the filter has
  a < 50 us budget per update; ``tests/test_perception.py`` holds the two equal. The mean is
  propagated with RK4 in sub-steps <= the frame period; the covariance with the first-order
  transition ``F = [[I, h I + h^2/2 J], [0, I + h J]]``, ``J = da/dv = -k(|v| I + v v^T/|v|)``,
  per sub-step. Process noise: continuous white acceleration with spectral density
  ``q = process_accel_sigma^2 * frame_period_s`` (i.e. ``process_accel_sigma`` (m/s^2) is the
  std of a white acceleration held over one frame period, Bar-Shalom's DWNA reading, made
  rate-consistent across sub-steps and occlusion gaps), ``Q = q [[h^3/3, h^2/2], [h^2/2, h]]``.
  Initialisation: generalised least squares on the first ``init_frames`` measurements
  (constant-acceleration fit with the model acceleration at the finite-difference velocity),
  its covariance inflated by ``INIT_COV_INFLATION``; when the fit's chi^2 fails the gate, one
  more frame is taken and the best consistent leave-one-out subset starts the track (the frame
  left out counts as rejected), so an outlier can't seed the track. Mahalanobis gating: a
  measurement whose innovation ``y^T S^-1 y`` exceeds ``gate_chi2`` is rejected and counted;
  after ``max_rejects`` consecutive rejections the filter re-initialises from those
  measurements (the track was lost: bounce, catch, a wrong init). Out-of-order measurements: a
  measurement whose capture stamp is not newer than the last processed one is *dropped as stale*
  and counted (retrodiction is not worth it for one 8 ms frame); a source that delivers batches
  should sort each batch by capture stamp. Measurement noise: a source reports ``R`` with each
  measurement (a real tracker its own calibrated figure); for a stereo rig that reports none
  (the simulated one) R comes from the estimator's own :class:`StereoNoiseModel`
  (``FilterConfig.stereo_noise``), evaluated at the measured position -- never from the noise
  a simulator draws. The estimate is stamped at the latest fused
  measurement's capture time; the controller's :class:`harness.ball.Predictor` propagates it.
"""

from __future__ import annotations

import enum
import functools
import math
from dataclasses import dataclass

import numpy as np
from numba import config as numba_config, njit, types

from harness.ball import GRAVITY, BallParams
from harness.protocols import BallEstimate

_G_Z = float(GRAVITY[2])  # the filter's gravity (z component of harness.ball.GRAVITY)
INIT_COV_INFLATION = 4.0  # variance inflation of the least-squares initial covariance
_R_FLOOR_M2 = 1e-10  # (10 um)^2: keeps S invertible when a source reports R = 0
_EYE6 = np.eye(6)
_EYE3 = np.eye(3)
_ZERO6 = np.zeros((6, 6))  # the process noise of no time
_ZERO6.setflags(write=False)  # (read-only, as _process_noise's: the kernels' one signature)
FILTER_MODELS = ("drag", "ballistic")


@dataclass(frozen=True)
class Measurement:
    """One ball position measurement: capture ``stamp`` (s), ``z`` (3,) m world, ``R`` (3, 3) m^2."""

    stamp: float
    z: np.ndarray
    R: np.ndarray

    def __post_init__(self) -> None:
        if np.shape(self.z) != (3,) or np.shape(self.R) != (3, 3):
            raise ValueError(f"measurement z must be (3,) and R (3, 3), got {np.shape(self.z)} and {np.shape(self.R)}")
        if not math.isfinite(self.stamp):
            raise ValueError(f"measurement stamp must be finite, got {self.stamp}")


# --------------------------------------------------------------------------------------------
# Process model (pure)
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


@njit(cache=True)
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


@njit(cache=True)
def _transition(vx: float, vy: float, vz: float, h: float, k: float) -> np.ndarray:
    """First-order F = [[I, h I + h^2/2 J], [0, I + h J]] at velocity v (J = drag_jacobian)."""
    s = math.sqrt(vx * vx + vy * vy + vz * vz)
    f = np.eye(6)
    if k == 0.0 or s < 1e-12:
        f[0, 3] = f[1, 4] = f[2, 5] = h
        return f
    c = -k / s
    d = -k * s
    jxx, jyy, jzz = d + c * vx * vx, d + c * vy * vy, d + c * vz * vz
    jxy, jxz, jyz = c * vx * vy, c * vx * vz, c * vy * vz
    b = 0.5 * h * h
    f[0, 3], f[0, 4], f[0, 5] = h + b * jxx, b * jxy, b * jxz
    f[1, 3], f[1, 4], f[1, 5] = b * jxy, h + b * jyy, b * jyz
    f[2, 3], f[2, 4], f[2, 5] = b * jxz, b * jyz, h + b * jzz
    f[3, 3], f[3, 4], f[3, 5] = 1.0 + h * jxx, h * jxy, h * jxz
    f[4, 3], f[4, 4], f[4, 5] = h * jxy, 1.0 + h * jyy, h * jyz
    f[5, 3], f[5, 4], f[5, 5] = h * jxz, h * jyz, 1.0 + h * jzz
    return f


@njit(cache=True)
def _propagate_steps(x: np.ndarray, cov: np.ndarray, n: int, h: float, k: float, qm: np.ndarray):
    """``n`` sub-steps of ``h`` s of :func:`propagate` (its arithmetic, compiled: the matrix
    products are the same BLAS calls numpy makes, tests/test_estimation_compiled.py)."""
    px, py, pz, vx, vy, vz = x[0], x[1], x[2], x[3], x[4], x[5]
    p = cov
    for _ in range(n):
        f = _transition(vx, vy, vz, h, k)
        p = f @ p @ f.T + qm
        px, py, pz, vx, vy, vz = _rk4_drag(px, py, pz, vx, vy, vz, h, k)
    out = np.empty(6)
    out[0], out[1], out[2], out[3], out[4], out[5] = px, py, pz, vx, vy, vz
    return out, p


def propagate(
    x: np.ndarray, cov: np.ndarray, dt: float, k: float, q: float, max_dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """Pure EKF prediction of state (6,) and covariance (6, 6) over ``dt`` >= 0 seconds.

    RK4 mean and first-order covariance (Jacobian at the sub-step's start) per sub-step
    (<= ``max_dt``); white-acceleration process noise of spectral density ``q`` (m^2/s^3).
    """
    if dt <= 0.0:
        return x.copy(), cov.copy()
    n, h, qm = _substeps(dt, max_dt, q)
    return _propagate_steps(np.asarray(x, dtype=float), np.asarray(cov, dtype=float), n, h, float(k), qm)


def _substeps(dt: float, max_dt: float, q: float) -> tuple[int, float, np.ndarray]:
    """The prediction over ``dt`` > 0 s as :func:`propagate` steps it: ``n`` equal sub-steps of
    ``h`` <= ``max_dt`` s and the process noise (6, 6) of one (cached per sub-step length)."""
    n = max(1, int(math.ceil(dt / max_dt - 1e-9)))
    h = dt / n
    return n, h, _process_noise(q, round(h, 12))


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


@njit(cache=True)
def _inv3_kernel(a: np.ndarray):
    """:func:`_inv3`'s closed form, compiled: (inverse (3, 3), True), or (a, False) when the
    determinant is not positive (the caller takes the pseudo-inverse)."""
    a00, a01, a02 = a[0, 0], a[0, 1], a[0, 2]
    a10, a11, a12 = a[1, 0], a[1, 1], a[1, 2]
    a20, a21, a22 = a[2, 0], a[2, 1], a[2, 2]
    c00 = a11 * a22 - a12 * a21
    c01 = a02 * a21 - a01 * a22
    c02 = a01 * a12 - a02 * a11
    det = a00 * c00 + a10 * c01 + a20 * c02
    if not det > 0.0:
        return a, False
    inv = 1.0 / det
    out = np.empty((3, 3))
    out[0, 0], out[0, 1], out[0, 2] = c00 * inv, c01 * inv, c02 * inv
    out[1, 0], out[1, 1], out[1, 2] = ((a12 * a20 - a10 * a22) * inv, (a00 * a22 - a02 * a20) * inv,
                                       (a02 * a10 - a00 * a12) * inv)
    out[2, 0], out[2, 1], out[2, 2] = ((a10 * a21 - a11 * a20) * inv, (a01 * a20 - a00 * a21) * inv,
                                       (a00 * a11 - a01 * a10) * inv)
    return out, True


@njit(cache=True)
def _innovation(x: np.ndarray, p: np.ndarray, z: np.ndarray, r: np.ndarray, floor: float):
    """The update's innovation: S = P_pp + R + floor I (3, 3), S^-1 (or S when not invertible
    in closed form: ``ok`` False), y = z - x_p (3,) and d^2 = y^T S^-1 y."""
    s = p[:3, :3] + r
    s[0, 0] += floor
    s[1, 1] += floor
    s[2, 2] += floor
    s_inv, ok = _inv3_kernel(s)
    y = z - x[:3]
    d2 = np.dot(np.dot(s_inv, y), y) if ok else 0.0
    return s, s_inv, ok, y, d2


@njit(cache=True)
def _fuse(x: np.ndarray, p: np.ndarray, s: np.ndarray, s_inv: np.ndarray, y: np.ndarray):
    """The accepted update: x + K y (6,) and the Joseph-form covariance (6, 6), K = P_:p S^-1."""
    kg = np.ascontiguousarray(p[:, :3]) @ s_inv  # (6, 3)
    ikh = np.eye(6)
    ikh[:, :3] -= kg
    return x + kg @ y, ikh @ p @ ikh.T + kg @ (s - p[:3, :3]) @ kg.T


_ACCEPTED, _REJECTED, _NOT_INVERTIBLE = 0, 1, 2  # _predict_update's verdicts


@njit(cache=True)
def _predict_update(x: np.ndarray, cov: np.ndarray, n: int, h: float, k: float, qm: np.ndarray, z: np.ndarray,
                    r: np.ndarray, floor: float, gate: float):
    """One measurement's EKF step in one compiled call: :func:`_propagate_steps` (``n`` sub-steps
    of ``h`` s; 0: none), :func:`_innovation`, the gate, :func:`_fuse` -- the same kernels, so the
    same bits as calling them one by one. Returns (verdict, x (6,), P (6, 6)): ``_ACCEPTED`` with
    the fused state; ``_REJECTED`` (d^2 > ``gate``) or ``_NOT_INVERTIBLE`` (S not invertible in
    closed form: the caller's pseudo-inverse) with the predicted one. (Two arrays returned, not
    four: each costs a boxing.)"""
    xp, p = _propagate_steps(x, cov, n, h, k, qm)
    s, s_inv, ok, y, d2 = _innovation(xp, p, z, r, floor)
    if not ok:
        return _NOT_INVERTIBLE, xp, p
    if d2 > gate:
        return _REJECTED, xp, p
    xn, pn = _fuse(xp, p, s, s_inv, y)
    return _ACCEPTED, xn, pn


_KERNELS_READY = False


def _warm_kernels() -> None:
    """Compile the filter's kernels, or load them from numba's cache, for the argument types the
    filter passes them (once per process): when a filter is built, not at the first measurement
    of a trial (a live tracker feeds the filter in real time)."""
    global _KERNELS_READY
    if _KERNELS_READY:
        return
    x, p = np.zeros(6), np.eye(6)
    _propagate_steps(x, p, 1, 0.008, 0.01, _process_noise(1.0, 0.008))
    s, s_inv, _, y, _ = _innovation(x, p, np.zeros(3), np.eye(3), _R_FLOOR_M2)
    _fuse(x, p, s, s_inv, y)
    _predict_update(x, p, 1, 0.008, 0.01, _process_noise(1.0, 0.008), np.zeros(3), np.eye(3), _R_FLOOR_M2, 16.0)
    _KERNELS_READY = True


# --------------------------------------------------------------------------------------------
# The EKF
# --------------------------------------------------------------------------------------------


_PROJECTORS: dict[bytes, np.ndarray] = {}


def lateral_projector(axis: np.ndarray) -> np.ndarray:
    """``I - a a^T`` (3, 3) for the unit optical axis ``a`` (3,), computed once per axis."""
    axis = np.asarray(axis, dtype=float)
    key = axis.tobytes()
    proj = _PROJECTORS.get(key)
    if proj is None:
        if len(_PROJECTORS) > 64:
            _PROJECTORS.clear()
        proj = _PROJECTORS[key] = _EYE3 - np.outer(axis, axis)
        proj.setflags(write=False)
    return proj


@njit(cache=True)
def _covariance_terms(r: np.ndarray, ray_scale: float, lateral_var: float, projector: np.ndarray) -> np.ndarray:
    """``np.outer(r, r) * ray_scale + lateral_var * projector`` (3, 3), element by element as
    numpy evaluates it (the same bits, tests/test_sim_speed_paths.py), without its
    temporaries."""
    out = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            out[i, j] = (r[i] * r[j]) * ray_scale + lateral_var * projector[i, j]
    return out


# C's pow, which Python's ``x ** 2`` calls: glibc's pow(x, 2) is not always x * x (1 ulp apart in
# ~1e-3 of cases), and numba (LLVM) turns ``x ** 2`` or pow(x, 2.0) with a constant 2 into x * x, so
# the kernel calls the C function with the exponent read at run time (the noise parameters' last)
# (interpreted, NUMBA_DISABLE_JIT=1: math.pow, the same C function)
_c_pow = math.pow if numba_config.DISABLE_JIT else types.ExternalFunction("pow", types.float64(types.float64, types.float64))


@njit(cache=True)
def nominal_covariance(z: np.ndarray, origin: np.ndarray, axis: np.ndarray, noise: np.ndarray,
                       projector: np.ndarray) -> np.ndarray:
    """:meth:`StereoNoiseModel.covariance` (its one implementation, compiled; the same bits as its
    plain-Python arithmetic of session 6): R (3, 3) at ``z`` (3,) from a rig at ``origin`` (3,)
    with unit optical ``axis`` (3,) and lateral projector ``I - a a^T`` (3, 3); ``noise``
    (:meth:`StereoNoiseModel.parameters`): depth sigma m, lateral sigma m, reference depth m, 2.0.
    The depth is floored at 1 cm (``max(depth, 0.01)`` as Python evaluates it)."""
    r = z - origin
    depth = np.dot(r, axis)
    if 0.01 > depth:
        depth = 0.01
    scale = depth / noise[2]
    sig_depth = noise[0] * scale * scale
    sig_lat = noise[1] * scale
    return _covariance_terms(r, _c_pow(sig_depth / depth, noise[3]), sig_lat * sig_lat, projector)


@dataclass(frozen=True)
class StereoNoiseModel:
    """The estimator's own model of a stereo tracker's position error -- its nominal
    calibration, not the noise a simulator draws. First-order triangulation error at depth
    ``Z = (z - origin) . axis``: ``sigma_depth = depth_sigma_m (Z / Z_ref)^2`` along the viewing
    ray, ``sigma_lateral = lateral_sigma_m (Z / Z_ref)`` across the optical axis, so
    ``R = (sigma_depth / Z)^2 r r^T + sigma_lateral^2 (I - a a^T)`` with ``r = z - origin``.
    Defaults: parameters.md (f 1250 px, 1 m baseline, 0.5 px: 6.4 / 1.6 mm at 4 m)."""

    depth_sigma_m: float = 0.0064  # m, depth sigma at reference_depth_m
    lateral_sigma_m: float = 0.0016  # m, lateral sigma at reference_depth_m
    reference_depth_m: float = 4.0  # m

    def __post_init__(self) -> None:
        for key in ("depth_sigma_m", "lateral_sigma_m", "reference_depth_m"):
            v = getattr(self, key)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and 0.0 < v <= 100.0):
                raise ValueError(f"filter {key} must be a number in (0, 100] m, got {v!r}")

    def covariance(self, z: np.ndarray, origin: np.ndarray, axis: np.ndarray) -> np.ndarray:
        """(3, 3) R (m^2) of a measurement at world point ``z`` (3,) from a rig at ``origin`` (3,)
        with unit optical ``axis`` (3,); the depth is floored at 1 cm."""
        axis = np.asarray(axis, dtype=float)
        # the lateral projector is cached per axis (the same bits)
        return nominal_covariance(np.asarray(z, dtype=float), np.asarray(origin, dtype=float), axis,
                                  self.parameters(), lateral_projector(axis))

    def parameters(self) -> np.ndarray:
        """The model as :func:`nominal_covariance` takes it (4,): depth sigma, lateral sigma,
        reference depth (m), and 2.0 (the ray term's exponent)."""
        return np.array([self.depth_sigma_m, self.lateral_sigma_m, self.reference_depth_m, 2.0])


@dataclass(frozen=True)
class FilterConfig:
    """The EKF's tuning (defaults: parameters.md's Perception section; the simulated rig's
    ``backend.perception.*`` keys take theirs from here)."""

    model: str = "drag"  # "drag" (a = g - k|v|v, k from BallParams) | "ballistic" (k = 0)
    process_accel_sigma: float = 0.3  # m/s^2, unmodelled accel. (Magnus ~0.1 at 10 Hz spin + C_D error; swept)
    gate_chi2: float = 16.27  # chi^2(3) 99.9 % quantile: Mahalanobis gate
    init_frames: int = 3  # measurements in the least-squares initialisation
    max_rejects: int = 5  # consecutive gated measurements before the track is re-initialised
    # the measurement noise the filter assumes for a stereo source that reports no R of its own
    stereo_noise: StereoNoiseModel = StereoNoiseModel()

    def __post_init__(self) -> None:
        if self.model not in FILTER_MODELS:
            raise ValueError(f"filter model must be one of {list(FILTER_MODELS)}, got {self.model!r}")
        if not (math.isfinite(self.process_accel_sigma) and self.process_accel_sigma > 0):
            raise ValueError(f"filter process_accel_sigma must be a finite number > 0 m/s^2, got {self.process_accel_sigma}")
        if not (math.isfinite(self.gate_chi2) and self.gate_chi2 > 0):
            raise ValueError(f"filter gate_chi2 must be a finite number > 0, got {self.gate_chi2}")
        if not 2 <= self.init_frames <= 50:
            raise ValueError(f"filter init_frames must be in [2, 50], got {self.init_frames}")
        if not self.max_rejects >= 1:
            raise ValueError(f"filter max_rejects must be >= 1, got {self.max_rejects}")


class Fusion(str, enum.Enum):
    """What :meth:`BallKalmanFilter.update` did with a measurement."""

    BUFFERED = "buffered"  # kept for the initialisation fit (no track yet)
    INITIALISED = "initialised"  # the initialisation fit succeeded with this measurement
    ACCEPTED = "accepted"  # fused by the EKF update
    REJECTED = "rejected"  # failed the Mahalanobis gate
    REINITIALISED = "reinitialised"  # max_rejects consecutive rejections: new track from them
    STALE = "stale"  # capture stamp not newer than the last processed one: dropped



class BallKalmanFilter:
    """6-state (p, v) EKF with a drag-aware process model, gating and LS initialisation.

    ``frame_period_s``: the measurement source's nominal period (s): the propagation sub-step
    and the process noise's reference period (see the module docstring).
    """

    def __init__(self, ball: BallParams, config: FilterConfig = FilterConfig(), frame_period_s: float = 1.0 / 125.0) -> None:
        if not (math.isfinite(frame_period_s) and frame_period_s > 0):
            raise ValueError(f"frame_period_s must be a finite number > 0, got {frame_period_s}")
        self.config = config
        self.model = config.model
        self.k = ball.drag_k if config.model == "drag" else 0.0
        self.q = config.process_accel_sigma**2 * frame_period_s  # spectral density, m^2/s^3
        self.gate_chi2 = float(config.gate_chi2)
        self.init_frames = int(config.init_frames)
        self.max_rejects = int(config.max_rejects)
        self.max_dt = float(frame_period_s)
        _warm_kernels()
        self.reset()

    def reset(self) -> None:
        self.x: np.ndarray | None = None
        self.P: np.ndarray | None = None
        self.stamp = -math.inf  # capture stamp of the state
        self.last_stamp = -math.inf  # latest processed capture stamp (fused, buffered or gated)
        self._buffer: list[Measurement] = []
        self._rejects: list[Measurement] = []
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

    def _fit(self, meas: list[Measurement]) -> tuple[np.ndarray, np.ndarray, float]:
        """GLS constant-acceleration fit at the newest stamp: (x (6,), cov (6, 6), chi^2)."""
        t_ref = meas[-1].stamp
        v_rough = (meas[-1].z - meas[0].z) / (t_ref - meas[0].stamp)
        acc = drag_acceleration(v_rough, self.k)
        nmat = np.zeros((6, 6))
        bvec = np.zeros(6)
        rows = []
        for m in meas:
            tau = m.stamp - t_ref
            h = np.hstack([np.eye(3), tau * np.eye(3)])
            w = _inv3(m.R + _R_FLOOR_M2 * np.eye(3))
            y = m.z - 0.5 * acc * tau * tau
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

    def _start_track(self, meas: list[Measurement], x: np.ndarray, cov: np.ndarray) -> None:
        self.x, self.P = x, cov * INIT_COV_INFLATION
        self.stamp = meas[-1].stamp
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
        self.rejected_stamps.append(buf[i].stamp)
        self._start_track(sub, x, cov)
        return True

    # -- the update ---------------------------------------------------------------------------

    def update(self, m: Measurement) -> Fusion:
        """Process one measurement; what was done with it."""
        # (copies: writable float arrays whatever the source gave, the kernels' one signature)
        return self._update(m.stamp, np.array(m.z, dtype=float), np.array(m.R, dtype=float), m)

    def update_values(self, stamp: float, z: np.ndarray, r: np.ndarray) -> Fusion:
        """:meth:`update` of ``Measurement(stamp, z, r)`` without building it unless the filter
        keeps it (initialisation, gated frames): ``z`` (3,) and ``r`` (3, 3) writable float64
        arrays the filter may keep (a source's per-frame path: the same bits as :meth:`update`)."""
        return self._update(stamp, z, r, None)

    def _update(self, stamp: float, z: np.ndarray, r: np.ndarray, m: Measurement | None) -> Fusion:
        if stamp <= self.last_stamp:
            self.n_stale += 1
            return Fusion.STALE
        self.last_stamp = stamp
        if self.x is None:
            self._buffer.append(Measurement(stamp, z, r) if m is None else m)
            return Fusion.INITIALISED if self._try_init() else Fusion.BUFFERED
        dt = stamp - self.stamp  # (> 0: stamp > last_stamp >= the fused stamp)
        n, h, qm = _substeps(dt, self.max_dt, self.q) if dt > 0.0 else (0, 0.0, _ZERO6)
        verdict, x, p = _predict_update(self.x, self.P, n, h, self.k, qm, z, r, _R_FLOOR_M2, self.gate_chi2)
        if verdict == _NOT_INVERTIBLE:  # not positive definite (never for a valid R): the pseudo-inverse
            s, _, _, y, _ = _innovation(x, p, z, r, _R_FLOOR_M2)
            s_inv = np.linalg.pinv(s)
            if float(s_inv.dot(y).dot(y)) > self.gate_chi2:
                verdict = _REJECTED
            else:
                verdict, (x, p) = _ACCEPTED, _fuse(x, p, s, s_inv, y)
        if verdict == _ACCEPTED:
            self._rejects = []
            self.x, self.P = x, p  # Joseph form
            self.stamp = stamp
            self.n_fused += 1
            self.n_fused_total += 1
            return Fusion.ACCEPTED
        self.n_rejected += 1
        self.rejected_stamps.append(stamp)
        self._rejects.append(Measurement(stamp, z, r) if m is None else m)
        if len(self._rejects) >= self.max_rejects:
            self.n_reinit += 1
            self.x = self.P = None
            self._buffer = self._rejects[-self.init_frames :]
            self._rejects = []
            self.n_fused = 0
            if self._try_init():
                return Fusion.REINITIALISED
        return Fusion.REJECTED

    def estimate(self) -> BallEstimate | None:
        """The state at the latest fused measurement's capture stamp; None before initialisation."""
        if self.x is None:
            return None
        pos, vel, cov = self.x[:3].copy(), self.x[3:].copy(), self.P.copy()
        for a in (pos, vel, cov):
            a.setflags(write=False)  # the same estimate goes to several readers
        return BallEstimate(
            stamp=self.stamp, position=pos, velocity=vel, covariance=cov, n_measurements=self.n_fused
        )
