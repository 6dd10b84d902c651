"""The PyBullet simulator plugin: the ``sim`` backend and the trace renderer.

Entry point ``agile_catching.plugins: sim`` (pyproject.toml) -> :func:`register`.
"""

from __future__ import annotations

from harness.plugins import BACKEND, TRACE_RENDERER, Registry


def register(registry: Registry) -> None:
    """Add the PyBullet backend (schema :class:`sim.backend.SimConfig`) and the GIF renderer."""
    from sim.backend import SimConfig

    registry.add(BACKEND, "sim", target="sim.backend.PyBulletBackend", schema=SimConfig)
    registry.add(TRACE_RENDERER, "pybullet", target="sim.render.render_trace_gif")
