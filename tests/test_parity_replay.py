"""benchmarks/hw_parity.py's frame_replay judges the replayed ball as sim judges its own: the
proximity sensor's newest sample at each 75 Hz tick (500 Hz, 4 ms latency: sim's
``backend.proximity``) held for ``harness.metrics.hold_ticks`` ticks, so an excursion past the
volume's edge between two samples does not undo a catch, one the sensor sees does."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from harness.metrics import hold_ticks
from harness.protocols import CONTROL_PERIOD_S
from tests.benchmark_module import load_benchmark

SENSOR = {"rate_hz": 500.0, "latency_s": 0.004}


@pytest.fixture(scope="module")
def parity():
    return load_benchmark("hw_parity")


def _replay(ticks: int, entry_s: float, out: tuple[float, float] | None = None):
    """A sim trace of ``ticks`` ticks and a replay on 2 ms world steps (offset 0.7 ms from the
    sensor's grid, as a replay started at a tick is) in the volume from ``entry_s`` on, except
    over ``out`` = (start, end) s."""
    trace = SimpleNamespace(t=np.arange(ticks) * CONTROL_PERIOD_S)
    step_t = 0.0007 + np.arange(1, int(trace.t[-1] / 0.002) + 1) * 0.002
    inside = step_t >= entry_s
    if out is not None:
        inside &= ~((step_t >= out[0]) & (step_t < out[1]))
    return trace, step_t, inside


def test_sims_sensor_criterion_on_a_replayed_ball(parity):
    need = hold_ticks(CONTROL_PERIOD_S)
    entry = 0.1
    # the first step inside is at 0.1007 s; tick 8 (0.1067 s) reads the sample of 0.102 s: the first to see it
    first = 8
    assert parity.proximity_catch(*_replay(first + need, entry), SENSOR)
    assert not parity.proximity_catch(*_replay(first + need - 1, entry), SENSOR)  # the trace ends a tick too soon
    # tick 13 (0.1733 s) reads the sample of 0.168 s, i.e. the world step of 0.1667 s; the next
    # tick reads 0.1807 s: out for the step of 0.1687 s alone is unseen (sim's sensor misses it too)
    read = 0.1667
    assert parity.proximity_catch(*_replay(first + need, entry, (read + 0.0019, read + 0.0021)), SENSOR)
    # out for the step the tick reads: the hold starts again and is not confirmed by the trace's end
    assert not parity.proximity_catch(*_replay(first + need, entry, (read - 0.0001, read + 0.0001)), SENSOR)
    assert not parity.proximity_catch(*_replay(first + need, 10.0), SENSOR)  # never in
