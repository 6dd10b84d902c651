"""Modelled robot sensors of the simulator: joint feedback (EGM) and the pocket's proximity sensor.

Both are small per-trial state objects that the backend feeds with the true state at their own
sample times and asks for what a controller would have at ``t_now``. Their random numbers come
from the trial's own streams (``harness.throws.trial_rng``), a fixed block of variates per
sample, so a trial replays exactly and two configurations share their draws.

Joint feedback (``model="encoder"``)
    The robot controller reports joint positions and velocities every ``period_s`` (EGM: 4 ms,
    250 Hz), on a grid whose phase relative to the release is drawn per trial (the robot's clock
    runs free of the thrower). A sample reaches the controller ``latency_s`` after it was taken:
    default 5 ms, the paper's "vision/hardware joint data processing takes about 5 ms" applied
    to the joint path (**assumption**: the paper does not split it). So the newest reading is
    5-9 ms old. Noise is encoder-level (**assumptions**: ``position_sigma`` 1e-5 rad | m, below the
    IRB 120's 0.01 mm pose repeatability at its 0.58 m reach; ``velocity_sigma`` 1e-3 rad/s | m/s
    for the controller's differentiated speed). The reading's ``stamp`` is the sample time, which
    the backend reports as ``Observation.joint_stamp``. ``model="ideal"``: the exact joint state
    at the tick, stamped with the tick time (the simulator before this model).

Proximity sensor (``model="sensor"``)
    Samples at ``rate_hz`` whether the ball's centre lies in the sensor's own detection volume
    (``robot.yaml: proximity_sensor_volume``, head frame; not the pocket volume the ground-truth
    flag uses), misses a ball that is there with probability ``false_negative_prob`` per sample,
    and delivers each reading ``latency_s`` later. Defaults are **assumptions** (a 500 Hz
    photoelectric/inductive switch, 4 ms response + IO transport, 0.1 % misses: the paper only
    says it "can reliably detect whether a ball is in the net"). A sample is evaluated at the
    first physics step at or after its time (at most one physics step late). ``model="truth"``:
    the ground-truth pocket flag at the tick (the simulator before this model).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from harness.validation import require_choice, require_ranges

JOINT_SENSOR_MODELS = ("ideal", "encoder")
PROXIMITY_MODELS = ("truth", "sensor")
_EPS_T = 1e-9
_BLOCK = 256  # samples' variates drawn per call of the generator


def _check_ranges(prefix: str, obj, ranges: dict[str, tuple[float, float]]) -> None:
    require_ranges(prefix, obj, ranges)


@dataclass(frozen=True)
class JointSensorConfig:
    """Hydra schema ``backend.joint_sensor``."""

    model: str = "encoder"  # "encoder" (EGM feedback, below; default) | "ideal" (exact, at the tick)
    period_s: float = 0.004  # s, feedback cycle (EGM 250 Hz)
    latency_s: float = 0.005  # s, sample -> controller (assumption: the paper's ~5 ms)
    position_sigma: float = 1e-5  # rad | m, per sample (assumption)
    velocity_sigma: float = 1e-3  # rad/s | m/s, per sample (assumption)
    random_phase: bool = True  # sample grid phase drawn per trial (else samples at k * period_s)

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        require_choice("backend.joint_sensor.model", self.model, JOINT_SENSOR_MODELS)
        _check_ranges("backend.joint_sensor", self, {
            "period_s": (1e-4, 0.1), "latency_s": (0.0, 0.5),
            "position_sigma": (0.0, 0.01), "velocity_sigma": (0.0, 1.0),
        })


@dataclass(frozen=True)
class ProximityConfig:
    """Hydra schema ``backend.proximity``."""

    model: str = "sensor"  # "sensor" (below; default) | "truth" (ground-truth pocket flag)
    rate_hz: float = 500.0  # Hz, sample rate (assumption)
    latency_s: float = 0.004  # s, sample -> controller (assumption)
    false_negative_prob: float = 0.001  # per sample with the ball in the volume (assumption)

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        require_choice("backend.proximity.model", self.model, PROXIMITY_MODELS)
        _check_ranges("backend.proximity", self, {
            "rate_hz": (1.0, 100_000.0), "latency_s": (0.0, 0.5), "false_negative_prob": (0.0, 1.0),
        })


@dataclass(frozen=True)
class JointReading:
    """A joint-feedback sample: taken at ``stamp`` (s); q (7,), qd (7,)."""

    stamp: float
    q: np.ndarray
    qd: np.ndarray


@dataclass(frozen=True)
class SensorCounts:
    """Per-trial sensor facts for the record."""

    samples: int
    detections: int  # proximity: samples reporting the ball
    false_negatives: int  # proximity: ball in the volume, not reported


class JointSensor:
    """EGM-like joint feedback: fixed-period samples with noise, delivered after a latency.

    A sample is *taken* at its time (:meth:`sample` with the true state, or :meth:`defer` with
    a function that gives the true state at any past time, e.g. the servo's exact trajectory);
    a deferred sample's value is computed only when :meth:`reading` returns it, with the same
    noise row (sample ``j`` of the trial always gets the trial stream's ``j``-th row) and the
    same arithmetic, so the readings are the same bits either way (tests/test_sim_speed_paths.py)."""

    def __init__(self, cfg: JointSensorConfig, n_joints: int = 7):
        self.cfg = cfg
        self.n = n_joints
        self.phase_s = 0.0
        self._readings: dict[int, JointReading] = {}  # evaluated samples by index in the trial
        self._taken = 0  # samples taken this trial
        self._m0 = 0  # grid index of the trial's first sample
        self._m = 0
        self._rng = np.random.default_rng(0)
        self._blocks: list[tuple[np.ndarray, np.ndarray]] = []  # the trial's noise rows (q, qd), drawn ahead in blocks
        self._source = None  # t -> (q, qd) of the deferred samples
        self._newest = -1  # index of the newest sample that reading() returned

    def reset(self, rng: np.random.Generator, q0, t0: float = 0.0) -> None:
        """New trial; the robot has rested at ``q0`` before ``t0``. Draws the grid phase."""
        self._rng = rng
        period = self.cfg.period_s
        u = float(rng.random())  # always drawn, so the noise stream is the same either way
        self.phase_s = u * period if self.cfg.random_phase else 0.0
        # the newest sample already delivered at t0, then every later grid time
        m0 = math.floor((t0 - self.cfg.latency_s - self.phase_s) / period + _EPS_T)
        self._readings = {}
        self._taken = 0
        self._m0 = self._m = m0
        self._blocks = []  # nothing drawn yet from this trial's stream
        self._source = None
        self._newest = -1
        q0, zeros = np.asarray(q0, dtype=float), np.zeros(self.n)
        self.sample(q0, zeros)
        while self.next_due <= t0 + _EPS_T:  # samples taken at rest, still in transit at t0
            self.sample(q0, zeros)

    @property
    def next_due(self) -> float:
        """Time (s) of the next sample to take."""
        return self.phase_s + self._m * self.cfg.period_s

    def _stamp(self, j: int) -> float:
        return self.phase_s + (self._m0 + j) * self.cfg.period_s

    def _noise_rows(self, j: int) -> tuple[np.ndarray, np.ndarray]:
        """Sample ``j``'s 2 n normals, as its position noise (n,) and velocity noise (n,): drawn
        ahead in blocks, the same variates in the same order as one standard_normal(2 n) per
        sample (tests/test_sim_speed_paths.py)."""
        b, i = divmod(j, _BLOCK)
        while len(self._blocks) <= b:
            block = self._rng.standard_normal((_BLOCK, 2 * self.n))
            block[:, : self.n] *= self.cfg.position_sigma
            block[:, self.n:] *= self.cfg.velocity_sigma
            self._blocks.append((block[:, : self.n], block[:, self.n:]))
        q_noise, qd_noise = self._blocks[b]
        return q_noise[i], qd_noise[i]

    def _evaluate(self, j: int, q, qd) -> JointReading:
        q_noise, qd_noise = self._noise_rows(j)
        q_meas = np.asarray(q, dtype=float) + q_noise
        qd_meas = np.asarray(qd, dtype=float) + qd_noise
        q_meas.setflags(write=False)  # handed to several observations
        qd_meas.setflags(write=False)
        reading = JointReading(stamp=self._stamp(j), q=q_meas, qd=qd_meas)
        self._readings[j] = reading
        return reading

    def sample(self, q: np.ndarray, qd: np.ndarray) -> None:
        """Take the due sample of the true state ``q, qd`` (7,) at :attr:`next_due`."""
        self._evaluate(self._taken, q, qd)
        self._taken += 1
        self._m += 1

    def defer(self, state_at) -> None:
        """Take the due sample without evaluating it: ``state_at(t)`` -> (q, qd) (7,) gives the
        true state at the sample time ``t`` when (if ever) a reading needs it; it must answer for
        every deferred sample until then (the same function for all of them)."""
        self._source = state_at
        self._taken += 1
        self._m += 1

    def reading(self, t_now: float) -> JointReading:
        """The newest sample delivered by ``t_now`` (stamp + latency <= t_now)."""
        lat, j = self.cfg.latency_s, self._taken - 1
        phase, m0, period, limit = self.phase_s, self._m0, self.cfg.period_s, t_now + _EPS_T
        while j > 0 and not phase + (m0 + j) * period + lat <= limit:  # (_stamp(j), inline)
            j -= 1
        reading = self._readings.get(j)
        return self.reading_at_index(j) if reading is None else reading

    def reading_at_index(self, j: int) -> JointReading:
        """Sample ``j`` of the trial (0: the first, taken by :meth:`reset`; ``j`` < samples
        taken), evaluated now if it was deferred."""
        reading = self._readings.get(j)
        if reading is None:
            if not 0 <= j < self._taken:
                raise IndexError(f"joint sample {j} not taken (0..{self._taken - 1})")
            reading = self._evaluate(j, *self._source(self._stamp(j)))
        return reading

    def counts(self) -> SensorCounts:
        return SensorCounts(samples=self._taken, detections=0, false_negatives=0)


class ProximitySensor:
    """Ball-present switch in the head: own volume, per-sample misses, delivery latency."""

    def __init__(self, cfg: ProximityConfig):
        self.cfg = cfg
        self._rng = np.random.default_rng(0)
        self._present: list[bool] = []  # per sample m (taken at m / rate_hz)
        self._m = 0
        self._false_negatives = 0
        self._uniforms: list[float] = []
        self._uniform_i = 0

    def reset(self, rng: np.random.Generator) -> None:
        self._rng = rng
        self._present = []
        self._m = 0
        self._false_negatives = 0
        self._uniforms, self._uniform_i = [], 0

    @property
    def next_due(self) -> float:
        return self._m / self.cfg.rate_hz

    def sample(self, ball_in_volume: bool) -> None:
        """Take the due sample, the ball's centre being in the detection volume or not."""
        if self._uniform_i == len(self._uniforms):  # drawn ahead: the same stream as one random() per sample
            self._uniforms, self._uniform_i = self._rng.random(_BLOCK).tolist(), 0
        u = self._uniforms[self._uniform_i]  # one variate per sample, whatever the ball does
        self._uniform_i += 1
        present = bool(ball_in_volume) and u >= self.cfg.false_negative_prob
        if ball_in_volume and not present:
            self._false_negatives += 1
        self._present.append(present)
        self._m += 1

    def sample_absent_until(self, t: float) -> None:
        """Take every sample due by ``t`` (s) with the ball outside the volume: what
        :meth:`sample` (False) per sample does (one variate each, nothing reported), at once."""
        m = self._m
        end = math.floor(t * self.cfg.rate_hz) + 1  # a bound: the exact test per sample below
        while end > m and not end / self.cfg.rate_hz > t:
            end += 1
        while end > m and (end - 1) / self.cfg.rate_hz > t:
            end -= 1
        if end <= m:
            return
        n = end - m
        left = len(self._uniforms) - self._uniform_i
        while n > left:  # the variates of the samples pass unused; whole blocks drawn as sample() would
            n -= left
            self._uniforms, self._uniform_i = self._rng.random(_BLOCK).tolist(), 0
            left = _BLOCK
        self._uniform_i += n
        self._present.extend([False] * (end - m))
        self._m = end

    def reading(self, t_now: float) -> bool:
        """The newest reading delivered by ``t_now``; False before the first."""
        lat, rate, present = self.cfg.latency_s, self.cfg.rate_hz, self._present
        for m in range(len(present) - 1, -1, -1):
            if m / rate + lat <= t_now + _EPS_T:
                return present[m]
        return False

    def counts(self) -> SensorCounts:
        return SensorCounts(samples=len(self._present), detections=int(sum(self._present)),
                            false_negatives=self._false_negatives)
