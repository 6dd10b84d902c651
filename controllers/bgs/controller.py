"""BGSController: the thin stateful shell around the pure two-tower policy (75 Hz adapter).

Per tick (``act``):

1. assemble the policy's inputs with the framework's :class:`harness.policy_inputs.InputAssembler`
   (joint-position history (n_hist, 7) and the predicted ball image (n_pred, 6), normalised with
   the checkpoint's frozen statistics, clipped to ±obs_clip); before perception has a track the
   ball image is the normalised zero image and ``stats().mode`` is ``"no_ball"``;
2. run the policy — numpy (:class:`~controllers.bgs.policy.NumpyPolicy`, default) or a ``jax.jit``
   :func:`~controllers.bgs.policy.apply` (``inference="jax"``); both give the same numbers —
   to get q̇ = tanh(·)·qd_max·qd_scale;
3. integrate it into a command against the *previous command* with
   :func:`harness.limits.integrate_velocity` (q̇ clipped to ±qd_max, acceleration-limited,
   q clipped into the limits, the commanded velocity the realised step).

The input statistics are part of the policy (its checkpoint) and stay frozen while it runs.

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

from controllers.bgs import INFERENCE
from controllers.bgs import normaliser as nz
from controllers.bgs.policy import NumpyPolicy, PolicyArch, apply, num_params, params_from_flat
from harness.limits import JointLimits, integrate_velocity
from harness.policy_inputs import InputAssembler, InputScaling
from harness.protocols import CONTROL_PERIOD_S, Command, ControllerStats, Observation
from harness.records import atomic_path, open_npz

CHECKPOINT_FORMAT = 1

_apply_jit = jax.jit(apply)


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


def resolve_checkpoint(path: str | os.PathLike, key: str = "controller.checkpoint") -> str:
    """``path`` if it exists; a relative path is also tried from the repository root.
    ``key``: the config key that named it (in the error)."""
    path = os.fspath(path)
    if os.path.exists(path):
        return path
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    candidate = os.path.join(root, path)
    if not os.path.isabs(path) and os.path.exists(candidate):
        return candidate
    raise FileNotFoundError(
        f"{key}: {path!r} does not exist (train a policy first, or build the "
        "controller with BGSController.from_params)"
    )


def load_checkpoint(path: str | os.PathLike, key: str = "controller.checkpoint") -> Checkpoint:
    """A checkpoint written by :func:`save_checkpoint`; a missing, empty, damaged or foreign file
    raises ``harness.records.DamagedFile`` (a ValueError) naming ``key`` and the file."""
    remedy = f"point {key} at a checkpoint written by save_checkpoint (or re-export it)"
    with open_npz(os.fspath(path), f"policy checkpoint ({key})", remedy) as z:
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

    ``config`` (:class:`controllers.bgs.BGSControllerConfig`) names the checkpoint, whose
    architecture must match the config's; ``robot`` needs the limit attributes of
    ``harness.robot.RobotModel``; ``predictor`` a ``predict(position, velocity, stamp, times)
    -> BallPath`` (``harness.ball.Predictor``).
    """

    def __init__(self, config: Any, robot: Any, predictor: Any) -> None:
        arch = config.arch()
        checkpoint = resolve_checkpoint(config.checkpoint)
        ckpt = load_checkpoint(checkpoint)
        if ckpt.arch != arch:
            diff = {k: (v, getattr(ckpt.arch, k)) for k, v in asdict(arch).items() if getattr(ckpt.arch, k) != v}
            raise ValueError(f"controller architecture differs from checkpoint {checkpoint!r} (config, checkpoint): {diff}")
        self._setup(ckpt.theta, ckpt.normaliser, arch, robot, predictor, config.inference, config.name)

    @classmethod
    def from_params(
        cls,
        theta: np.ndarray | jax.Array,
        normaliser: nz.Normaliser,
        arch: PolicyArch,
        robot: Any,
        predictor: Any,
        inference: str = "numpy",
        name: str = "bgs",
    ) -> BGSController:
        """A controller for parameters in memory (training rollouts)."""
        self = cls.__new__(cls)
        self._setup(theta, normaliser, arch, robot, predictor, inference, name)
        return self

    def _setup(
        self,
        theta: np.ndarray | jax.Array,
        normaliser: nz.Normaliser,
        arch: PolicyArch,
        robot: Any,
        predictor: Any,
        inference: str,
        name: str,
    ) -> None:
        if inference not in INFERENCE:
            raise ValueError(f"controller.inference must be one of {INFERENCE}, got {inference!r}")
        self.name = name
        self.arch = arch
        self.inference = inference
        self.limits = JointLimits.from_robot(robot)
        self.predictor = predictor
        self.normaliser = normaliser
        self.params = params_from_flat(theta, arch)
        self._numpy_policy = NumpyPolicy.from_params(self.params, arch) if inference == "numpy" else None
        mean_j, std_j = nz.stats_mean_std(normaliser.joints)
        mean_b, std_b = nz.stats_mean_std(normaliser.ball)
        self.inputs = InputAssembler(arch.n_hist, arch.pred_offsets_s, predictor,
                                     InputScaling(mean_j, std_j, mean_b, std_b, arch.obs_clip))
        self._qd_out = self.limits.qd_max * arch.qd_scale
        self._qd_out_f32 = self._qd_out.astype(np.float32)
        self._command = Command(q=np.zeros(7), qd=np.zeros(7))
        self._stats = ControllerStats()

    # -- Controller protocol

    def reset(self, first: Observation) -> None:
        q = np.asarray(first.q, dtype=float)
        self.inputs.reset(q)
        self._command = Command(q=np.clip(q, self.limits.q_min, self.limits.q_max), qd=np.zeros(7))
        self._stats = ControllerStats(mode="no_ball")

    def take_over(self, recent: list[Observation], command: Command) -> None:
        """Start mid-trial, after ``reset``: a phased controller (controllers/hybrid) hands over
        with the observations of the ticks before this one (oldest first; they fill the joint
        history) and the command in force (integration continues from it, not from rest)."""
        for obs in recent[-self.arch.n_hist:]:
            self.inputs.assemble(obs)
        self._command = Command(q=np.clip(np.asarray(command.q, float), self.limits.q_min, self.limits.q_max),
                                qd=np.asarray(command.qd, float).copy())

    def act(self, obs: Observation) -> Command:
        t0 = time.perf_counter()
        qd_des = self.policy_velocity(obs)
        self._command = integrate_velocity(self._command, qd_des, self.limits, CONTROL_PERIOD_S)
        self._stats.solve_times_s.append(time.perf_counter() - t0)
        self._stats.count("ok")
        return self._command

    def stats(self) -> ControllerStats:
        return self._stats

    def close(self) -> None:
        pass

    # -- pieces (public for tests and the trainer)

    def policy_velocity(self, obs: Observation) -> np.ndarray:
        """Observation assembly + forward pass: the policy's q̇ (7,)."""
        x = self.inputs.assemble(obs)
        if x.tracking:
            self._stats.mode = "tracking"
        if self._numpy_policy is not None:
            return self._numpy_policy(x.joints, x.ball, self._qd_out)
        out = _apply_jit(
            self.params,
            x.joints.reshape(self.arch.n_hist, 7).astype(np.float32),
            x.ball.reshape(self.arch.n_pred, 6).astype(np.float32),
            self._qd_out_f32,
        )
        return np.asarray(out, dtype=float)
