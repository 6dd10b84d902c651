"""BGSController: the thin stateful shell around the pure two-tower policy (75 Hz adapter).

Per tick (``act``):

1. push the measured ``obs.q`` into the joint-position history (n_hist, 7), oldest row first;
   ``reset`` fills it with the first observation's q;
2. build the ball image (n_pred, 6): the predictor's (p, v) at ``obs.t + arch.pred_offsets_s``
   from ``obs.ball`` (position, velocity, stamp). Before perception has a track
   (``obs.ball is None``) the policy gets the **normalised zero** image, i.e. the mean predicted
   trajectory (the least informative in-distribution input; a raw zero image would read as "a
   ball resting at the world origin"), ``stats().mode`` is ``"no_ball"`` and nothing enters the
   ball statistics;
3. normalise both images with the frozen running statistics (clipped to ±obs_clip), run the
   policy — numpy (:class:`~controllers.bgs.policy.NumpyPolicy`, default) or a ``jax.jit``
   :func:`~controllers.bgs.policy.apply` (``inference="jax"``); both give the same numbers —
   to get q̇ = tanh(·)·qd_max·qd_scale;
4. integrate into a command against the *previous command*: q̇ clipped to ±qd_max, then
   acceleration-limited (|q̇ - q̇_prev| ≤ qdd_max·dt), q_cmd ← clip(q_cmd + q̇·dt, q_min, q_max),
   and the commanded velocity is the realised step (q_cmd_new - q_cmd)/dt, so a joint that hits
   a position bound stops there (the reward's acceleration/jerk penalties see that stop).

With ``update_normaliser=True`` (training rollouts) the controller accumulates the statistics
of what it observed since ``reset`` (a delta from zero, :meth:`observed_normaliser`), which the
trainer merges across workers; the statistics used for normalising stay frozen within a policy
evaluation.

Checkpoints (``.npz``): flat θ, the normaliser's arrays, the architecture as JSON, metadata as
JSON; written atomically (temporary file in the same folder, then ``os.replace``).
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import asdict, dataclass, field
from typing import Any

import jax
import numpy as np

from controllers.bgs import normaliser as nz
from controllers.bgs.limits import JointLimits
from controllers.bgs.policy import NumpyPolicy, PolicyArch, apply, num_params, params_from_flat
from harness.protocols import CONTROL_PERIOD_S, Command, ControllerStats, Observation
from harness.records import atomic_path

CHECKPOINT_FORMAT = 1
INFERENCE = ("numpy", "jax")

_apply_jit = jax.jit(apply)


def _clip(x: np.ndarray, lo: np.ndarray | float, hi: np.ndarray | float) -> np.ndarray:
    """np.clip without its dispatch overhead (~1 µs instead of ~2.5 µs per call at this size)."""
    return np.minimum(np.maximum(x, lo), hi)


# ----------------------------------------------------------------------------- checkpoints


@dataclass(frozen=True)
class Checkpoint:
    theta: np.ndarray  # (d,) float32
    normaliser: nz.Normaliser
    arch: PolicyArch
    metadata: dict[str, Any] = field(default_factory=dict)


def save_checkpoint(
    path: str | os.PathLike,
    theta: np.ndarray,
    normaliser: nz.Normaliser,
    arch: PolicyArch,
    metadata: dict[str, Any] | None = None,
) -> None:
    """Write ``path`` atomically (readers see the old file or the complete new one)."""
    theta = np.asarray(theta, dtype=np.float32).reshape(-1)
    if theta.shape != (num_params(arch),):
        raise ValueError(f"theta has {theta.size} entries, the architecture needs {num_params(arch)}")
    with atomic_path(os.fspath(path), suffix=".npz") as tmp:
        np.savez(
            tmp,
            format=np.int64(CHECKPOINT_FORMAT),
            theta=theta,
            arch_json=np.array(arch.to_json()),
            metadata_json=np.array(json.dumps(metadata or {}, sort_keys=True)),
            **nz.to_arrays(normaliser),
        )


def resolve_checkpoint(path: str | os.PathLike) -> str:
    """``path`` if it exists; a relative path is also tried from the repository root."""
    path = os.fspath(path)
    if os.path.exists(path):
        return path
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    candidate = os.path.join(root, path)
    if not os.path.isabs(path) and os.path.exists(candidate):
        return candidate
    raise FileNotFoundError(
        f"controller.checkpoint: {path!r} does not exist (train a policy first, or build the "
        "controller with BGSController.from_params)"
    )


def load_checkpoint(path: str | os.PathLike) -> Checkpoint:
    with np.load(os.fspath(path), allow_pickle=False) as z:
        fmt = int(z["format"])
        if fmt != CHECKPOINT_FORMAT:
            raise ValueError(f"{path}: checkpoint format {fmt}, this code reads {CHECKPOINT_FORMAT}")
        arch = PolicyArch.from_json(str(z["arch_json"]))
        theta = np.asarray(z["theta"], dtype=np.float32)
        if theta.shape != (num_params(arch),):
            raise ValueError(f"{path}: theta has shape {theta.shape}, its architecture needs ({num_params(arch)},)")
        return Checkpoint(theta, nz.from_arrays(dict(z)), arch, json.loads(str(z["metadata_json"])))


# ----------------------------------------------------------------------------- controller


class BGSController:
    """The learned catching policy as a :class:`harness.protocols.Controller`.

    ``robot`` needs the limit attributes of ``harness.robot.RobotModel`` (q_min, q_max, qd_max,
    qdd_max, jerk_max); ``predictor`` a ``predict(position, velocity, stamp, times) -> (p, v)``
    (``harness.ball.Predictor``). The architecture fields must match the checkpoint's.
    """

    def __init__(
        self,
        checkpoint: str,
        robot: Any,
        predictor: Any,
        n_hist: int = 8,
        n_pred: int = 16,
        pred_horizon_s: float = 1.0,
        hist_channels: tuple[int, ...] = (8, 8),
        ball_channels: tuple[int, ...] = (16, 8),
        kernel_size: int = 3,
        hidden: int = 16,
        qd_scale: float = 1.0,
        obs_clip: float = 5.0,
        inference: str = "numpy",
        update_normaliser: bool = False,
        name: str = "bgs",
    ) -> None:
        arch = PolicyArch(
            n_hist=n_hist,
            n_pred=n_pred,
            pred_horizon_s=pred_horizon_s,
            hist_channels=tuple(hist_channels),
            ball_channels=tuple(ball_channels),
            kernel_size=kernel_size,
            hidden=hidden,
            qd_scale=qd_scale,
            obs_clip=obs_clip,
        )
        checkpoint = resolve_checkpoint(checkpoint)
        ckpt = load_checkpoint(checkpoint)
        if ckpt.arch != arch:
            diff = {k: (v, getattr(ckpt.arch, k)) for k, v in asdict(arch).items() if getattr(ckpt.arch, k) != v}
            raise ValueError(f"controller architecture differs from checkpoint {checkpoint!r} (config, checkpoint): {diff}")
        self._setup(ckpt.theta, ckpt.normaliser, arch, robot, predictor, inference, update_normaliser, name)

    @classmethod
    def from_params(
        cls,
        theta: np.ndarray | jax.Array,
        normaliser: nz.Normaliser,
        arch: PolicyArch,
        robot: Any,
        predictor: Any,
        inference: str = "numpy",
        update_normaliser: bool = False,
        name: str = "bgs",
    ) -> BGSController:
        """A controller for parameters in memory (training rollouts)."""
        self = cls.__new__(cls)
        self._setup(theta, normaliser, arch, robot, predictor, inference, update_normaliser, name)
        return self

    def _setup(
        self,
        theta: np.ndarray | jax.Array,
        normaliser: nz.Normaliser,
        arch: PolicyArch,
        robot: Any,
        predictor: Any,
        inference: str,
        update_normaliser: bool,
        name: str,
    ) -> None:
        if inference not in INFERENCE:
            raise ValueError(f"controller.inference must be one of {INFERENCE}, got {inference!r}")
        self.name = name
        self.arch = arch
        self.inference = inference
        self.update_normaliser = bool(update_normaliser)
        self.limits = JointLimits.from_robot(robot)
        self.predictor = predictor
        self.normaliser = normaliser
        self.params = params_from_flat(theta, arch)
        self._numpy_policy = NumpyPolicy.from_params(self.params, arch) if inference == "numpy" else None
        self._dt = CONTROL_PERIOD_S
        self._offsets = arch.pred_offsets_s
        self._qd_out = self.limits.qd_max * arch.qd_scale
        self._qd_out_f32 = self._qd_out.astype(np.float32)
        self._dv = self.limits.qdd_max * self._dt
        self._qd_min = -self.limits.qd_max
        self._mean_j, self._std_j = nz.stats_mean_std(normaliser.joints)
        self._mean_b, self._std_b = nz.stats_mean_std(normaliser.ball)
        self._clip = arch.obs_clip
        self._ball_none = np.zeros(arch.n_pred * 6)  # normalised zero image: the mean trajectory
        self._hist = np.zeros((arch.n_hist, 7))
        self._ball = np.zeros((arch.n_pred, 6))
        self._q_cmd = np.zeros(7)
        self._qd_cmd = np.zeros(7)
        self._observed = nz.normaliser_init()
        self._stats = ControllerStats()

    # -- Controller protocol

    def reset(self, first: Observation) -> None:
        q = np.asarray(first.q, dtype=float)
        self._hist[:] = q
        self._q_cmd = np.clip(q, self.limits.q_min, self.limits.q_max)
        self._qd_cmd = np.zeros(7)
        self._observed = nz.normaliser_init()
        self._stats = ControllerStats(mode="no_ball")

    def act(self, obs: Observation) -> Command:
        t0 = time.perf_counter()
        qd_des = self.policy_velocity(obs)
        cmd = self._integrate(qd_des)
        self._stats.solve_times_s.append(time.perf_counter() - t0)
        self._stats.count("ok")
        return cmd

    def stats(self) -> ControllerStats:
        return self._stats

    def close(self) -> None:
        pass

    # -- pieces (public for tests and the trainer)

    def policy_velocity(self, obs: Observation) -> np.ndarray:
        """Observation assembly + normalisation + forward pass: the policy's q̇ (7,)."""
        hist = self._hist
        hist[:-1] = hist[1:]
        hist[-1] = obs.q
        hist_n = _clip((hist - self._mean_j) / self._std_j, -self._clip, self._clip).ravel()
        ball = obs.ball
        if ball is None:
            ball_n = self._ball_none
            rows = None
        else:
            p, v = self.predictor.predict(ball.position, ball.velocity, ball.stamp, obs.t + self._offsets)
            rows = self._ball
            rows[:, :3] = p
            rows[:, 3:] = v
            ball_n = _clip((rows - self._mean_b) / self._std_b, -self._clip, self._clip).ravel()
            self._stats.mode = "tracking"
        if self.update_normaliser:
            self._observed = nz.normaliser_update(self._observed, obs.q, rows)
        if self._numpy_policy is not None:
            return self._numpy_policy(hist_n, ball_n, self._qd_out)
        out = _apply_jit(
            self.params,
            hist_n.reshape(self.arch.n_hist, 7).astype(np.float32),
            ball_n.reshape(self.arch.n_pred, 6).astype(np.float32),
            self._qd_out_f32,
        )
        return np.asarray(out, dtype=float)

    def _integrate(self, qd_des: np.ndarray) -> Command:
        lim = self.limits
        qd = _clip(qd_des, self._qd_min, lim.qd_max)
        qd = _clip(qd, self._qd_cmd - self._dv, self._qd_cmd + self._dv)
        q_new = _clip(self._q_cmd + qd * self._dt, lim.q_min, lim.q_max)
        self._qd_cmd = (q_new - self._q_cmd) / self._dt
        self._q_cmd = q_new
        return Command(q=q_new.copy(), qd=self._qd_cmd.copy())

    def observed_normaliser(self) -> nz.Normaliser:
        """Statistics of the observations since ``reset`` (with ``update_normaliser=True``)."""
        return self._observed
