"""The one module that touches ABB's EGM protobuf classes (``egm_pb2`` of ``abb-robot-client``).

Everything else speaks SI units and frozen dataclasses. Units on the wire are EGM's: arm joints
in degrees (deg/s for ``speedRef``), the linear rail as external axis 1 in mm (mm/s). Joint
order on our side is ``q = [rail, a1..a6]`` (:mod:`harness.protocols`).

``abb-robot-client`` is pinned (pyproject.toml) because ``egm_pb2`` lives in its private
``_egm_protobuf`` package; if a release moves it, this import is the only line to change.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from google.protobuf.message import DecodeError

from abb_robot_client._egm_protobuf import egm_pb2

N_ARM = 6
RAIL_MM_PER_M = 1000.0


class EgmDecodeError(ValueError):
    """A datagram that is not a complete, well-formed EGM message of the expected kind."""


def to_egm_units(q: np.ndarray) -> tuple[list[float], list[float]]:
    """q (7,) [m, rad x6] -> (arm joints (6,) deg, external axes (1,) mm). Works for velocities too."""
    q = np.asarray(q, dtype=float)
    return [math.degrees(float(x)) for x in q[1:]], [float(q[0]) * RAIL_MM_PER_M]


def from_egm_units(arm_deg, ext_mm) -> np.ndarray:
    """(arm joints (6,) deg, external axes (>= 1,) mm) -> q (7,) [m, rad x6]."""
    return np.array([float(ext_mm[0]) / RAIL_MM_PER_M] + [math.radians(float(x)) for x in arm_deg])


@dataclass(frozen=True)
class RobotFeedback:
    """One decoded ``EgmRobot`` (robot -> this PC), SI units."""

    seqno: int
    tm_ms: int  # header time stamp, ms (robot controller clock, wraps at 2**32)
    clock_us: int  # feedBack.time as microseconds (robot clock); tm_ms * 1000 when absent
    q: np.ndarray  # (7,) measured joints
    q_planned: np.ndarray | None  # (7,) what the controller is steering to
    motors_on: bool
    mci_running: bool  # the EGM motion (EGMRunJoint) is active
    rapid_running: bool
    convergence_met: bool
    utilization: float  # % of the EGM cycle used by the controller


@dataclass(frozen=True)
class SensorCommand:
    """One decoded ``EgmSensor`` (this PC -> robot), SI units."""

    seqno: int
    tm_ms: int
    q: np.ndarray  # (7,) planned joints
    qd: np.ndarray  # (7,) speedRef


def decode_robot(buf: bytes) -> RobotFeedback:
    """Bytes -> :class:`RobotFeedback`; raises :class:`EgmDecodeError` on anything incomplete."""
    msg = egm_pb2.EgmRobot()
    try:
        msg.ParseFromString(buf)
    except (DecodeError, RuntimeWarning, ValueError) as exc:
        raise EgmDecodeError(f"not an EgmRobot: {exc}") from None
    if not msg.HasField("header") or not msg.header.HasField("seqno"):
        raise EgmDecodeError("EgmRobot without header.seqno")
    if msg.header.mtype != egm_pb2.EgmHeader.MSGTYPE_DATA:
        raise EgmDecodeError(f"EgmRobot of message type {msg.header.mtype}, expected MSGTYPE_DATA")
    fb = msg.feedBack
    if len(fb.joints.joints) != N_ARM or len(fb.externalJoints.joints) < 1:
        raise EgmDecodeError(
            f"EgmRobot feedback has {len(fb.joints.joints)} joints and "
            f"{len(fb.externalJoints.joints)} external axes, expected {N_ARM} and >= 1 (the rail)"
        )
    q = from_egm_units(fb.joints.joints, fb.externalJoints.joints)
    if not np.all(np.isfinite(q)):
        raise EgmDecodeError("EgmRobot feedback is not finite")
    planned = None
    if len(msg.planned.joints.joints) == N_ARM and len(msg.planned.externalJoints.joints) >= 1:
        planned = from_egm_units(msg.planned.joints.joints, msg.planned.externalJoints.joints)
    clock_us = (fb.time.sec * 1_000_000 + fb.time.usec) if fb.HasField("time") else msg.header.tm * 1000
    return RobotFeedback(
        seqno=int(msg.header.seqno),
        tm_ms=int(msg.header.tm),
        clock_us=int(clock_us),
        q=q,
        q_planned=planned,
        motors_on=msg.motorState.state == egm_pb2.EgmMotorState.MOTORS_ON,
        mci_running=msg.mciState.state == egm_pb2.EgmMCIState.MCI_RUNNING,
        rapid_running=msg.rapidExecState.state == egm_pb2.EgmRapidCtrlExecState.RAPID_RUNNING,
        convergence_met=bool(msg.mciConvergenceMet),
        utilization=float(msg.utilizationRate),
    )


def encode_robot(
    seqno: int,
    tm_ms: int,
    clock_us: int,
    q: np.ndarray,
    q_planned: np.ndarray,
    motors_on: bool,
    mci_running: bool,
    rapid_running: bool,
    convergence_met: bool = False,
    utilization: float = 0.0,
) -> bytes:
    """An ``EgmRobot`` as an IRC5 sends it (used by the emulator)."""
    msg = egm_pb2.EgmRobot()
    msg.header.seqno = seqno & 0xFFFFFFFF
    msg.header.tm = tm_ms & 0xFFFFFFFF
    msg.header.mtype = egm_pb2.EgmHeader.MSGTYPE_DATA
    arm, ext = to_egm_units(q)
    msg.feedBack.joints.joints.extend(arm)
    msg.feedBack.externalJoints.joints.extend(ext)
    msg.feedBack.time.sec = clock_us // 1_000_000
    msg.feedBack.time.usec = clock_us % 1_000_000
    arm, ext = to_egm_units(q_planned)
    msg.planned.joints.joints.extend(arm)
    msg.planned.externalJoints.joints.extend(ext)
    msg.planned.time.sec = clock_us // 1_000_000
    msg.planned.time.usec = clock_us % 1_000_000
    msg.motorState.state = egm_pb2.EgmMotorState.MOTORS_ON if motors_on else egm_pb2.EgmMotorState.MOTORS_OFF
    msg.mciState.state = egm_pb2.EgmMCIState.MCI_RUNNING if mci_running else egm_pb2.EgmMCIState.MCI_STOPPED
    msg.mciConvergenceMet = bool(convergence_met)
    msg.rapidExecState.state = (
        egm_pb2.EgmRapidCtrlExecState.RAPID_RUNNING if rapid_running else egm_pb2.EgmRapidCtrlExecState.RAPID_STOPPED
    )
    msg.utilizationRate = float(utilization)
    return msg.SerializeToString()


def encode_sensor(seqno: int, tm_ms: int, q: np.ndarray, qd: np.ndarray) -> bytes:
    """An ``EgmSensor`` joint correction: planned joints ``q`` (7,) and ``speedRef`` ``qd`` (7,)."""
    msg = egm_pb2.EgmSensor()
    msg.header.seqno = seqno & 0xFFFFFFFF
    msg.header.tm = tm_ms & 0xFFFFFFFF
    msg.header.mtype = egm_pb2.EgmHeader.MSGTYPE_CORRECTION
    arm, ext = to_egm_units(q)
    msg.planned.joints.joints.extend(arm)
    msg.planned.externalJoints.joints.extend(ext)
    arm, ext = to_egm_units(qd)
    msg.speedRef.joints.joints.extend(arm)
    msg.speedRef.externalJoints.joints.extend(ext)
    return msg.SerializeToString()


def decode_sensor(buf: bytes) -> SensorCommand:
    """Bytes -> :class:`SensorCommand` (used by the emulator); :class:`EgmDecodeError` if incomplete.

    A message without ``speedRef`` (abb-robot-client's ``send_to_robot`` without ``speed_ref``)
    decodes with zero speed."""
    msg = egm_pb2.EgmSensor()
    try:
        msg.ParseFromString(buf)
    except (DecodeError, RuntimeWarning, ValueError) as exc:
        raise EgmDecodeError(f"not an EgmSensor: {exc}") from None
    if msg.header.mtype != egm_pb2.EgmHeader.MSGTYPE_CORRECTION:
        raise EgmDecodeError(f"EgmSensor of message type {msg.header.mtype}, expected MSGTYPE_CORRECTION")
    pl = msg.planned
    if len(pl.joints.joints) != N_ARM or len(pl.externalJoints.joints) < 1:
        raise EgmDecodeError(
            f"EgmSensor planned has {len(pl.joints.joints)} joints and "
            f"{len(pl.externalJoints.joints)} external axes, expected {N_ARM} and >= 1"
        )
    q = from_egm_units(pl.joints.joints, pl.externalJoints.joints)
    sr = msg.speedRef
    if len(sr.joints.joints) == N_ARM and len(sr.externalJoints.joints) >= 1:
        qd = from_egm_units(sr.joints.joints, sr.externalJoints.joints)
    else:
        qd = np.zeros(7)
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
        raise EgmDecodeError("EgmSensor is not finite")
    return SensorCommand(seqno=int(msg.header.seqno), tm_ms=int(msg.header.tm), q=q, qd=qd)
