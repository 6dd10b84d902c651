"""The simulator's compiled (numba) kernels shared by its modules: Python's own ``min`` / ``max``
semantics, the free ball's flight and the bounds of ``fast_flight``'s gate (:mod:`sim.backend`).

The kernels that replace plain-Python arithmetic must give the bits it gave: no fastmath (numba's
default), and ``min(a, b)`` / ``max(a, b)`` as Python evaluates them (the first argument unless
the second is strictly smaller / larger; this matters for signed zeros and NaN). The free flight
(:func:`fly_ball`) stands in for PyBullet's own step and agrees with it to float round-off.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from harness.pocket_contact import pymax, pymin  # noqa: F401 -- Python's min / max, compiled (one home)


@njit(cache=True)
def aero_force_kernel(vx, vy, vz, wx, wy, wz, q, drag_coefficient, lift_scale, radius, scale):
    """:func:`harness.ball.aero_force_point` (the same operations in the same order, so the same
    bits) times ``scale`` (``backend.drag_scale``; 1 leaves the force's bits as they are);
    ``q`` = 1/2 rho A (N / (m/s)^2). Returns (Fx, Fy, Fz) N."""
    speed = math.sqrt(vx * vx + vy * vy + vz * vz)
    spin_rate = math.sqrt(wx * wx + wy * wy + wz * wz)
    kd = -q * drag_coefficient * speed
    fx, fy, fz = kd * vx, kd * vy, kd * vz
    if spin_rate > 1e-12 and speed > 1e-9:
        s = radius * spin_rate / speed
        cl = lift_scale / (2.022 + 0.981 / s)
        km = q * cl * speed / spin_rate
        fx += km * (wy * vz - wz * vy)
        fy += km * (wz * vx - wx * vz)
        fz += km * (wx * vy - wy * vx)
    if scale != 1.0:
        fx, fy, fz = scale * fx, scale * fy, scale * fz
    return fx, fy, fz


@njit(cache=True)
def fly_ball(state, n, dt, gravity_z, mass, q, drag_coefficient, lift_scale, radius, scale, out):
    """``n`` physics steps of a free ball (nothing but gravity and the air acting on it), the
    update PyBullet's ``stepSimulation`` makes after ``applyExternalForce`` of the aerodynamic
    force (:func:`aero_force_kernel` at the step's start velocity): semi-implicit Euler
    ``v += (g + F / m) dt; x += v dt``, the spin constant (a sphere: no torque, no gyroscopic
    term), the orientation turned by the spin over each step (exponential map, as Bullet's
    base-quaternion update). ``state`` (13,): position (3,) m, orientation quaternion (x, y, z,
    w), velocity (3,) m/s, spin (3,) rad/s, updated in place; ``out`` (n, 13) receives the state
    after each step. Agrees with PyBullet to float round-off (~1e-15 m over a 0.8 s flight:
    tests/test_sim_fast_flight.py), not bit for bit (Bullet rotates the base velocity through
    the orientation)."""
    wx, wy, wz = state[10], state[11], state[12]
    w = math.sqrt(wx * wx + wy * wy + wz * wz)
    half = 0.5 * w * dt
    if w > 1e-12:  # the step's rotation (the same every step: the spin is constant)
        k = math.sin(half) / w
        rx, ry, rz, rw = wx * k, wy * k, wz * k, math.cos(half)
    else:
        rx, ry, rz, rw = 0.0, 0.0, 0.0, 1.0
    for i in range(n):
        vx, vy, vz = state[7], state[8], state[9]
        fx, fy, fz = aero_force_kernel(vx, vy, vz, wx, wy, wz, q, drag_coefficient, lift_scale, radius, scale)
        vx += (fx / mass) * dt
        vy += (fy / mass) * dt
        vz += (gravity_z + fz / mass) * dt
        state[0] += vx * dt
        state[1] += vy * dt
        state[2] += vz * dt
        state[7], state[8], state[9] = vx, vy, vz
        ox, oy, oz, ow = state[3], state[4], state[5], state[6]  # r * o, normalised
        nx = rw * ox + rx * ow + ry * oz - rz * oy
        ny = rw * oy - rx * oz + ry * ow + rz * ox
        nz = rw * oz + rx * oy - ry * ox + rz * ow
        nw = rw * ow - rx * ox - ry * oy - rz * oz
        norm = math.sqrt(nx * nx + ny * ny + nz * nz + nw * nw)
        state[3], state[4], state[5], state[6] = nx / norm, ny / norm, nz / norm, nw / norm
        out[i, :] = state


# -- fast_flight's bounds (sim.backend): the plain-Python arithmetic of session 5, compiled -------


@njit(cache=True)
def segment_misses_box(start, end, lo, hi, margin):
    """True when the segment ``start`` -> ``end`` (3,) stays outside the box [lo, hi] (3,)
    grown by ``margin`` (m) on every side (slab test)."""
    t0, t1 = 0.0, 1.0
    for k in range(3):
        s, a, b = start[k], lo[k] - margin, hi[k] + margin
        d = end[k] - s
        if d == 0.0:
            if not (a <= s and s <= b):
                return True
            continue
        u, v = (a - s) / d, (b - s) / d
        if u > v:
            u, v = v, u
        t0, t1 = pymax(t0, u), pymin(t1, v)
        if t0 > t1:
            return True
    return False


@njit(cache=True)
def box_distance(point, lo, hi):
    """Distance (m) from ``point`` (3,) to the box [lo, hi] (3,) (0 inside)."""
    total = 0.0
    for k in range(3):
        d = pymax(pymax(lo[k] - point[k], 0.0), point[k] - hi[k])
        total += d * d
    return math.sqrt(total)


@njit(cache=True, inline="always")
def _dot(a, b):
    """sum(map(mul, a, b)) as Python evaluates it (left to right from 0)."""
    total = 0.0
    for i in range(len(a)):
        total += a[i] * b[i]
    return total


@njit(cache=True)
def joint_speed_bounds(qd, qdd_max, qd_max, horizon, out):
    """Per joint ``min(|qd| + qdd_max horizon, qd_max)`` (rad/s or m/s) into ``out`` (7,)."""
    for i in range(len(qd)):
        out[i] = pymin(abs(qd[i]) + qdd_max[i] * horizon, qd_max[i])


@njit(cache=True)
def ball_reach_and_gate(pos, vel, spin, head_pos, head_rot, qd, qdd_max, qd_max, box_lever, box_lo, box_hi, consts,
                        speeds):
    """The first stage of the free-ball gate (``PyBulletBackend._ball_surely_free``): the ball's
    ``reach`` over a tick (m: its speed and twice its aerodynamic plus gravity's acceleration,
    + 1 m/s^2, + a margin), and whether its centre stays outside the head-frame box
    [``box_lo``, ``box_hi``] (3,) (the pocket mesh's touch region and the sensor volumes) over
    the gate's horizon (True) or may enter it (False): its distance to the box, the head at
    ``head_pos`` (3,) with axes the columns of ``head_rot`` (3, 3), exceeds ``reach`` + the
    box's motion (``box_lever`` . the joint speed bounds x the horizon) + a margin.
    ``consts``: period s, gate horizon s, mass kg, 1/2 rho A, C_D, lift scale, radius m, drag
    scale, the box margin m, FREE_MARGIN_M, |g|. ``speeds`` (7,) receives the joint speed bounds
    over the gate horizon."""
    period, horizon, mass = consts[0], consts[1], consts[2]
    fx, fy, fz = aero_force_kernel(vel[0], vel[1], vel[2], spin[0], spin[1], spin[2], consts[3], consts[4],
                                   consts[5], consts[6], consts[7])
    accel = consts[10] + 2.0 * math.sqrt(fx * fx + fy * fy + fz * fz) / mass + 1.0
    speed = math.sqrt(vel[0] * vel[0] + vel[1] * vel[1] + vel[2] * vel[2])
    reach = speed * period + accel * period * period + consts[9]
    joint_speed_bounds(qd, qdd_max, qd_max, horizon, speeds)
    dx, dy, dz = pos[0] - head_pos[0], pos[1] - head_pos[1], pos[2] - head_pos[2]
    local = np.empty(3)
    for k in range(3):
        local[k] = dx * head_rot[0, k] + dy * head_rot[1, k] + dz * head_rot[2, k]
    clearance = reach + _dot(box_lever, speeds) * horizon + consts[8]
    return reach, box_distance(local, box_lo, box_hi) > clearance


@njit(cache=True)
def arm_boxes_clear(pos, qd, qdd_max, qd_max, horizon, span, reach, lever_max, arm_lo, arm_hi, base_lo, base_hi,
                    speeds):
    """The second stage of the free-ball gate: ``speeds`` (7,) <- the joint speed bounds over
    ``horizon`` s (:func:`joint_speed_bounds`), ``widest`` = ``reach`` + the farthest a robot
    point moves over ``span`` s (``lever_max`` . speeds x span), and whether the ball at
    ``pos`` is farther than ``widest`` from the moving links' box and than ``reach`` from the
    base's (m): (clear, widest)."""
    joint_speed_bounds(qd, qdd_max, qd_max, horizon, speeds)
    widest = reach + _dot(lever_max, speeds) * span
    clear = box_distance(pos, arm_lo, arm_hi) > widest and box_distance(pos, base_lo, base_hi) > reach
    return clear, widest


@njit(cache=True)
def sight_lines_miss_boxes(cams, ball, lever_max, speeds, span, margin, arm_lo, arm_hi, base_lo, base_hi):
    """Every camera's (rows of ``cams`` (k, 3)) segment to ``ball`` (3,) misses the moving
    links' box grown by ``widest`` = ``margin`` + the farthest a robot point moves over ``span``
    s (``lever_max`` . ``speeds`` x span) and the base's grown by ``margin`` (m): (clear, widest)."""
    widest = margin + _dot(lever_max, speeds) * span
    for i in range(cams.shape[0]):
        if not (segment_misses_box(cams[i], ball, arm_lo, arm_hi, widest)
                and segment_misses_box(cams[i], ball, base_lo, base_hi, margin)):
            return False, widest
    return True, widest
