"""The stereo rig's measurement model: one source for the simulator and the emulated tracker.

* :class:`StereoCamera` -- a calibrated stereo rig looking along +x, pitched down (static
  parameters; randomness passed in). First-order triangulation error: a disparity error moves the
  triangulated point along the viewing ray, an image-plane error across it, so in the rig frame
  (optical axis ``a``, depth ``Z = (p - rig) . a``)

      sigma_depth   = Z^2 sigma_d / (f b)    (parameters.md: 6.4 mm at 4 m)
      sigma_lateral = Z   sigma_d / f        (parameters.md: 1.6 mm at 4 m)

  and the noise is ``L xi``, ``xi ~ N(0, I3)``, with columns of ``L``: ``(r / Z) sigma_depth``
  (along the ray r = p - rig), ``e_left sigma_lateral``, ``e_up sigma_lateral``. A frame is in view
  only when both cameras image the ball. The kernels are compiled (numba), bit-identical to
  numpy's operations.
* :func:`draw_frame` -- the fixed block of variates every frame draws, whatever happens to it (3
  uniforms: dropout, outlier, latency jitter; 3 normals: an outlier's offset; 3 normals: the
  triangulation error), from the trial's perception stream :data:`STREAM_PERCEPTION`. The
  simulator (:mod:`sim.stereo`) and the emulated tracker (:mod:`hardware.emulate.stereo`) both
  draw it, so frame ``n`` of a throw carries the same noise on both backends (common random
  numbers for the parity of docs/hardware.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from harness.estimation import StereoNoiseModel, lateral_projector, nominal_covariance

STREAM_PERCEPTION = 102  # harness.throws.trial_rng stream of a trial's stereo frames
_MIN_DEPTH_M = 0.1  # a ball nearer than this to the rig plane (or behind it) is out of view


@dataclass(frozen=True)
class FrameDraws:
    """One frame's variates, drawn whether or not the frame yields a measurement."""

    uniforms: np.ndarray  # (3,) dropout, outlier, latency jitter
    outlier_xi: np.ndarray  # (3,) N(0, I): an outlier's offset direction
    noise_xi: np.ndarray  # (3,) N(0, I): the triangulation error


def draw_frame(rng: np.random.Generator) -> FrameDraws:
    """The next frame's block from the trial's perception stream, in its fixed order."""
    u, normals = draw_frame_arrays(rng)
    return FrameDraws(u, normals[:3], normals[3:])


def draw_frame_arrays(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """:func:`draw_frame` as two arrays: the uniforms (3,) and the normals (6,: the outlier's
    offset, then the triangulation error; one ``standard_normal(6)`` draws what two
    ``standard_normal(3)`` do, tests/test_stereo_compiled.py)."""
    return rng.random(3), rng.standard_normal(6)


@njit(cache=True)
def _visible(r, z, up, left, focal, baseline, half_w, half_h) -> bool:
    """:meth:`StereoCamera.in_view` of the point at ``r`` (3,) from the rig, depth ``z`` (m)."""
    if z <= _MIN_DEPTH_M:
        return False
    v = abs(np.dot(r, up)) * focal / z
    if v > half_h:
        return False
    u = abs(np.dot(r, left)) + 0.5 * baseline  # the farther camera's offset
    return u * focal / z <= half_w


@njit(cache=True)
def _noise_factor(r, z, up, left, focal, baseline, sigma_px):
    """:meth:`StereoCamera.noise_factor` of the point at ``r`` (3,) from the rig, depth ``z`` (m)."""
    sig_lat = z * sigma_px / focal
    sig_depth = z * z * sigma_px / (focal * baseline)
    lmat = np.empty((3, 3))
    lmat[:, 0] = r * (sig_depth / z)
    lmat[:, 1] = left * sig_lat
    lmat[:, 2] = up * sig_lat
    return lmat


@njit(cache=True)
def _observe(p_true, xi, position, axis, up, left, focal, baseline, sigma_px, half_w, half_h):
    """:meth:`StereoCamera.observe` with the normals ``xi`` (3,) drawn: (in view, position (3,))."""
    r = p_true - position
    z = np.dot(r, axis)
    if not _visible(r, z, up, left, focal, baseline, half_w, half_h):
        return False, r
    return True, p_true + np.dot(_noise_factor(r, z, up, left, focal, baseline, sigma_px), xi)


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
        image_size_px: tuple[float, float] = (0.0, 0.0),
    ) -> None:
        self.position = np.asarray(position, dtype=float).reshape(3)
        c, s = math.cos(math.radians(pitch_deg)), math.sin(math.radians(pitch_deg))
        self.axis = np.array([c, 0.0, -s])  # pitched down by pitch_deg
        self.left = np.array([0.0, 1.0, 0.0])
        self.up = np.array([s, 0.0, c])
        self.focal_px = float(focal_px)
        self.baseline_m = float(baseline_m)
        self.sigma_px = float(disparity_sigma_px) * float(noise_scale)
        # half image (px) per axis; inf where the size is 0 (no field-of-view limit)
        self.half_width_px, self.half_height_px = (0.5 * float(v) if v > 0 else math.inf for v in image_size_px)
        self.frame = np.stack([self.position, self.axis, self.up, self.left])  # (4, 3): measure_kernel's rig
        self.projector = lateral_projector(self.axis)  # I - a a^T (3, 3), the nominal noise model's
        # the compiled kernels loaded (or compiled) now, not at a trial's first frame
        self.observe(self.position + self.axis, np.random.default_rng(0))
        u, normals = draw_frame_arrays(np.random.default_rng(0))
        measure_kernel(self.position + self.axis, u, normals, False, self.frame, self.frame_constants(0.0, 0.0, 0.0),
                       StereoNoiseModel().parameters(), self.projector)

    def frame_constants(self, dropout_prob: float, outlier_prob: float, outlier_sigma_m: float) -> np.ndarray:
        """:func:`measure_kernel`'s constants (8,) of this rig with these detector faults."""
        return np.array([self.focal_px, self.baseline_m, self.sigma_px, self.half_width_px, self.half_height_px,
                         dropout_prob, outlier_prob, outlier_sigma_m], dtype=float)

    @classmethod
    def from_config(cls, cfg) -> StereoCamera:
        """From any config with the rig's keys (``rig_x/y/z``, ``rig_pitch_deg``, ``focal_px``,
        ``baseline_m``, ``disparity_sigma_px``, ``noise_scale``, ``image_width_px/height_px``):
        sim's ``backend.perception`` and the emulated tracker's ``emulator.stereo``."""
        return cls(
            np.array([cfg.rig_x, cfg.rig_y, cfg.rig_z]),
            cfg.rig_pitch_deg,
            cfg.focal_px,
            cfg.baseline_m,
            cfg.disparity_sigma_px,
            cfg.noise_scale,
            (cfg.image_width_px, cfg.image_height_px),
        )

    def camera_positions(self) -> np.ndarray:
        """(2, 3) optical centres (left camera first): rig +- baseline/2 along the rig's y."""
        h = 0.5 * self.baseline_m * self.left
        return np.stack([self.position + h, self.position - h])

    def depth(self, p: np.ndarray) -> float:
        """Depth Z (m) of world point ``p`` along the optical axis."""
        return float((np.asarray(p, dtype=float) - self.position) @ self.axis)

    def in_view(self, p: np.ndarray) -> bool:
        """Both cameras image ``p``: in front of the rig and, in each camera (pinhole, optical
        axis ``axis``, parallel rig), projected inside the sensor: ``|f x / Z| <= W / 2`` and
        ``|f y / Z| <= H / 2``. A high lob leaves the top of the image near its apex."""
        r = np.asarray(p, dtype=float) - self.position
        return bool(_visible(r, float(r @ self.axis), self.up, self.left, self.focal_px, self.baseline_m,
                             self.half_width_px, self.half_height_px))

    def noise_factor(self, p: np.ndarray) -> np.ndarray:
        """(3, 3) ``L`` with noise = ``L @ xi``, ``xi ~ N(0, I3)``; ``R = L L^T``. Needs in_view."""
        r = np.asarray(p, dtype=float) - self.position
        return _noise_factor(r, float(r @ self.axis), self.up, self.left, self.focal_px, self.baseline_m,
                             self.sigma_px)

    def covariance(self, p: np.ndarray) -> np.ndarray:
        """(3, 3) measurement covariance R at world point ``p``."""
        lmat = self.noise_factor(p)
        return lmat @ lmat.T

    def measure(self, p_true: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Noisy triangulated position (3,) and the true covariance (3, 3) of its noise (the
        world's; the filter gets its own model's R). Draws 3 normals.

        Dropouts, outliers and occlusion are handled by :class:`StereoPerception`, not here.
        """
        xi = rng.standard_normal(3)
        lmat = self.noise_factor(p_true)
        return np.asarray(p_true, dtype=float) + lmat @ xi, lmat @ lmat.T

    def observe(self, p_true: np.ndarray, rng: np.random.Generator) -> np.ndarray | None:
        """:meth:`in_view` and :meth:`measure`'s position in one pass (the same floats): None
        out of view, else the noisy position (3,). Draws 3 normals either way."""
        return self.observe_with(p_true, rng.standard_normal(3))

    def observe_with(self, p_true: np.ndarray, xi: np.ndarray) -> np.ndarray | None:
        """:meth:`observe` with the frame's 3 standard normals ``xi`` (3,) already drawn."""
        seen, z = _observe(np.asarray(p_true, dtype=float), xi, self.position, self.axis, self.up, self.left,
                           self.focal_px, self.baseline_m, self.sigma_px, self.half_width_px, self.half_height_px)
        return z if seen else None


@dataclass(frozen=True)
class FrameMeasurement:
    """What one frame gives: ``status`` "measured" | "occluded" | "out_of_view" | "dropped";
    when measured, ``position`` (3,) m and ``covariance`` (3, 3) m^2 (the estimator's nominal
    model at the measured position), whether an outlier replaced the ball, and ``delay_s``
    (exposure -> publish, s) where the caller sets it (the emulated tracker)."""

    status: str
    position: np.ndarray | None = None
    covariance: np.ndarray | None = None
    outlier: bool = False
    delay_s: float = 0.0


MEASURED, OCCLUDED, OUT_OF_VIEW, DROPPED = range(4)  # measure_kernel's status codes
FRAME_STATUS = ("measured", "occluded", "out_of_view", "dropped")  # FrameMeasurement.status by code


@njit(cache=True)
def measure_kernel(p_true, uniforms, normals, occluded, frame, consts, noise, projector):
    """:func:`measure_frame`'s frame, compiled: the ball at ``p_true`` (3,) with the frame's
    ``uniforms`` (3,) and ``normals`` (6,) (:func:`draw_frame_arrays`); ``frame`` (4, 3): the rig's
    position, axis, up, left (:attr:`StereoCamera.frame`); ``consts``
    (:meth:`StereoCamera.frame_constants`); ``noise`` and ``projector``: the estimator's nominal
    model (:func:`harness.estimation.nominal_covariance`). Returns (status code, outlier, position
    (3,), covariance (3, 3)); the arrays are meaningful only when the status is ``MEASURED``."""
    z, r = np.empty(3), np.empty((3, 3))
    if occluded:
        return OCCLUDED, False, z, r
    xi = normals[3:].copy()
    seen, obs = _observe(p_true, xi, frame[0], frame[1], frame[2], frame[3], consts[0], consts[1], consts[2],
                         consts[3], consts[4])  # the world's noise
    if not seen:
        return OUT_OF_VIEW, False, z, r
    if uniforms[0] < consts[5]:
        return DROPPED, False, z, r
    outlier = uniforms[1] < consts[6]
    if outlier:
        obs = obs + consts[7] * normals[:3]
    return MEASURED, outlier, obs, nominal_covariance(obs, frame[0], frame[1], noise, projector)


def measure_frame(camera: StereoCamera, draws: FrameDraws, p_true: np.ndarray, occluded: bool, *,
                  dropout_prob: float, outlier_prob: float, outlier_sigma_m: float, noise_model) -> FrameMeasurement:
    """One frame of the ball at ``p_true`` (3,) with this frame's ``draws``, tested in this order:
    occluded (the caller's ray casts), out of view, dropped (``uniforms[0]``), an outlier
    (``uniforms[1]``: the measurement moved by ``outlier_sigma_m * outlier_xi``). ``noise_model``
    (:class:`harness.estimation.StereoNoiseModel`) gives the covariance the measurement reports.
    The publish delay (``uniforms[2]`` of the jitter) is the caller's. (:func:`measure_kernel`.)"""
    status, outlier, z, r = measure_kernel(
        np.asarray(p_true, dtype=float), np.asarray(draws.uniforms, dtype=float),
        np.concatenate([draws.outlier_xi, draws.noise_xi]).astype(float), bool(occluded), camera.frame,
        camera.frame_constants(dropout_prob, outlier_prob, outlier_sigma_m), noise_model.parameters(),
        lateral_projector(camera.axis))
    if status != MEASURED:
        return FrameMeasurement(FRAME_STATUS[status])
    return FrameMeasurement("measured", z, r, bool(outlier))
