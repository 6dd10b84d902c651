"""The trial loop's time source: simulated (sim) or monotonic wall time (hardware).

A backend owns its clock (``Backend.clock``); the loop asks it, never assumes:

* :class:`SimulatedClock` (``simulated = True``): time advances only when the backend steps its
  physics. The loop *charges* each controller call's compute time to the backend
  (``Backend.step(command, compute_time_s)``) and replays the ticks an overrun costs.
* :class:`WallClock` (``simulated = False``): time passes on its own. ``Backend.step(command)``
  sends the command at once and returns the observation at the next 75 Hz tick boundary; a call
  that returns after its tick's deadline is a real deadline miss, counted by the loop from the
  observations' stamps. Nothing is charged twice.

Times are seconds since the trial's release (``start()`` sets t = 0).
"""

from __future__ import annotations

import time
from typing import Protocol, runtime_checkable


@runtime_checkable
class Clock(Protocol):
    simulated: bool

    def start(self) -> None:
        """Set t = 0 (the throw's release)."""

    def now(self) -> float:
        """Seconds since ``start``."""

    def sleep_until(self, t: float) -> None:
        """Block until ``now() >= t`` (a simulated clock never blocks)."""


class SimulatedClock:
    """Time as the simulator advances it (``advance_to``); never blocks."""

    simulated = True

    def __init__(self) -> None:
        self._t = 0.0

    def start(self) -> None:
        self._t = 0.0

    def now(self) -> float:
        return self._t

    def advance_to(self, t: float) -> None:
        """Called by the simulator after each physics step (``t`` in s, non-decreasing)."""
        if t < self._t:
            raise ValueError(f"simulated time cannot go back: {t} < {self._t}")
        self._t = t

    def sleep_until(self, t: float) -> None:
        return None


class WallClock:
    """Monotonic wall time (``time.monotonic_ns``) since ``start``."""

    simulated = False

    def __init__(self) -> None:
        self._t0_ns = time.monotonic_ns()

    def start(self) -> None:
        self._t0_ns = time.monotonic_ns()

    def now(self) -> float:
        return (time.monotonic_ns() - self._t0_ns) * 1e-9

    def sleep_until(self, t: float) -> None:
        # sleep most of the way, then spin the last ~0.5 ms (time.sleep overshoots by ~50-100 us)
        while True:
            remaining = t - self.now()
            if remaining <= 0.0:
                return
            if remaining > 0.0015:
                time.sleep(remaining - 0.001)
