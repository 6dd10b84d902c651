"""Render a saved trial as a GIF by replaying its :class:`EpisodeTrace` kinematically in PyBullet.

The ``sim`` plugin registers :func:`render_trace_gif` as the ``trace_renderer`` "pybullet"
(:mod:`harness.plugins`); ``python -m reports`` finds it through the registry, so the reports
never import PyBullet themselves.

Nothing is simulated: the robot URDF (``harness.robot.load_robot().urdf_path``, fixed base) is
put at the measured joints ``trace.q`` of each tick with ``resetJointState`` and a sphere (drawn
enlarged, ``BALL_RADIUS_M``) is placed at the recorded ``trace.ball_pos``; the frame is drawn by PyBullet's CPU
``ER_TINY_RENDERER`` in a DIRECT connection (headless, no GPU, no display). A small caption
(time, in-pocket flag, the given title) is drawn onto each frame with Pillow.

Camera: looking at the catching area from the robot's right-front, so the ball comes in from the
right of the image (the thrower is at +x) and the rail (world y) runs across it. On hardware the
ball's true path is unknown (NaN): the ball is then hidden.
"""

from __future__ import annotations

from pathlib import Path

import imageio.v2 as imageio
import numpy as np
from PIL import Image, ImageDraw, ImageFont

from harness.protocols import CONTROL_PERIOD_S, EpisodeTrace

BALL_RADIUS_M = 0.045  # drawn radius: a lacrosse ball (r = 32 mm) enlarged to stay visible at 320 px
_HIDDEN = (0.0, 0.0, -10.0)


def render_trace_gif(
    trace: EpisodeTrace,
    path: Path,
    *,
    width: int = 320,
    height: int = 240,
    stride: int = 2,
    title: str = "",
    camera_target: tuple[float, float, float] = (0.9, 0.0, 1.1),
    camera_distance: float = 2.6,
    camera_yaw: float = 25.0,
    camera_pitch: float = -15.0,
    fps: float | None = None,
    robot=None,
) -> Path:
    """Write ``path`` (a GIF of every ``stride``-th tick of ``trace``); returns ``path``.

    ``fps`` defaults to real time (75 Hz / stride). ``robot`` defaults to ``load_robot()``.
    Raises ValueError for an empty trace or a joint array of the wrong width.
    """
    import pybullet as pb

    from harness.robot import load_robot

    q = np.asarray(trace.q, dtype=float)
    ball = np.asarray(trace.ball_pos, dtype=float)
    if q.ndim != 2 or q.shape[0] == 0:
        raise ValueError(f"trace has no ticks to render (q shape {q.shape})")
    if stride < 1:
        raise ValueError(f"stride must be >= 1, got {stride}")
    robot = robot if robot is not None else load_robot()
    if q.shape[1] != robot.n_joints:
        raise ValueError(f"trace.q has {q.shape[1]} joints, the robot {robot.n_joints}")
    joints = [robot.pybullet_index[name] for name in robot.joint_names]
    t = np.asarray(trace.t, dtype=float)
    in_pocket = np.asarray(trace.in_pocket, dtype=bool)

    cid = pb.connect(pb.DIRECT)
    try:
        body = pb.loadURDF(str(robot.urdf_path), useFixedBase=True, physicsClientId=cid)
        _floor(pb, cid)
        vis = pb.createVisualShape(pb.GEOM_SPHERE, radius=BALL_RADIUS_M, rgbaColor=(1.0, 0.85, 0.1, 1.0),
                                   physicsClientId=cid)  # fmt: skip
        sphere = pb.createMultiBody(baseMass=0.0, baseVisualShapeIndex=vis, basePosition=_HIDDEN,
                                    physicsClientId=cid)  # fmt: skip
        view = pb.computeViewMatrixFromYawPitchRoll(
            cameraTargetPosition=camera_target, distance=camera_distance, yaw=camera_yaw,
            pitch=camera_pitch, roll=0.0, upAxisIndex=2, physicsClientId=cid,
        )
        proj = pb.computeProjectionMatrixFOV(fov=50.0, aspect=width / height, nearVal=0.05, farVal=20.0,
                                             physicsClientId=cid)  # fmt: skip
        frames = []
        for i in range(0, q.shape[0], stride):
            for j, qi in zip(joints, q[i], strict=True):
                pb.resetJointState(body, j, float(qi), physicsClientId=cid)
            pos = ball[i] if np.all(np.isfinite(ball[i])) else _HIDDEN
            pb.resetBasePositionAndOrientation(sphere, [float(x) for x in pos], (0, 0, 0, 1), physicsClientId=cid)
            _, _, rgba, _, _ = pb.getCameraImage(
                width, height, viewMatrix=view, projectionMatrix=proj,
                renderer=pb.ER_TINY_RENDERER, physicsClientId=cid,
            )
            img = np.reshape(np.asarray(rgba, dtype=np.uint8), (height, width, 4))[:, :, :3]
            ti = float(t[i]) if i < t.size else i * CONTROL_PERIOD_S
            text = " | ".join(x for x in (title, f"t = {ti:.2f} s", "in pocket" if in_pocket[i] else "") if x)
            frames.append(_caption(img, text))
    finally:
        pb.disconnect(physicsClientId=cid)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    duration = 1.0 / fps if fps else stride * CONTROL_PERIOD_S
    imageio.mimsave(path, frames, format="GIF", duration=duration, loop=0)
    return path


def _floor(pb, cid: int) -> None:
    """A flat grey floor slab (no pybullet_data dependency)."""
    vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=(4.0, 3.0, 0.005), rgbaColor=(0.82, 0.84, 0.86, 1.0),
                               physicsClientId=cid)  # fmt: skip
    pb.createMultiBody(baseMass=0.0, baseVisualShapeIndex=vis, basePosition=(1.5, 0.0, -0.005), physicsClientId=cid)
    # a thin line at the thrower's release distance, for orientation
    mark = pb.createVisualShape(pb.GEOM_BOX, halfExtents=(0.02, 1.0, 0.002), rgbaColor=(0.3, 0.3, 0.3, 1.0),
                                physicsClientId=cid)  # fmt: skip
    pb.createMultiBody(baseMass=0.0, baseVisualShapeIndex=mark, basePosition=(3.9, 0.0, 0.001), physicsClientId=cid)


def _font():
    try:
        return ImageFont.load_default(size=11)  # Pillow >= 10.1: a scalable default font
    except TypeError:
        return ImageFont.load_default()


def _caption(img: np.ndarray, text: str) -> np.ndarray:
    im = Image.fromarray(img)
    draw = ImageDraw.Draw(im)
    draw.rectangle((0, 0, im.width, 15), fill=(255, 255, 255))
    draw.text((3, 1), text.strip(), fill=(0, 0, 0), font=_font())
    return np.asarray(im)
