"""The real-robot plugin: ``backend=hardware`` (ABB EGM cell), its drivers, safety layer and emulators.

Entry point ``agile_catching.plugins: hardware`` (pyproject.toml) -> :func:`register`. Layers:
``egm/`` (codec over abb-robot-client's messages, endpoint), ``tracker/``, ``sensor/``,
``thrower/``, ``rws.py``, ``safety.py`` (limit filter, watchdog, supervisor), ``backend.py``,
``emulate/`` (loopback emulators, ``python -m hardware.emulate``) and ``faultproxy.py``.
See docs/hardware.md.
"""

from __future__ import annotations

from harness.plugins import BACKEND, Registry


def register(registry: Registry) -> None:
    """Add the hardware backend (schema :class:`hardware.config.HardwareConfig`)."""
    from hardware.config import HardwareConfig

    registry.add(BACKEND, "hardware", target="hardware.backend.HardwareBackend", schema=HardwareConfig)
