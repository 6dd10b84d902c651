"""Drop and throw tests of the lacrosse pocket (``backend.net.model=mesh``, :mod:`sim.net`).

    python benchmarks/net_response.py [--out FILE] [--rate HZ] [--backend sim|sim_shifted]
                                      [--model mesh|rigid] [--actuator servo|pd]

The pocket's material is the one ``conf/backend/<backend>.yaml`` configures (``net.*``).

A fixed head (the arm holds an IK pose: the servo actuator by default, near-rigid against the
ball, so only the pocket answers; PyBullet at ``--rate``) meets a ball launched
4 cm in front of the pocket at 1-8 m/s, at the centre, halfway out and near the rim (along the
head's short axis toward a sidewall and its long axis toward the scoop), and at 30 / 60 degrees
from the pocket's normal. Two head orientations: ``up`` (pocket opening facing up, the throw
along gravity: a drop) and ``facing`` (the home pose: the pocket faces the thrower, gravity
across it, as a motionless ``hold`` head meets a throw). Per case:

* ``e_normal``: rebound / impact velocity along the head's y axis (the pocket normal),
  ``e_speed``: the same for the speed, both where the ball's centre crosses the plane 2 mm
  before its first touch, inward and back out (interpolated between physics steps);
* ``max_deflection_m``: deepest penetration of the mesh's rest surface; ``contact_s``;
* ``first_touch``: ``net`` or ``frame``; ``in_volume_s``: how long the ball's first stay in the
  pocket's sensor volume (or in the mesh below it) lasted (a rebound's residence time: the
  basis of ``harness.metrics.HELD_S``); ``outcome``: what :mod:`harness.metrics` makes of the
  ``SETTLE_S`` trial of this motionless head (``caught``, ``bounce_out``, ``rim_hit``, ...).

Also the time-step convergence of the centre drop (600 / 1200 / 2400 Hz). Writes JSON (default
``benchmarks/results/net_response.json``) and prints the tables.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import platform
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet as p
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from harness.metrics import detect_catch, failure_outcome  # noqa: E402
from harness.protocols import EpisodeTrace, Outcome, ThrowSpec  # noqa: E402
from harness.robot import load_robot  # noqa: E402
from sim.backend import PyBulletBackend, SimConfig  # noqa: E402
from sim.net import NetConfig  # noqa: E402

DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "net_response.json"
CONF = Path(__file__).resolve().parents[1] / "conf"
SPEEDS = (1.0, 2.0, 3.0, 4.0, 5.5, 8.0)  # m/s at launch
LAUNCH_GAP_M = 0.04  # the ball starts this far (along its path) before touching the rest surface
SETTLE_S = 1.0
UP_HEAD_POS = (0.45, 0.0, 0.9)  # m, world: where the upward-facing head is held
PARKED = ThrowSpec(0, "net_response", 0, (0.0, 0.0, -5.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0,
                   True, 0.1, 0.2, (0.0, 0.0, 0.0), "left")  # a ball out of the way; placed by hand


@dataclass(frozen=True)
class ImpactResult:
    speed_mps: float  # launch speed
    impact_speed_mps: float  # relative to the head, where the ball crosses the touch plane
    e_normal: float  # rebound / impact velocity along head y at that plane (nan: never left)
    e_speed: float  # rebound / impact speed at that plane
    max_deflection_m: float
    contact_s: float  # first contact, first touch to release (physics-step resolution)
    first_touch: str  # "net" | "frame" | "" (no touch)
    in_volume_s: float  # first stay in the sensor volume (or deflecting the mesh below it)
    outcome: str  # what harness.metrics calls the trial of a motionless head (75 Hz ticks)


def head_pose(robot, facing: str) -> np.ndarray:
    """Joint configuration holding the head ``up`` (opening up) or ``facing`` (home pose)."""
    if facing == "facing":
        return robot.home.copy()
    q, ok = robot.ik(np.array(UP_HEAD_POS), np.array([0.0, 0.0, -1.0]), q0=robot.home)
    if not ok:
        raise RuntimeError("IK found no upward head pose")
    return q


def make_backend(rate: float = 600.0, net: NetConfig | None = None, robot=None,
                 actuator: str = "servo") -> PyBulletBackend:
    """A sim backend with the pocket model ``net``, perfect perception (none is needed) and
    the arm driven by ``actuator``: ``servo`` (kinematic, near-rigid against the ball: the head
    is held still, so only the pocket answers) or ``pd`` (PyBullet motors, which give a little)."""
    cfg = SimConfig(physics_rate_hz=rate, net=net or NetConfig(model="mesh"))
    cfg = dataclasses.replace(cfg, perception=dataclasses.replace(cfg.perception, perfect=True),
                              actuator=dataclasses.replace(cfg.actuator, model=actuator))
    return PyBulletBackend(cfg, robot=robot or load_robot())


def _crossing(ys: np.ndarray, vs: np.ndarray, plane: float, inward: bool, after: int = 0) -> tuple[int, np.ndarray | None]:
    """First index i >= after where ys crosses ``plane`` between samples i and i + 1 (inward:
    increasing), and the velocity interpolated there."""
    a, b = ys[after:-1], ys[after + 1:]
    hit = np.flatnonzero((a < plane) & (b >= plane) if inward else (a >= plane) & (b < plane))
    if not hit.size:
        return -1, None
    i = after + int(hit[0])
    f = (plane - ys[i]) / (ys[i + 1] - ys[i])
    return i, vs[i] + f * (vs[i + 1] - vs[i])


def impact(backend: PyBulletBackend, q: np.ndarray, speed: float, offset=(0.0, 0.0),
           angle_deg: float = 0.0, duration_s: float = SETTLE_S) -> ImpactResult:
    """Launch one ball at the held head ``q``: aimed at head-frame point (x, z) = ``offset`` of
    the rest surface, ``angle_deg`` from the head's y axis (tilted toward +x), ``speed`` m/s."""
    robot = backend.robot
    backend.reset(PARKED, q0=q)
    c, ball = backend.client, backend._ball_id
    hp, R = robot.fk(q)
    geom = backend.pocket.geom
    a = math.radians(angle_deg)
    d = np.array([math.sin(a), math.cos(a), 0.0])  # head frame
    x, z = offset
    xi = (2 * x - geom.x_min - geom.x_max) / (geom.x_max - geom.x_min)
    ze = (2 * z - geom.z_min - geom.z_max) / (geom.z_max - geom.z_min)
    y_rest = geom.tie_depth_m + (geom.depth_m - geom.tie_depth_m) * (1 - xi * xi) * (1 - ze * ze)
    touch = np.array([x, y_rest - backend.ball_params.radius_m, z])  # centre at first touch (flat)
    start = hp + R @ (touch - LAUNCH_GAP_M * d)
    p.resetBasePositionAndOrientation(ball, start.tolist(), [0, 0, 0, 1], physicsClientId=c)
    p.resetBaseVelocity(ball, (R @ d * speed).tolist(), [0, 0, 0], physicsClientId=c)
    pocket = backend.pocket
    pocket.take_contacts()
    n = int(round(duration_s * backend.physics_rate_hz))
    pos = np.empty((n + 1, 3))
    vel = np.empty((n + 1, 3))
    net = np.zeros(n + 1, dtype=bool)
    frame = np.zeros(n + 1, dtype=bool)
    pos[0], vel[0] = start, R @ d * speed
    for i in range(1, n + 1):
        backend._physics_step()
        pos[i] = p.getBasePositionAndOrientation(ball, physicsClientId=c)[0]
        vel[i] = p.getBaseVelocity(ball, physicsClientId=c)[0]
        touched = pocket.take_contacts()
        net[i], frame[i] = touched.net, touched.frame
    t = np.arange(n + 1) * backend.dt
    local = (pos - hp) @ R  # head is still: relative = absolute
    v_local = vel @ R
    inside = np.asarray(robot.in_pocket(pos, hp, R), dtype=bool)
    # the taxonomy of harness.metrics over the 75 Hz ticks of this motionless-head trial
    sub = backend.substeps
    ticks = slice(0, n + 1, sub)
    tick_net = np.array([net[max(0, k - sub + 1):k + 1].any() for k in range(0, n + 1, sub)])
    tick_frame = np.array([frame[max(0, k - sub + 1):k + 1].any() for k in range(0, n + 1, sub)])
    m = len(t[ticks])
    trace = EpisodeTrace(
        t=t[ticks], q_cmd=np.tile(q, (m, 1)), qd_cmd=np.zeros((m, 7)), q=np.tile(q, (m, 1)),
        qd=np.zeros((m, 7)), head_pos=np.tile(hp, (m, 1)), head_rot=np.tile(R, (m, 1, 1)),
        ball_pos=pos[ticks], ball_vel=vel[ticks], in_pocket=inside[ticks], proximity=inside[ticks],
        fault=np.zeros(m, dtype=bool), touched_frame=tick_frame, touched_net=tick_net,
    )
    outcome = Outcome.CAUGHT if detect_catch(trace).caught else failure_outcome(trace)
    nan = float("nan")
    touches = np.flatnonzero(net | frame)
    if not touches.size:
        return ImpactResult(speed, nan, nan, nan, 0.0, 0.0, "", 0.0, outcome.value)
    k0 = int(touches[0])
    first = "net" if net[k0] else "frame"
    free = np.flatnonzero(~(net | frame)[k0:])
    k1 = k0 + int(free[0]) if free.size else n + 1
    plane = touch[1] - 0.002
    i_in, v_in = _crossing(local[:, 1], v_local, plane, inward=True)
    i_out, v_out = _crossing(local[:, 1], v_local, plane, inward=False, after=max(i_in, 0) + 1)
    stay = inside | net
    gone = np.flatnonzero(~stay[int(np.argmax(stay)):]) if stay.any() else np.array([])
    in_volume = (gone[0] if gone.size else n + 1 - int(np.argmax(stay))) * backend.dt if stay.any() else 0.0
    v_in = v_in if v_in is not None else v_local[max(k0 - 1, 0)]
    return ImpactResult(
        speed_mps=speed,
        impact_speed_mps=float(np.linalg.norm(v_in)),
        e_normal=float(-v_out[1] / v_in[1]) if v_out is not None else nan,
        e_speed=float(np.linalg.norm(v_out) / np.linalg.norm(v_in)) if v_out is not None else nan,
        max_deflection_m=pocket.max_deflection_m if pocket.mesh else nan,
        contact_s=float((k1 - k0) * backend.dt),
        first_touch=first,
        in_volume_s=float(in_volume),
        outcome=outcome.value,
    )


def cases(geom, radius: float) -> list[tuple[str, tuple[float, float], float]]:
    """(label, (x, z) offset, angle) of the throw tests."""
    xr = geom.x_max - radius  # largest centre offsets that clear the frame's inner faces
    zr = geom.z_max - radius
    return [
        ("centre", (0.0, 0.0), 0.0),
        ("halfway to sidewall", (0.0, 0.5 * zr), 0.0),
        ("near sidewall", (0.0, 0.9 * zr), 0.0),
        ("halfway to scoop", (0.5 * xr, 0.0), 0.0),
        ("near scoop", (0.9 * xr, 0.0), 0.0),
        ("centre, 30 deg", (0.0, 0.0), 30.0),
        ("centre, 60 deg", (0.0, 0.0), 60.0),
    ]


def configured_net(backend: str = "sim", model: str | None = None) -> NetConfig:
    """The pocket of ``conf/backend/<backend>.yaml`` (its ``net`` section), ``model`` overridden."""
    with open(CONF / "backend" / f"{backend}.yaml") as f:
        values = yaml.safe_load(f).get("net", {})
    return NetConfig(**{**values, **({"model": model} if model else {})})


def convergence(net: NetConfig, actuator: str, speeds=(1.0, 3.0, 5.5, 8.0),
                rates=(600.0, 1200.0, 2400.0)) -> list[dict]:
    """The centre drop into the upward head at each physics rate."""
    robot = load_robot()
    q = head_pose(robot, "up")
    rows = []
    for rate in rates:
        b = make_backend(rate, net, robot, actuator)
        for v in speeds:
            r = impact(b, q, v, duration_s=0.4)
            rows.append({"rate_hz": rate, "speed_mps": v, "e_normal": r.e_normal,
                         "max_deflection_m": r.max_deflection_m, "contact_s": r.contact_s})
        b.close()
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--rate", type=float, default=600.0)
    ap.add_argument("--backend", default="sim", choices=("sim", "sim_shifted"))
    ap.add_argument("--model", default="mesh", choices=("mesh", "rigid"))
    ap.add_argument("--actuator", default="servo", choices=("servo", "pd"))
    args = ap.parse_args()
    t0 = time.perf_counter()
    robot = load_robot()
    net = configured_net(args.backend, args.model)
    backend = make_backend(args.rate, net, robot, args.actuator)
    rows = []
    for facing in ("up", "facing"):
        q = head_pose(robot, facing)
        for label, offset, angle in cases(backend.pocket.geom, backend.ball_params.radius_m):
            for v in SPEEDS:
                r = impact(backend, q, v, offset, angle)
                rows.append({"facing": facing, "case": label, "offset_m": list(offset), "angle_deg": angle,
                             **dataclasses.asdict(r)})
    backend.close()
    conv = convergence(net, args.actuator)
    out = {
        "benchmark": "net_response",
        "command": " ".join(["python benchmarks/net_response.py", *sys.argv[1:]]),
        "backend": args.backend,
        "net": dataclasses.asdict(net),
        "physics_rate_hz": args.rate,
        "actuator": args.actuator,
        "geometry": dataclasses.asdict(backend.pocket.geom),
        "ball": dataclasses.asdict(backend.ball_params),
        "cases": rows,
        "convergence": conv,
        "machine": {"python": platform.python_version(), "platform": platform.platform()},
        "wall_s": time.perf_counter() - t0,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1, default=float) + "\n")
    fmt = "{:>6} {:<20} {:>5} {:>7} {:>6} {:>6} {:>7} {:>7} {:>6} {:>7} {:>10}"
    print(fmt.format("facing", "case", "v", "v_in", "e_n", "e_v", "defl mm", "contact", "first", "in_vol", "outcome"))
    for r in rows:
        print(fmt.format(r["facing"], r["case"], f"{r['speed_mps']:.1f}", f"{r['impact_speed_mps']:.2f}",
                         f"{r['e_normal']:.3f}", f"{r['e_speed']:.3f}", f"{1e3 * r['max_deflection_m']:.1f}",
                         f"{1e3 * r['contact_s']:.1f}ms", r["first_touch"], f"{1e3 * r['in_volume_s']:.0f}ms",
                         r["outcome"]))
    print("\ntime-step convergence, centre drop (head up):")
    for r in conv:
        print(f"  {r['rate_hz']:>6.0f} Hz  v {r['speed_mps']:.1f} m/s  e_n {r['e_normal']:.4f}  "
              f"deflection {1e3 * r['max_deflection_m']:.2f} mm  contact {1e3 * r['contact_s']:.1f} ms")
    print(f"\nwrote {args.out} ({out['wall_s']:.1f} s)")


if __name__ == "__main__":
    main()
