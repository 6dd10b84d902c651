"""The simulated stereo rig: measurement model, detector faults, latency, occlusion -> the EKF.

Simulation only (a real tracker lives in ``hardware/``); the estimator it feeds is the
framework's (:class:`harness.estimation.BallKalmanFilter`, through
:class:`harness.estimation.Measurement`).

* The measurement model is :class:`harness.stereo_model.StereoCamera` (shared with the emulated
  tracker): first-order triangulation noise ``L xi`` of the *world's* rig (``disparity_sigma_px``
  x ``noise_scale``). The filter is not told it: each measurement carries the R of the
  estimator's own nominal error model (:class:`harness.estimation.StereoNoiseModel`, the
  ``filter_*_sigma_m`` keys) at the measured position, with the rig's calibrated pose (``rig_*``,
  taken as exact). The same disparity sigma is used for the image-plane centroid noise, as in
  parameters.md.

* :class:`StereoPerception` -- the per-trial stateful shell the simulator backend drives: it
  receives the true ball state at each capture time plus an occlusion flag (the backend
  ray-casts from :meth:`StereoCamera.camera_positions`), injects dropouts/outliers, delays each
  measurement by the latency, and answers ``estimate(t_now)`` with what would be known at
  ``t_now``: the measurements available by then, sorted by capture stamp, fed to the filter
  (so only a frame overtaken across two ``estimate`` calls is lost as stale).
  ``perfect=True`` bypasses all of it (no noise, occlusion, dropout or latency): the truth of
  the latest capture at or before ``t_now``, zero covariance -- a debug switch for controllers.

Random numbers: every capture draws the same fixed set of variates
(:func:`harness.stereo_model.draw_frame`: 3 uniforms, 3 + 3 normals)
whatever happens to the frame, so configurations that differ in occlusion, dropout rate or
filter model see identical noise on the frames they share (paired comparisons).

Defaults (see :class:`PerceptionConfig`, the ``backend.perception`` keys) come from
parameters.md's Perception section; the values marked *assumption* have no public figure:
sweep them.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, fields

import numpy as np

from harness.ball import BallParams
from harness.estimation import FILTER_MODELS, BallKalmanFilter, FilterConfig, Measurement, StereoNoiseModel
from harness.protocols import BallEstimate
from harness.stereo_model import FRAME_STATUS, MEASURED, StereoCamera, draw_frame_arrays, measure_kernel
from harness.validation import require_choice, require_range
from sim.net import NetConfig, PocketGeometry, rest_surface

_FILTER = FilterConfig()  # the estimator's defaults (one source)
_NOISE = _FILTER.stereo_noise


@dataclass(frozen=True)
class PerceptionConfig:
    """Hydra schema ``backend.perception`` (scalars only; tuples as x/y/z fields)."""

    perfect: bool = False  # debug: estimate = truth of the latest capture, zero cov, no latency
    rate_hz: float = 125.0  # stereo frame rate (parameters.md: ~125 Hz in related Google setups)
    latency_s: float = 0.006  # capture -> available: 5 ms processing (paper) + ~1 ms transport (assumption)
    latency_jitter_s: float = 0.0  # extra uniform [0, jitter] delay per frame (assumption; > 1/rate reorders)
    random_phase: bool = False  # True: the frame grid has a per-trial random phase w.r.t. release
    focal_px: float = 1250.0  # parameters.md
    baseline_m: float = 1.0  # parameters.md
    # the image: the paper's Ximea MQ013CG-ON, a 1.3 MP 1280 x 1024 sensor; with f = 1250 px a
    # 54 x 45 deg field of view per camera (0 = unlimited, the pre-FOV model)
    image_width_px: float = 1280.0
    image_height_px: float = 1024.0
    disparity_sigma_px: float = 0.5  # the world's rig: parameters.md (also the centroid noise)
    rig_x: float = -1.2  # m, stereo rig centre behind the robot (assumption: then the head and
    rig_y: float = 0.0  # m   arm occlude the last ~50-150 ms before the catch, parameters.md)
    rig_z: float = 1.9  # m   and above it (shoulder ~1.04 m), looking along +x at the thrower
    rig_pitch_deg: float = 12.0  # optical axis tilted down from +x, toward the mid-flight ball (assumption)
    dropout_prob: float = 0.02  # per frame, detector misses the ball (assumption)
    outlier_prob: float = 0.01  # per frame, detector locks onto something else (assumption)
    outlier_sigma_m: float = 0.2  # std of an outlier's offset from the ball (assumption)
    noise_scale: float = 1.0  # multiplies the world's noise (0: exact measurements; the filter's R is unchanged)
    # the EKF (harness.estimation.FilterConfig: defaults and meaning)
    process_accel_sigma: float = _FILTER.process_accel_sigma  # m/s^2
    gate_chi2: float = _FILTER.gate_chi2
    filter_model: str = _FILTER.model  # "drag" | "ballistic"
    init_frames: int = _FILTER.init_frames
    max_rejects: int = _FILTER.max_rejects
    # the estimator's own stereo error model (harness.estimation.StereoNoiseModel), not the rig's
    filter_depth_sigma_m: float = _NOISE.depth_sigma_m  # m at filter_reference_depth_m
    filter_lateral_sigma_m: float = _NOISE.lateral_sigma_m  # m at filter_reference_depth_m
    filter_reference_depth_m: float = _NOISE.reference_depth_m  # m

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
            "image_width_px": (0.0, 1e5, False),
            "image_height_px": (0.0, 1e5, False),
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
            "filter_depth_sigma_m": (0.0, 100.0, True),
            "filter_lateral_sigma_m": (0.0, 100.0, True),
            "filter_reference_depth_m": (0.0, 100.0, True),
        }
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ("perfect", "random_phase"):
                if not isinstance(value, bool):
                    raise ValueError(f"perception.{f.name} must be a bool, got {value!r}")
                continue
            if f.name == "filter_model":
                require_choice("perception.filter_model", value, FILTER_MODELS)
                continue
            lo, hi, lo_open = ranges[f.name]
            integral = f.name in ("init_frames", "max_rejects")
            require_range(f"perception.{f.name}", value, lo, hi, lo_open=lo_open, integral=integral)


    def make_filter(self, ball: BallParams) -> BallKalmanFilter:
        """The framework EKF with this rig's filter settings (frame period = 1 / rate_hz)."""
        noise = StereoNoiseModel(self.filter_depth_sigma_m, self.filter_lateral_sigma_m, self.filter_reference_depth_m)
        filt = FilterConfig(self.filter_model, self.process_accel_sigma, self.gate_chi2, self.init_frames,
                            self.max_rejects, noise)
        return BallKalmanFilter(ball, filt, 1.0 / self.rate_hz)


# --------------------------------------------------------------------------------------------
# Measurement model
# --------------------------------------------------------------------------------------------


# --------------------------------------------------------------------------------------------
# Occlusion by the pocket mesh (no collision shape, so no PyBullet ray cast sees it)
# --------------------------------------------------------------------------------------------

_POCKET_RAY_SAMPLES = 16  # samples of a sight line inside the pocket's bounding box (<= 2 cm apart)


def pocket_blocks_ray(start: np.ndarray, end: np.ndarray, geom: PocketGeometry, net: NetConfig) -> bool:
    """True when the sight line ``start`` -> ``end`` (head frame, m: a camera and the ball
    centre) crosses the pocket mesh's rest surface inside the frame opening
    (:func:`sim.net.rest_surface`). E.g. a camera behind the head looking at a ball in front of
    it through the pocket. The segment is clipped to the pocket's bounding box (opening x
    depth), sampled there, and a sign change of ``y - y_rest`` between two samples inside the
    opening counts as a crossing. The surface is the rest shape: a ball sunk into the mesh by
    more than its radius reads as behind it (rare: ~26 mm at 5.5 m/s, radius 32 mm)."""
    s = np.asarray(start, dtype=float)
    d = np.asarray(end, dtype=float) - s
    t0, t1 = 0.0, 1.0
    for k, lo, hi in ((0, geom.x_min, geom.x_max), (1, 0.0, geom.depth_m), (2, geom.z_min, geom.z_max)):
        if abs(d[k]) < 1e-12:
            if not lo <= s[k] <= hi:
                return False
            continue
        a, b = (lo - s[k]) / d[k], (hi - s[k]) / d[k]
        t0, t1 = max(t0, min(a, b)), min(t1, max(a, b))
        if t0 >= t1:
            return False
    prev = None
    for t in np.linspace(t0, t1, _POCKET_RAY_SAMPLES):
        x, y, z = (s + t * d).tolist()
        surf = rest_surface(x, z, geom, net)
        side = None if surf is None else y < surf.y
        if side is not None and prev is not None and side != prev:
            return True
        prev = side
    return False


# --------------------------------------------------------------------------------------------
# The per-trial shell
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PerceptionStats:
    """Per-trial perception counters (what a trial record stores)."""

    frames: int  # capture calls
    occluded: int  # a camera ray was blocked (backend's ray cast)
    out_of_view: int  # outside either camera's image (or behind / too near the rig plane)
    dropped: int  # detector dropouts
    outliers_injected: int  # measurements replaced by an outlier (sim only)
    gated: int  # measurements rejected by the Mahalanobis gate (all causes)
    outliers_rejected: int  # gated measurements that were injected outliers (sim only)
    stale: int  # arrived after a newer frame had been processed: dropped
    fused: int  # measurements used by the filter (initialisation + updates)
    reinits: int  # track re-initialisations after max_rejects consecutive gated frames


def _capture_stamp(item: tuple[float, int, Measurement]) -> float:
    """The capture stamp of a pending measurement (its sort key)."""
    return item[2].stamp


class StereoPerception:
    """Stateful per-trial perception: the simulator backend drives ``capture`` and asks
    ``estimate(t_now)`` for each control tick's observation.

    The backend should call ``capture`` only while the ball is in flight (t > 0); frames of a
    ball at rest in the thrower would seed a wrong track (recovered by re-initialisation after
    ``max_rejects`` frames).
    """

    def __init__(self, cfg: PerceptionConfig, ball: BallParams) -> None:
        self.cfg = cfg
        self.ball = ball
        self.camera = StereoCamera.from_config(cfg)
        self.filter = cfg.make_filter(ball)
        self._noise_params = self.filter.config.stereo_noise.parameters()
        self._frame_consts = self.camera.frame_constants(cfg.dropout_prob, cfg.outlier_prob,
                                                         cfg.outlier_sigma_m * cfg.noise_scale)
        self.reset(np.random.default_rng(0))

    def reset(self, rng: np.random.Generator) -> None:
        """Start a trial: clear the track and counters; ``rng`` supplies all of its randomness."""
        self.rng = rng
        self.phase_s = float(rng.uniform(0.0, 1.0 / self.cfg.rate_hz)) if self.cfg.random_phase else 0.0
        self.filter.reset()
        self._pending: list[tuple[float, int, Measurement]] = []  # heap of (available at, seq, m)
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
        return np.array(self.frame_list(t_start, t_end), dtype=float)

    def frame_list(self, t_start: float, t_end: float) -> list[float]:
        """:meth:`frame_times` as a list of floats (the backend's per-tick call)."""
        rate, phase = self.cfg.rate_hz, self.phase_s
        n0 = math.floor((t_start - phase) * rate + 1e-9) + 1
        n1 = math.floor((t_end - phase) * rate + 1e-9)
        return [phase + n / rate for n in range(n0, n1 + 1)]

    def capture(self, t: float, p_true: np.ndarray, v_true: np.ndarray, occluded: bool) -> None:
        """A frame captured at ``t`` of the true ball; available at ``t + latency``."""
        self.frames += 1
        if self.cfg.perfect:
            self._perfect_buffer.append(
                (float(t), np.array(p_true, dtype=float), np.array(v_true, dtype=float))
            )
            return
        cfg = self.cfg
        u, normals = draw_frame_arrays(self.rng)  # the same block whatever happens to the frame
        # harness.stereo_model.measure_frame in one compiled call (R: the filter's own model)
        status, outlier, z, r = measure_kernel(np.asarray(p_true, dtype=float), u, normals, occluded,
                                               self.camera.frame, self._frame_consts, self._noise_params,
                                               self.camera.projector)
        if status != MEASURED:
            name = FRAME_STATUS[status]
            setattr(self, name, getattr(self, name) + 1)  # occluded / out_of_view / dropped
            return
        if outlier:
            self.outliers_injected += 1
            self._outlier_stamps.add(float(t))
        avail = float(t) + cfg.latency_s + cfg.latency_jitter_s * float(u[2])
        heapq.heappush(self._pending, (avail, self._seq, Measurement(float(t), z, r)))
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
            if len(batch) > 1:
                batch.sort(key=_capture_stamp)  # capture-time order
            update = self.filter.update_values  # (z and R: capture's own arrays)
            for _, _, m in batch:
                update(m.stamp, m.z, m.R)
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
