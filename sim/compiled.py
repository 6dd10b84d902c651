"""Helpers of the simulator's compiled (numba) kernels: Python's own ``min`` / ``max`` semantics.

The kernels must give the bits the plain-Python model gave: no fastmath (numba's default), and
``min(a, b)`` / ``max(a, b)`` as Python evaluates them (the first argument unless the second is
strictly smaller / larger; this matters for signed zeros and NaN).
"""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True, inline="always")
def pymin(a, b):
    return b if b < a else a


@njit(cache=True, inline="always")
def pymax(a, b):
    return b if b > a else a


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
