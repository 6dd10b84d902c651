"""The kinematic chain, written once over scalars, and its tracer into straight-line Python.

:func:`chain_pose` runs the URDF chain (:func:`compile_chain` of :func:`harness.urdf.parse_urdf_chain`)
over *scalars* (each rotation is three columns of three scalars) with the math module passed in:

* ``casadi`` + SX scalars: the symbolic FK behind ``RobotModel.casadi_fk`` (SX simplifies the
  URDF's zeros and ones away; the Function can be called on SX or MX);
* ``numpy`` + (B,) arrays: the batched ``RobotModel.fk_pose_batch``; ``jax.numpy`` tracers: the
  BGS pre-training (``RobotModel.head_pose_scalars``);
* a tracer (:class:`Tracer`) + symbolic placeholders: at load time the chain (and the geometric
  Jacobian, :func:`geometric_jacobian`) is traced once (:func:`trace_chain`) into straight-line
  Python over floats with the URDF constants folded in. That generated function is the
  single-config ``RobotModel.fk`` / ``RobotModel.jacobian`` (a few µs, where per-call numpy
  overhead on 3x3 matrices would cost tens of µs). ``fn.source`` shows the generated code.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from harness.urdf import JointSpec


@dataclass(frozen=True)
class ChainStep:
    """A precompiled joint: constant origin transform, then the joint motion."""

    name: str
    child: str
    q_index: int | None  # index into q, None for fixed joints
    kind: str
    trans: tuple[tuple[int, float], ...]  # nonzero components of the origin translation
    rot: tuple[tuple[float, ...], ...] | None  # origin rotation, None when identity
    axis_index: int | None  # 0/1/2 when the axis is +-x/y/z, else None (general axis)
    axis_sign: float
    axis: tuple[float, float, float]


def compile_chain(chain: list[JointSpec]) -> tuple[ChainStep, ...]:
    """The URDF joints as :class:`ChainStep` s: zero translations dropped, identity rotations
    and axis-aligned joint axes recognised (so the traced code skips them)."""
    steps = []
    qi = 0
    for j in chain:
        rot = np.array(j.rot)
        rot_c = None if np.allclose(rot, np.eye(3), atol=1e-15, rtol=0) else j.rot
        axis = np.array(j.axis)
        nz = np.flatnonzero(np.abs(axis) > 1e-12)
        aligned = j.kind != "fixed" and len(nz) == 1 and abs(abs(axis[nz[0]]) - 1.0) < 1e-12
        steps.append(ChainStep(
            name=j.name, child=j.child, q_index=None if j.kind == "fixed" else qi, kind=j.kind,
            trans=tuple((k, float(v)) for k, v in enumerate(j.xyz) if v != 0.0), rot=rot_c,
            axis_index=int(nz[0]) if aligned else None,
            axis_sign=float(np.sign(axis[nz[0]])) if aligned else 1.0, axis=j.axis,
        ))
        if j.kind != "fixed":
            qi += 1
    return tuple(steps)


def _rot_const(cols: list, C: tuple[tuple[float, ...], ...]) -> list:
    """cols(R) -> cols(R @ C) for a constant C (3x3 rows), skipping zero/unit entries."""
    out = []
    for j in range(3):
        col = None
        for k in range(3):
            c = C[k][j]
            if c == 0.0:
                continue
            term = cols[k] if c == 1.0 else [c * x for x in cols[k]]
            col = term if col is None else [a + b for a, b in zip(col, term)]
        out.append(col if col is not None else [0.0, 0.0, 0.0])
    return out


def chain_pose(q: Any, steps: tuple[ChainStep, ...], m: Any, want_frames: bool = False):
    """Forward kinematics over scalars.

    q: indexable of scalars (floats, (B,) numpy arrays or casadi SX/MX scalars); m: the math
    module for cos/sin (``math``, ``numpy`` or ``casadi``). Returns ``(p, cols, frames)`` with
    ``p`` the tip position (3 scalars), ``cols`` the tip rotation as three columns of three
    scalars (``cols[j][i] = R[i][j]``), and ``frames`` (when ``want_frames``) a list of
    ``(step, p, cols, axis_world)`` per joint, taken after the joint's motion (its child link
    frame); ``axis_world`` is the joint axis in world coordinates (None for fixed joints).
    """
    p = [0.0, 0.0, 0.0]
    cols = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    frames = []
    for st in steps:
        for k, v in st.trans:  # p += R @ xyz
            ck = cols[k]
            p = [p[0] + ck[0] * v, p[1] + ck[1] * v, p[2] + ck[2] * v]
        if st.rot is not None:
            cols = _rot_const(cols, st.rot)
        axis_w = None
        if st.kind == "revolute":
            th = q[st.q_index]
            c, s = m.cos(th), m.sin(th)
            if st.axis_sign < 0:
                s = -s
            a = st.axis_index
            if a is not None:  # R @ Rot(e_a, th): only the two other columns change
                i, j = (a + 1) % 3, (a + 2) % 3
                ci, cj = cols[i], cols[j]
                ni = [c * ci[0] + s * cj[0], c * ci[1] + s * cj[1], c * ci[2] + s * cj[2]]
                nj = [c * cj[0] - s * ci[0], c * cj[1] - s * ci[1], c * cj[2] - s * ci[2]]
                cols = list(cols)
                cols[i], cols[j] = ni, nj
                axis_w = [st.axis_sign * x for x in cols[a]]
            else:  # general axis: Rot = c I + s [u]x + (1 - c) u u^T
                u = st.axis
                K = ((0.0, -u[2], u[1]), (u[2], 0.0, -u[0]), (-u[1], u[0], 0.0))
                rk = _rot_const(cols, K)
                ru = _rot_const(cols, tuple(tuple(u[r] * u[cc] for cc in range(3))
                                            for r in range(3)))
                cols = [[c * cols[jj][ii] + s * rk[jj][ii] + (1 - c) * ru[jj][ii]
                         for ii in range(3)] for jj in range(3)]
                axis_w = [sum(cols[k][ii] * u[k] for k in range(3) if u[k] != 0.0)
                          for ii in range(3)]
        elif st.kind == "prismatic":
            d = q[st.q_index]
            u = st.axis
            axis_w = [sum(cols[k][ii] * u[k] for k in range(3) if u[k] != 0.0)
                      for ii in range(3)]
            p = [p[0] + axis_w[0] * d, p[1] + axis_w[1] * d, p[2] + axis_w[2] * d]
        if want_frames:
            frames.append((st, p, cols, axis_w))
    return p, cols, frames


def geometric_jacobian(p: list, frames: list) -> list[list]:
    """Rows of the (6, n) world geometric Jacobian of point ``p`` from ``chain_pose`` frames (scalars):
    revolute ``[z x (p - o); z]``, prismatic ``[z; 0]``."""
    rows: list[list] = [[] for _ in range(6)]
    for st, o, _, z in frames:
        if st.kind == "revolute":
            dx, dy, dz = p[0] - o[0], p[1] - o[1], p[2] - o[2]
            col = (z[1] * dz - z[2] * dy, z[2] * dx - z[0] * dz, z[0] * dy - z[1] * dx,
                   z[0], z[1], z[2])
        elif st.kind == "prismatic":
            col = (z[0], z[1], z[2], 0.0, 0.0, 0.0)
        else:
            continue
        for r in range(6):
            rows[r].append(col[r])
    return rows


class _Sym:
    """A traced scalar: running :func:`chain_pose` on these writes straight-line Python source.

    Constants stay Python floats and are folded (x*0 -> 0, x*1 -> x, x+0 -> x), so the
    generated code only holds the arithmetic the URDF's numbers actually need.
    """

    __slots__ = ("name", "tr")

    def __init__(self, name: str, tr: "Tracer"):
        self.name, self.tr = name, tr

    def __mul__(self, o):
        return self.tr.binop(self, "*", o)

    def __rmul__(self, o):
        return self.tr.binop(o, "*", self)

    def __add__(self, o):
        return self.tr.binop(self, "+", o)

    def __radd__(self, o):
        return self.tr.binop(o, "+", self)

    def __sub__(self, o):
        return self.tr.binop(self, "-", o)

    def __rsub__(self, o):
        return self.tr.binop(o, "-", self)

    def __neg__(self):
        return self.tr.emit(f"-{self.name}")


class Tracer:
    """Records operations on :class:`_Sym` scalars; doubles as the ``m`` math module."""

    def __init__(self):
        self.lines: list[str] = []

    def emit(self, src: str) -> _Sym:
        name = f"t{len(self.lines)}"
        self.lines.append(f"    {name} = {src}")
        return _Sym(name, self)

    @staticmethod
    def src(x) -> str:
        return x.name if isinstance(x, _Sym) else repr(float(x))

    def binop(self, a, op: str, b):
        fa, fb = not isinstance(a, _Sym), not isinstance(b, _Sym)
        if fa and fb:
            return {"*": a * b, "+": a + b, "-": a - b}[op]
        if op == "*":
            for c, x in ((a, b), (b, a)):
                if not isinstance(c, _Sym):
                    if c == 0.0:
                        return 0.0
                    if c == 1.0:
                        return x
                    if c == -1.0:
                        return -x
        elif op == "+":
            if fa and a == 0.0:
                return b
            if fb and b == 0.0:
                return a
        elif op == "-":
            if fb and b == 0.0:
                return a
            if fa and a == 0.0:
                return -b
        return self.emit(f"{self.src(a)} {op} {self.src(b)}")

    def cos(self, x):
        return self.emit(f"_cos({self.src(x)})")

    def sin(self, x):
        return self.emit(f"_sin({self.src(x)})")

    def compile(self, name: str, n_in: int, outputs: list) -> Any:
        """A Python function ``name(q_list) -> outputs`` (nested lists of floats)."""

        def nest(x) -> str:
            if isinstance(x, (list, tuple)):
                return "[" + ", ".join(nest(v) for v in x) + "]"
            return self.src(x)

        args = ", ".join(f"q{i}" for i in range(n_in))
        src = "\n".join([f"def {name}(q):", f"    {args}, = q", *self.lines,
                         f"    return {nest(outputs)}"])
        ns: dict[str, Any] = {"_cos": math.cos, "_sin": math.sin}
        exec(compile(src, f"<harness.robot.{name}>", "exec"), ns)  # noqa: S102 (own source)
        fn = ns[name]
        fn.source = src
        return fn


def trace_chain(steps: tuple[ChainStep, ...], n: int, jacobian: bool):
    """Straight-line float functions from :func:`chain_pose`: ``fk(q) -> [p, rows]`` or, with
    ``jacobian``, ``fkj(q) -> [p, rows, J rows]``."""
    tr = Tracer()
    q = [_Sym(f"q{i}", tr) for i in range(n)]
    p, cols, frames = chain_pose(q, steps, tr, want_frames=jacobian)
    out = [p, rows_of(cols)]
    if jacobian:
        out.append(geometric_jacobian(p, frames))
    return tr.compile("fk_jac" if jacobian else "fk", n, out)


def rows_of(cols: list) -> list[list]:
    return [[cols[0][i], cols[1][i], cols[2][i]] for i in range(3)]
