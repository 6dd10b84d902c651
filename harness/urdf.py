"""The URDF's kinematic chain: joints from the root link to a tip link (origins, axes, limits).

Parsed with the standard library's XML parser; :class:`harness.robot.RobotModel` is built from
it (and PyBullet loads the same file).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class JointSpec:
    """One URDF joint on the pedestal -> head chain (lengths m, angles rad)."""

    name: str
    kind: str  # "revolute" | "prismatic" | "fixed" ("continuous" is read as revolute)
    parent: str
    child: str
    xyz: tuple[float, float, float]  # origin translation in the parent link frame
    rot: tuple[tuple[float, ...], ...]  # origin rotation (3x3, rows), from rpy = Rz Ry Rx
    axis: tuple[float, float, float]  # unit axis in the joint (= child link) frame
    lower: float = -math.inf
    upper: float = math.inf
    velocity: float = math.inf
    effort: float = math.inf


def _floats(text: str | None, default: str) -> tuple[float, ...]:
    return tuple(float(v) for v in (text if text is not None else default).split())


def rpy_to_matrix(rpy: tuple[float, float, float]) -> np.ndarray:
    """URDF fixed-axis roll-pitch-yaw (rad) -> rotation matrix (3, 3), R = Rz(y) Ry(p) Rx(r)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = (math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y),
                              math.sin(y))
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def parse_urdf_chain(urdf_path: Path, tip_link: str) -> list[JointSpec]:
    """Joints from the URDF's root link to ``tip_link``, in order (root first)."""
    root = ET.parse(urdf_path).getroot()
    by_child: dict[str, JointSpec] = {}
    for j in root.findall("joint"):
        kind = j.get("type", "fixed")
        kind = "revolute" if kind == "continuous" else kind
        if kind not in ("revolute", "prismatic", "fixed"):
            raise ValueError(f"{urdf_path}: joint {j.get('name')!r}: unsupported type {kind!r}")
        origin = j.find("origin")
        xyz = _floats(origin.get("xyz") if origin is not None else None, "0 0 0")
        rpy = _floats(origin.get("rpy") if origin is not None else None, "0 0 0")
        axis_el = j.find("axis")
        axis = np.array(_floats(axis_el.get("xyz") if axis_el is not None else None, "1 0 0"))
        if kind != "fixed":
            n = float(np.linalg.norm(axis))
            if n < 1e-12:
                raise ValueError(f"{urdf_path}: joint {j.get('name')!r} has a zero axis")
            axis = axis / n
        lim = j.find("limit")
        kw: dict[str, float] = {}
        if lim is not None and kind != "fixed":
            if j.get("type") != "continuous":
                kw["lower"] = float(lim.get("lower", "-inf"))
                kw["upper"] = float(lim.get("upper", "inf"))
            kw["velocity"] = float(lim.get("velocity", "inf"))
            kw["effort"] = float(lim.get("effort", "inf"))
        spec = JointSpec(
            name=j.get("name"), kind=kind, parent=j.find("parent").get("link"),
            child=j.find("child").get("link"), xyz=tuple(xyz),
            rot=tuple(tuple(r) for r in rpy_to_matrix(rpy).tolist()), axis=tuple(axis.tolist()),
            **kw,
        )
        by_child[spec.child] = spec
    chain: list[JointSpec] = []
    link = tip_link
    while link in by_child:
        chain.append(by_child[link])
        link = by_child[link].parent
    if not chain:
        raise ValueError(f"{urdf_path}: link {tip_link!r} is not the child of any joint")
    return chain[::-1]
