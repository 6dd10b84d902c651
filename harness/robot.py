"""Robot model from the URDF (one source of truth). STUB: being written; see the robot issue."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Workspace:
    """Coarse catch workspace used to flag unreachable throws (m, world frame).

    The head can reach points whose distance from the shoulder line (the A2 axis point, which
    slides with the rail along y from ``rail_min_y`` to ``rail_max_y`` at x = ``shoulder_x``,
    z = ``shoulder_z``) lies in [reach_min_m, reach_max_m], in front of x_min_m, above z_min_m.
    """

    rail_min_y: float
    rail_max_y: float
    shoulder_x: float
    shoulder_z: float
    reach_min_m: float
    reach_max_m: float
    x_min_m: float
    z_min_m: float
