"""Thrower distributions -> a seeded throw ledger (rows of :class:`harness.protocols.ThrowSpec`).

A :class:`ThrowerConfig` (the schema of ``conf/thrower/*.yaml``) describes a distribution of
releases; :func:`make_throw` draws trial ``i`` of it and predicts where the ball crosses the
robot's coarse workspace; :func:`make_ledger` does that for a range of trials.

Randomness
    Throw ``i`` depends only on ``(seed, thrower name, trial)``: its generator is
    ``default_rng(SeedSequence([seed, stable_hash(name), trial]))``, with ``stable_hash`` =
    ``zlib.crc32`` of the UTF-8 name (never Python's salted ``hash()``), so a throw is the same
    whatever ``n_trials``, ``start`` or generation order. Every trial draws the same fixed block
    of variates (3 uniforms, 9 normals) whatever the config's standard deviations, so changing
    one std never reshuffles the other draws. Other per-trial randomness (the simulator's
    restitution, perception noise, ...) takes :func:`trial_rng` with its own ``stream`` id:
    that generator is the ``stream``-th child (``spawn_key=(stream,)``) of the throw's
    SeedSequence. (Appending the stream to the entropy list instead would collide:
    ``SeedSequence([s, h, t, 0])`` is the same stream as ``SeedSequence([s, h, t])``.)

Geometry of a release (world frame, see :mod:`harness.protocols`)
    The release point is ``(release_distance_m, release_lateral_m, release_height_m)`` plus
    independent Gaussian noise per axis: the robot's rail lies on x = 0 by convention, so the
    distance is the release x. The horizontal direction is ``u = (-cos yaw, sin yaw, 0)``
    (positive yaw toward the robot's left, +y); the release velocity is
    ``speed * u + speed * tan(elevation) * z``, i.e. ``speed_mps`` is the *horizontal* speed at
    release (the paper's 4.5 m/s).

Yaw
    ``yaw_deg`` finite: every throw has that commanded yaw (``thrower.yaw_deg=-9.5``); it
    overrides the range. Otherwise ``right_fraction`` in [0, 1] picks the right side
    (yaw in [yaw_min_deg, 0]) with that probability, else the left side (yaw in [0, yaw_max_deg]),
    uniform within each side (the paper's 60/40 mechanical thrower); ``right_fraction = -1``
    means plain uniform over [yaw_min_deg, yaw_max_deg]. Gaussian direction noise
    ``yaw_std_deg`` is added to the commanded yaw; ``ThrowSpec.yaw_deg`` is the actual
    direction of the release velocity.

Aiming (``aim_height_m`` finite: a person's lob)
    A person aims: the launch angle varies a lot, and the speed follows from the angle and the
    release point so that a gravity-only flight would cross the plane x = ``aim_x_m`` at height
    ``aim_height_m + N(0, aim_height_std_m)``. Independent speed / angle / release noise on a
    steep 3.6 m lob moves the arrival by ~2.7 m per m/s and ~0.16 m per degree, far beyond what a
    person's lob does: human launch errors covary along the set of parameters that hit the
    target (e.g. Mueller & Sternad 2004), which this models directly. ``speed_mps`` is then
    unused; ``speed_std_mps`` still adds execution noise to the solved speed.

Spin (``spin_mean_rps`` / ``spin_std_rps``, revolutions per second; ThrowSpec stores rad/s)
    Positive = backspin: spin axis ``u x z`` (horizontal, perpendicular to the travel
    direction), so the Magnus force lifts the ball. The axis is then rolled about ``u`` by a
    Gaussian angle of std ``spin_axis_std_deg`` (adds side spin, curving the ball sideways;
    symmetric). Spin magnitudes are assumptions (no public figure for the thrower): sweep them.

Replay (``replay_path`` set: a run directory or a CSV / Parquet table of releases)
    Trial ``t`` throws recorded release ``t`` (:mod:`harness.recorded_throws`: a hardware run's
    measured releases, so a simulated backend flies the balls a real cell saw); the other
    release fields are then unused, the spin distribution only where the recording has no spin.
    The same fixed variate block is drawn, so every other per-trial stream is unchanged.

Intercept window (the ``reachable`` / ``intercept_*`` fields)
    The true flight (:func:`harness.ball.rk4_step`, full physics with the throw's spin and the
    given ball) is integrated with RK4 steps of ``PREDICTION_STEP_S`` = 10 ms, batched over
    throws, and sampled every ``PREDICTION_DT_S`` = 1 ms by cubic Hermite interpolation of
    (p, v) (both errors are far below a micrometre on these flights: the drag time scale
    1 / (k |v|) is ~30 s), until the ball is falling below ``workspace.z_min_m`` or has passed
    ``x < workspace.x_min_m`` (or ``PREDICTION_HORIZON_S``). A sample is *in reach* when its
    distance from the shoulder segment (x = shoulder_x, z = shoulder_z, y clamped to the rail)
    lies in [reach_min_m, reach_max_m], x >= x_min_m and z >= z_min_m.
    ``intercept_t0`` / ``intercept_t1`` are the first / last in-reach samples (so the window
    may span a gap where the ball passes inside ``reach_min_m``, close to the shoulder).
    ``intercept_pos`` is the in-reach sample nearest in time to the window's middle (the middle
    itself unless it falls in such a gap) -- a point well inside the path's reachable stretch,
    not at its edge. ``reachable`` is: total in-reach time >= ``min_window_s`` (default
    ``MIN_WINDOW_S`` = 40 ms, three 75 Hz control ticks). Throws that are not reachable have
    nan times, and ``intercept_pos`` / ``throw_side`` come from the closest approach (the
    pre-termination sample that violates the workspace least, in metres).
    ``throw_side`` is ``"left"`` if ``intercept_pos[1] > 0`` else ``"right"``.

Determinism across batch sizes: the batched integration does only elementwise NumPy work per
throw, so a throw in a 1,000-row ledger is bit-identical to the same throw made alone
(tests/test_throws.py holds this).
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass, fields, replace
from typing import Any, Mapping

import numpy as np

from harness.ball import GRAVITY, BallParams, LACROSSE, rk4_step
from harness.protocols import ThrowSpec
from harness.robot import Workspace

__all__ = [
    "MIN_WINDOW_S",
    "PREDICTION_DT_S",
    "PREDICTION_STEP_S",
    "PREDICTION_HORIZON_S",
    "ThrowerConfig",
    "InterceptWindow",
    "stable_hash",
    "throw_rng",
    "trial_rng",
    "sample_release",
    "intercept_windows",
    "make_throw",
    "make_ledger",
    "with_fixed_yaw",
]

MIN_WINDOW_S = 0.040  # s, default minimum in-reach time for a throw to count as reachable
PREDICTION_DT_S = 1e-3  # s, sampling step of the intercept prediction (window resolution)
PREDICTION_STEP_S = 1e-2  # s, RK4 step of the intercept prediction (Hermite-sampled every dt)
PREDICTION_HORIZON_S = 3.0  # s, give up on a flight that has not left the workspace by then
_CHUNK = 256  # throws integrated together (memory: ~ 8 x chunk x samples x 3 doubles)
_MAX_SEED = 2**32  # seed and trial must fit one SeedSequence word (no aliasing between words)

# Fixed per-trial variate block (see module docstring): uniforms then normals.
_N_UNIFORM = 3  # side, yaw within side, (spare)
_N_NORMAL = 9  # yaw noise, speed, elevation, x, y, z, spin, spin roll, aim height


@dataclass(frozen=True)
class ThrowerConfig:
    """Schema of ``conf/thrower/*.yaml``: one thrower distribution (ball is configured apart).

    Lengths m, speeds m/s, angles deg, spin rev/s. ``*_std_*`` are Gaussian standard
    deviations. See the module docstring for the yaw / spin conventions. Validated on
    construction: a bad value raises ``ValueError`` naming ``thrower.<field>`` and its range.
    """

    name: str = "mechanical"
    # release point: x = distance (robot rail at x = 0), y = lateral, z = height
    release_distance_m: float = 3.9
    release_distance_std_m: float = 0.01
    release_lateral_m: float = 0.0
    release_lateral_std_m: float = 0.01
    release_height_m: float = 0.7
    release_height_std_m: float = 0.01
    # release velocity: horizontal speed and elevation above horizontal
    speed_mps: float = 4.5
    speed_std_mps: float = 0.05
    elevation_deg: float = 46.0
    elevation_std_deg: float = 0.4
    # horizontal direction (+ toward the robot's left, +y)
    yaw_min_deg: float = -6.0
    yaw_max_deg: float = 6.3
    yaw_deg: float = math.nan  # finite: fixed commanded yaw, overrides the range
    right_fraction: float = 0.6  # P(right side, yaw < 0); -1: plain uniform over the range
    yaw_std_deg: float = 0.3  # direction noise added to the commanded yaw
    # spin: + backspin about u x z, rolled about u by N(0, spin_axis_std_deg)
    spin_mean_rps: float = 5.0
    spin_std_rps: float = 1.0
    spin_axis_std_deg: float = 5.0
    # aiming (a person): nan = machine (nominal speed = speed_mps); finite = the nominal speed is
    # solved (gravity only) so the ball would cross x = aim_x_m at height
    # aim_height_m + N(0, aim_height_std_m), and speed_mps is unused; speed_std_mps is added
    # execution noise in both cases
    aim_height_m: float = math.nan
    aim_height_std_m: float = 0.0
    aim_x_m: float = 0.3
    # a throw is reachable if its predicted in-reach time is at least this
    min_window_s: float = MIN_WINDOW_S
    # "" = draw releases from the fields above; a run directory or a CSV / Parquet table =
    # replay its recorded releases, trial t = release t (harness.recorded_throws)
    replay_path: str = ""

    def __post_init__(self) -> None:
        for fname in _OPTIONAL:  # convenience for Python callers: None == unused (nan)
            if getattr(self, fname) is None:
                object.__setattr__(self, fname, math.nan)
        self.validate()

    @property
    def fixed_yaw(self) -> bool:
        return math.isfinite(self.yaw_deg)

    @property
    def aimed(self) -> bool:
        return math.isfinite(self.aim_height_m)

    @property
    def yaw_range_deg(self) -> tuple[float, float]:
        """Commanded yaw range actually used: (yaw_deg, yaw_deg) when fixed."""
        if self.fixed_yaw:
            return (self.yaw_deg, self.yaw_deg)
        return (self.yaw_min_deg, self.yaw_max_deg)

    def validate(self) -> None:
        """Raise ``ValueError`` naming ``thrower.<field>`` and the allowed range."""
        if not isinstance(self.name, str) or not self.name.strip():
            raise ValueError(f"thrower.name must be a non-empty string, got {self.name!r}")
        if not isinstance(self.replay_path, str):
            raise ValueError(f"thrower.replay_path must be a path string ('' = none), got {self.replay_path!r}")
        if self.replay_path:
            self.recorded()  # raises naming thrower.replay_path
        for f in fields(self):
            if f.name in ("name", "replay_path"):
                continue
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"thrower.{f.name} must be a number, got {value!r}")
            if f.name not in _OPTIONAL and not math.isfinite(value):
                raise ValueError(f"thrower.{f.name} must be finite, got {value!r}")
        for fname, lo, hi, lo_open in _RANGES:
            value = getattr(self, fname)
            ok = (lo < value if lo_open else lo <= value) and value <= hi
            if not ok:
                bracket = "(" if lo_open else "["
                raise ValueError(
                    f"thrower.{fname} must be in {bracket}{lo:g}, {hi:g}], got {value!r}"
                )
        if self.yaw_min_deg > self.yaw_max_deg:
            raise ValueError(
                "reversed yaw range: thrower.yaw_min_deg must be <= thrower.yaw_max_deg, "
                f"got {self.yaw_min_deg!r} > {self.yaw_max_deg!r}"
            )
        if math.isinf(self.yaw_deg) or (
            self.fixed_yaw and not -_YAW_LIMIT <= self.yaw_deg <= _YAW_LIMIT
        ):
            raise ValueError(
                f"thrower.yaw_deg must be nan (unused) or in [{-_YAW_LIMIT:g}, {_YAW_LIMIT:g}], "
                f"got {self.yaw_deg!r}"
            )
        if math.isinf(self.aim_height_m) or (self.aimed and not 0.0 <= self.aim_height_m <= 3.0):
            raise ValueError(
                f"thrower.aim_height_m must be nan (unused) or in [0, 3], got {self.aim_height_m!r}"
            )
        if self.aimed and not self.aim_x_m < self.release_distance_m - 0.5:
            raise ValueError(
                "thrower.aim_x_m must be < thrower.release_distance_m - 0.5 when aiming, "
                f"got {self.aim_x_m!r} (release_distance_m = {self.release_distance_m!r})"
            )
        if not (self.right_fraction == -1.0 or 0.0 <= self.right_fraction <= 1.0):
            raise ValueError(
                "thrower.right_fraction must be in [0, 1] or -1 (plain uniform), "
                f"got {self.right_fraction!r}"
            )
        if (
            not self.fixed_yaw
            and self.right_fraction != -1.0
            and not self.yaw_min_deg <= 0.0 <= self.yaw_max_deg
        ):
            raise ValueError(
                "thrower.right_fraction in [0, 1] needs thrower.yaw_min_deg <= 0 <= "
                f"thrower.yaw_max_deg (got [{self.yaw_min_deg!r}, {self.yaw_max_deg!r}]); "
                "set right_fraction = -1 for a plain uniform yaw"
            )

    def recorded(self):
        """The releases ``replay_path`` holds (:class:`harness.recorded_throws.RecordedReleases`),
        or None when the thrower draws its releases."""
        if not self.replay_path:
            return None
        from harness.recorded_throws import load_releases

        return load_releases(self.replay_path)

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any]) -> "ThrowerConfig":
        """Build from a plain mapping (e.g. a loaded YAML); unknown keys raise ``ValueError``.

        Hydra's ``defaults`` list and ``_underscored_`` keys are ignored.
        """
        known = {f.name for f in fields(cls)}
        unknown = sorted(
            k for k in data if k not in known and k != "defaults" and not str(k).startswith("_")
        )
        if unknown:
            names = ", ".join("thrower." + str(k) for k in unknown)
            raise ValueError(f"unknown thrower field(s): {names}")
        return cls(**{k: v for k, v in data.items() if k in known})


_YAW_LIMIT = 45.0
_OPTIONAL = ("yaw_deg", "aim_height_m")  # nan (or None) means unused
# (field, low, high, low-open?) -- the allowed ranges validate() enforces
_RANGES: tuple[tuple[str, float, float, bool], ...] = (
    ("release_distance_m", 0.0, 20.0, True),
    ("release_distance_std_m", 0.0, 2.0, False),
    ("release_lateral_m", -3.0, 3.0, False),
    ("release_lateral_std_m", 0.0, 1.0, False),
    ("release_height_m", 0.0, 3.0, False),
    ("release_height_std_m", 0.0, 1.0, False),
    ("speed_mps", 0.0, 20.0, True),
    ("speed_std_mps", 0.0, 5.0, False),
    ("elevation_deg", -45.0, 80.0, False),
    ("elevation_std_deg", 0.0, 20.0, False),
    ("yaw_min_deg", -_YAW_LIMIT, _YAW_LIMIT, False),
    ("yaw_max_deg", -_YAW_LIMIT, _YAW_LIMIT, False),
    ("yaw_std_deg", 0.0, 10.0, False),
    ("spin_mean_rps", -50.0, 50.0, False),
    ("spin_std_rps", 0.0, 50.0, False),
    ("spin_axis_std_deg", 0.0, 90.0, False),
    ("aim_height_std_m", 0.0, 1.0, False),
    ("aim_x_m", -1.0, 3.0, False),
    ("min_window_s", 0.0, 1.0, False),
)


# --------------------------------------------------------------------------------------------
# randomness


def stable_hash(name: str) -> int:
    """Process-independent 32-bit hash of a thrower name (zlib.crc32 of its UTF-8 bytes)."""
    return zlib.crc32(name.encode("utf-8")) & 0xFFFFFFFF


def _check_key(seed: int, trial: int) -> None:
    for label, v in (("seed", seed), ("trial", trial)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 0 <= v < _MAX_SEED:
            raise ValueError(f"{label} must be an integer in [0, 2**32), got {v!r}")


def _seed_sequence(seed: int, thrower: str, trial: int) -> np.random.SeedSequence:
    _check_key(seed, trial)
    return np.random.SeedSequence([int(seed), stable_hash(thrower), int(trial)])


def throw_rng(seed: int, thrower: str, trial: int) -> np.random.Generator:
    """The generator the throw itself is drawn from (depends only on the three keys)."""
    return np.random.default_rng(_seed_sequence(seed, thrower, trial))


def trial_rng(seed: int, thrower: str, trial: int, stream: int) -> np.random.Generator:
    """Independent per-trial generator for other randomness, one ``stream`` id per consumer.

    The ``stream``-th child of the throw's SeedSequence: independent of the throw's own draws
    and of every other stream, and like them a function of (seed, thrower, trial) only.
    """
    if isinstance(stream, bool) or not isinstance(stream, (int, np.integer)) or stream < 0:
        raise ValueError(f"stream must be a non-negative integer, got {stream!r}")
    parent = _seed_sequence(seed, thrower, trial)
    return np.random.default_rng(
        np.random.SeedSequence(parent.entropy, spawn_key=(int(stream),))
    )


# --------------------------------------------------------------------------------------------
# sampling


def sample_release(
    cfg: ThrowerConfig, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Draw one release ``(p0, v0, spin_rad_s, yaw_deg)`` from ``cfg`` using ``rng``.

    Always consumes the same fixed block of variates (see the module docstring).
    """
    u = rng.random(_N_UNIFORM)
    n = rng.standard_normal(_N_NORMAL)

    lo, hi = cfg.yaw_range_deg
    if cfg.fixed_yaw:
        yaw_cmd = cfg.yaw_deg
    elif cfg.right_fraction == -1.0:
        yaw_cmd = lo + (hi - lo) * u[1]
    elif u[0] < cfg.right_fraction:
        yaw_cmd = lo * (1.0 - u[1])  # right side: [yaw_min, 0]
    else:
        yaw_cmd = hi * u[1]  # left side: [0, yaw_max]
    yaw = yaw_cmd + cfg.yaw_std_deg * n[0]

    elev = float(np.clip(cfg.elevation_deg + cfg.elevation_std_deg * n[2], -80.0, 80.0))
    p0 = np.array(
        [
            cfg.release_distance_m + cfg.release_distance_std_m * n[3],
            cfg.release_lateral_m + cfg.release_lateral_std_m * n[4],
            cfg.release_height_m + cfg.release_height_std_m * n[5],
        ]
    )
    yr = math.radians(yaw)
    if cfg.aimed:
        # horizontal path length to the aim plane, and the gravity-only speed that puts the
        # ball at the (noisy) aim height there; a too-flat angle throws as high as it can
        path = max(p0[0] - cfg.aim_x_m, 0.1) / max(math.cos(yr), 0.1)
        z_aim = cfg.aim_height_m + cfg.aim_height_std_m * n[8]
        rise = max(p0[2] + math.tan(math.radians(elev)) * path - z_aim, 0.05)
        nominal = path * math.sqrt(-GRAVITY[2] / (2.0 * rise))
    else:
        nominal = cfg.speed_mps
    speed = max(nominal + cfg.speed_std_mps * n[1], 0.05 * nominal)
    dirn = np.array([-math.cos(yr), math.sin(yr), 0.0])
    v0 = speed * dirn + np.array([0.0, 0.0, speed * math.tan(math.radians(elev))])

    spin = _spin(cfg, dirn, n[6], n[7])
    return p0, v0, spin, math.degrees(math.atan2(v0[1], -v0[0]))


def _spin(cfg: ThrowerConfig, dirn: np.ndarray, n_rate: float, n_roll: float) -> np.ndarray:
    """Spin (rad/s, (3,)) for horizontal travel direction ``dirn`` from two standard normals:
    backspin axis u x z, rolled about u (Rodrigues; u is perpendicular to the axis)."""
    axis = np.cross(dirn, [0.0, 0.0, 1.0])
    roll = math.radians(cfg.spin_axis_std_deg * n_roll)
    axis = axis * math.cos(roll) + np.cross(dirn, axis) * math.sin(roll)
    return 2.0 * math.pi * (cfg.spin_mean_rps + cfg.spin_std_rps * n_rate) * axis


def _replayed_release(
    cfg: ThrowerConfig, rng: np.random.Generator, trial: int, rec
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Release ``trial`` of ``rec`` (``cfg.recorded()``); its spin, when the recording has none,
    drawn from ``cfg``'s spin distribution with ``rng`` (the same variates :func:`sample_release`
    uses)."""
    if not 0 <= trial < rec.count:
        raise ValueError(f"thrower.replay_path holds {rec.count} releases; trial {trial} is beyond them")
    rng.random(_N_UNIFORM)
    n = rng.standard_normal(_N_NORMAL)
    p0, v0 = rec.positions[trial].copy(), rec.velocities[trial].copy()
    yaw = math.degrees(math.atan2(v0[1], -v0[0]))
    if rec.spins is not None:
        spin = rec.spins[trial].copy()
    else:
        h = math.hypot(v0[0], v0[1])
        dirn = np.array([v0[0] / h, v0[1] / h, 0.0]) if h > 0 else np.array([-1.0, 0.0, 0.0])
        spin = _spin(cfg, dirn, n[6], n[7])
    return p0, v0, spin, yaw


# --------------------------------------------------------------------------------------------
# intercept prediction


@dataclass(frozen=True)
class InterceptWindow:
    """Predicted crossing of the workspace, per throw (arrays of shape (N,) / (N, 3))."""

    reachable: np.ndarray  # bool
    t0: np.ndarray  # s, first in-reach time (nan if never in reach)
    t1: np.ndarray  # s, last in-reach time (nan if never)
    in_reach_s: np.ndarray  # s, total time in reach (0 if never)
    pos: np.ndarray  # (N, 3) intercept position (closest approach when unreachable)


def _violation(p: np.ndarray, ws: Workspace) -> tuple[np.ndarray, np.ndarray]:
    """(in_reach bool, violation m >= 0) for positions (..., 3)."""
    y_c = np.clip(p[..., 1], ws.rail_min_y, ws.rail_max_y)
    d = np.sqrt(
        (p[..., 0] - ws.shoulder_x) ** 2 + (p[..., 1] - y_c) ** 2 + (p[..., 2] - ws.shoulder_z) ** 2
    )
    viol = (
        np.maximum(ws.reach_min_m - d, 0.0)
        + np.maximum(d - ws.reach_max_m, 0.0)
        + np.maximum(ws.x_min_m - p[..., 0], 0.0)
        + np.maximum(ws.z_min_m - p[..., 2], 0.0)
    )
    inside = (
        (d >= ws.reach_min_m)
        & (d <= ws.reach_max_m)
        & (p[..., 0] >= ws.x_min_m)
        & (p[..., 2] >= ws.z_min_m)
    )
    return inside, viol


def intercept_windows(
    p0: np.ndarray,
    v0: np.ndarray,
    spin: np.ndarray,
    workspace: Workspace,
    ball: BallParams = LACROSSE,
    min_window_s: float | np.ndarray = MIN_WINDOW_S,
    dt: float = PREDICTION_DT_S,
    step_s: float = PREDICTION_STEP_S,
    horizon_s: float = PREDICTION_HORIZON_S,
) -> InterceptWindow:
    """Predict each throw's workspace crossing from release states ``p0, v0, spin`` (N, 3).

    RK4 steps of ``step_s`` (rounded to a multiple of ``dt``), sampled every ``dt`` by cubic
    Hermite interpolation of (p, v) between steps.
    """
    p = np.array(p0, dtype=float, ndmin=2)
    v = np.array(v0, dtype=float, ndmin=2)
    w = np.array(spin, dtype=float, ndmin=2)
    n = p.shape[0]
    sub = max(1, int(round(step_s / dt)))  # samples per step
    h = sub * dt
    max_steps = int(np.ceil(horizon_s / h))
    ps, vs = [p], [v]
    alive = np.ones(n, dtype=bool)  # not yet past the workspace at a step node
    for _ in range(max_steps):
        p, v = rk4_step(p, v, w, h, ball)
        ps.append(p)
        vs.append(v)
        falling_low = (p[:, 2] < workspace.z_min_m) & (v[:, 2] < 0.0)
        alive &= ~(falling_low | (p[:, 0] < workspace.x_min_m))
        if not alive.any():
            break
    P = np.stack(ps)  # (K + 1, N, 3) step nodes
    V = np.stack(vs)
    # cubic Hermite samples at fractions s = j / sub of each step, then the last node
    s = (np.arange(sub) / sub)[None, :, None, None]
    h00 = (1 + 2 * s) * (1 - s) ** 2
    h10 = s * (1 - s) ** 2
    h01 = s**2 * (3 - 2 * s)
    h11 = s**2 * (s - 1)
    fine = (
        h00 * P[:-1, None] + h10 * h * V[:-1, None] + h01 * P[1:, None] + h11 * h * V[1:, None]
    ).reshape(-1, n, 3)
    F = np.concatenate([fine, P[-1:]])  # (S, N, 3), sample i at t = i * dt
    S = F.shape[0]

    # a sample is live until the ball has passed x_min or is falling below z_min
    z = F[..., 2]
    falling = np.concatenate([np.zeros((1, n), dtype=bool), z[1:] < z[:-1]])
    gone = (F[..., 0] < workspace.x_min_m) | ((z < workspace.z_min_m) & falling)
    live = ~np.logical_or.accumulate(gone, axis=0)
    live[0] = True
    inside, viol = _violation(F, workspace)
    inside &= live

    any_in = inside.any(axis=0)
    i0 = np.argmax(inside, axis=0)
    i1 = S - 1 - np.argmax(inside[::-1], axis=0)
    in_reach_s = inside.sum(axis=0) * dt
    reachable = any_in & (in_reach_s >= np.asarray(min_window_s) - 1e-12)

    steps = np.arange(S)[:, None]
    mid = 0.5 * (i0 + i1)
    gap = np.where(inside, np.abs(steps - mid[None, :]), np.inf)
    i_mid = np.argmin(gap, axis=0)
    i_close = np.argmin(np.where(live, viol, np.inf), axis=0)
    idx = np.where(any_in, i_mid, i_close)
    pos = F[idx, np.arange(n)]

    t0 = np.where(any_in, np.round(i0 * dt, 12), np.nan)
    t1 = np.where(any_in, np.round(i1 * dt, 12), np.nan)
    return InterceptWindow(reachable=reachable, t0=t0, t1=t1, in_reach_s=in_reach_s, pos=pos)


# --------------------------------------------------------------------------------------------
# ledger


def _tuple3(a: np.ndarray) -> tuple[float, float, float]:
    return (float(a[0]), float(a[1]), float(a[2]))


def make_ledger(
    cfg: ThrowerConfig,
    seed: int,
    n_trials: int,
    workspace: Workspace,
    ball_params: BallParams = LACROSSE,
    start: int = 0,
) -> list[ThrowSpec]:
    """Throws ``start .. start + n_trials - 1`` of ``cfg`` under ``seed``."""
    if isinstance(n_trials, bool) or not isinstance(n_trials, (int, np.integer)) or n_trials < 0:
        raise ValueError(f"n_trials must be a non-negative integer, got {n_trials!r}")
    trials = range(int(start), int(start) + int(n_trials))
    rec = cfg.recorded()  # None unless replaying: loaded once per ledger
    releases = [_replayed_release(cfg, throw_rng(seed, cfg.name, t), t, rec) if rec is not None
                else sample_release(cfg, throw_rng(seed, cfg.name, t)) for t in trials]
    out: list[ThrowSpec] = []
    for c in range(0, len(releases), _CHUNK):
        chunk = releases[c : c + _CHUNK]
        win = intercept_windows(
            np.array([r[0] for r in chunk]),
            np.array([r[1] for r in chunk]),
            np.array([r[2] for r in chunk]),
            workspace,
            ball_params,
            cfg.min_window_s,
        )
        for j, (p0, v0, spin, yaw) in enumerate(chunk):
            ok = bool(win.reachable[j])
            pos = _tuple3(win.pos[j])
            out.append(
                ThrowSpec(
                    seed=int(seed),
                    thrower=cfg.name,
                    trial=trials[c + j],
                    release_pos=_tuple3(p0),
                    release_vel=_tuple3(v0),
                    spin=_tuple3(spin),
                    yaw_deg=float(yaw),
                    reachable=ok,
                    intercept_t0=float(win.t0[j]) if ok else math.nan,
                    intercept_t1=float(win.t1[j]) if ok else math.nan,
                    intercept_pos=pos,
                    throw_side="left" if pos[1] > 0.0 else "right",
                )
            )
    return out


def make_throw(
    cfg: ThrowerConfig,
    seed: int,
    trial: int,
    workspace: Workspace,
    ball_params: BallParams = LACROSSE,
) -> ThrowSpec:
    """Throw ``trial`` of ``cfg`` under ``seed`` (identical to the same row of any ledger)."""
    return make_ledger(cfg, seed, 1, workspace, ball_params, start=trial)[0]


def with_fixed_yaw(cfg: ThrowerConfig, yaw_deg: float) -> ThrowerConfig:
    """``cfg`` with a fixed commanded yaw (the yaw sweep); the name is kept."""
    return replace(cfg, yaw_deg=float(yaw_deg))
