"""The lacrosse head's geometry, one source for both backends: the rigid frame's collision boxes
(link ``lacrosse_frame`` of ``harness/assets/robot.urdf``) and the pocket opening they bound.

``sim`` gives the same boxes to PyBullet as rigid contact (sim/net.py) and hangs its compliant
mesh in the opening (:class:`PocketGeometry`); the emulated cell (hardware/emulate/world.py)
deflects its ball off the same boxes (:func:`sphere_box_contact`) before its kinematic pocket
can take it. Head frame (see robot.urdf): origin at the mouth centre, x along the shaft toward
the scoop, y into the pocket, z = x cross y; metres.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

FRAME_BOXES = ("scoop", "throat", "sidewall_left", "sidewall_right")  # collision names in the URDF


@dataclass(frozen=True)
class PocketGeometry:
    """The pocket opening and the mesh's rest shape, head frame, m (see sim/net.py)."""

    x_min: float
    x_max: float
    z_min: float
    z_max: float
    tie_depth_m: float  # y of the frame's lower edge, where the mesh is tied
    depth_m: float  # y of the rest shape's lowest point (the opening's centre)
    frame_link: str  # the URDF link holding the frame boxes

    def __post_init__(self) -> None:
        if not (self.x_min < self.x_max and self.z_min < self.z_max):
            raise ValueError(f"pocket opening is empty: x [{self.x_min}, {self.x_max}], z [{self.z_min}, {self.z_max}]")
        if not (0.0 <= self.tie_depth_m < self.depth_m <= 0.2):
            raise ValueError(
                f"pocket_mesh.depth_m must be in ({self.tie_depth_m}, 0.2] m (deeper than the frame's "
                f"lower edge at {self.tie_depth_m} m), got {self.depth_m}"
            )


@dataclass(frozen=True, eq=False)  # arrays: compare fields with numpy
class FrameBox:
    """One collision box of the frame link, in the head frame."""

    name: str  # the URDF collision's name ("" when it has none)
    centre: np.ndarray  # (3,) m
    rotation: np.ndarray  # (3, 3) box axes as columns, head frame
    half_extents: np.ndarray  # (3,) m, along the box's own axes


@dataclass(frozen=True, eq=False)
class BoxContact:
    """A sphere overlapping a box, head frame."""

    normal: np.ndarray  # (3,) unit, from the box toward the sphere centre
    penetration_m: float  # how far the sphere reaches into the box (> 0)
    point: np.ndarray  # (3,) m, the box surface point nearest the sphere centre


def _rpy_matrix(rpy: list[float]) -> np.ndarray:
    """URDF's fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def _origin(element) -> tuple[np.ndarray, np.ndarray]:
    """(xyz (3,), R (3, 3)) of an URDF element's ``<origin>`` (identity when absent)."""
    o = element.find("origin")
    xyz = [float(v) for v in (o.get("xyz", "0 0 0") if o is not None else "0 0 0").split()]
    rpy = [float(v) for v in (o.get("rpy", "0 0 0") if o is not None else "0 0 0").split()]
    return np.asarray(xyz), _rpy_matrix(rpy)


def _frame_link_name(yaml_path: Path | str) -> str:
    with open(yaml_path) as f:
        return str(yaml.safe_load(f)["pocket_mesh"]["frame_link"])


def load_frame_boxes(urdf_path: Path | str, yaml_path: Path | str) -> tuple[FrameBox, ...]:
    """Every collision box of the frame link (``robot.yaml`` ``pocket_mesh.frame_link``: scoop,
    throat, sidewalls and the shaft stub, what PyBullet gives sim), posed in the head frame
    through the fixed joint that carries the frame link."""
    frame_link = _frame_link_name(yaml_path)
    root = ET.parse(urdf_path).getroot()
    link = next((ln for ln in root.iter("link") if ln.get("name") == frame_link), None)
    if link is None:
        raise ValueError(f"{urdf_path}: no link {frame_link!r} (robot.yaml pocket_mesh.frame_link)")
    joint = next((j for j in root.iter("joint") if j.find("child").get("link") == frame_link), None)
    if joint is None or joint.get("type") != "fixed":
        raise ValueError(f"{urdf_path}: link {frame_link!r} must hang from the head by a fixed joint")
    j_xyz, j_rot = _origin(joint)
    boxes = []
    for col in link.iter("collision"):
        box = col.find("geometry/box")
        if box is None:
            raise ValueError(f"{urdf_path}: link {frame_link!r} collision {col.get('name')!r} is not a box")
        xyz, rot = _origin(col)
        size = np.asarray([float(v) for v in box.get("size").split()])
        boxes.append(FrameBox(name=col.get("name") or "", centre=j_xyz + j_rot @ xyz, rotation=j_rot @ rot,
                              half_extents=0.5 * size))
    if not boxes:
        raise ValueError(f"{urdf_path}: link {frame_link!r} has no collision boxes")
    return tuple(boxes)


def load_pocket_geometry(urdf_path: Path | str, yaml_path: Path | str) -> PocketGeometry:
    """Opening and tie line from the frame link's collision boxes (inner faces of the scoop,
    throat and sidewalls, which must be axis-aligned in the head frame; their lower edge), depth
    from ``robot.yaml`` ``pocket_mesh``."""
    with open(yaml_path) as f:
        spec = yaml.safe_load(f)["pocket_mesh"]
    frame_link = str(spec["frame_link"])
    named = {b.name: b for b in load_frame_boxes(urdf_path, yaml_path) if b.name in FRAME_BOXES}
    missing = set(FRAME_BOXES) - set(named)
    if missing:
        raise ValueError(f"{urdf_path}: link {frame_link!r} lacks collision boxes {sorted(missing)}")
    tilted = sorted(n for n, b in named.items() if not np.array_equal(b.rotation, np.eye(3)))
    if tilted:
        raise ValueError(f"{urdf_path}: link {frame_link!r} boxes {tilted} must be axis-aligned in the head frame")
    lo = {n: b.centre - b.half_extents for n, b in named.items()}
    hi = {n: b.centre + b.half_extents for n, b in named.items()}
    return PocketGeometry(
        x_min=float(hi["throat"][0]), x_max=float(lo["scoop"][0]),
        z_min=float(hi["sidewall_right"][2]), z_max=float(lo["sidewall_left"][2]),
        tie_depth_m=float(min(h[1] for h in hi.values())),
        depth_m=float(spec["depth_m"]), frame_link=frame_link,
    )


def sphere_box_contact(centre: np.ndarray, radius: float, box: FrameBox) -> BoxContact | None:
    """The overlap of a sphere (``centre`` (3,), head frame, ``radius`` m) with ``box``; None
    when they do not touch. A centre inside the box is pushed out through its nearest face."""
    local = box.rotation.T @ (np.asarray(centre, float) - box.centre)
    h = box.half_extents
    nearest = np.clip(local, -h, h)
    gap = local - nearest
    dist = float(np.linalg.norm(gap))
    if dist > 0.0:
        if dist >= radius:
            return None
        n_local, depth = gap / dist, radius - dist
    else:  # the centre inside the box: out through the face it is closest to
        room = h - np.abs(local)
        axis = int(np.argmin(room))
        n_local = np.zeros(3)
        n_local[axis] = 1.0 if local[axis] >= 0.0 else -1.0
        nearest = local.copy()
        nearest[axis] = n_local[axis] * h[axis]
        depth = float(room[axis]) + radius
    return BoxContact(normal=box.rotation @ n_local, penetration_m=float(depth),
                      point=box.centre + box.rotation @ nearest)
