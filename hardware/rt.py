"""Real-time scheduling for the cell's periodic loops (the EGM endpoint thread, the emulators)."""

from __future__ import annotations

import os


def realtime(priority: int) -> bool:
    """SCHED_FIFO at ``priority`` for the calling thread (on Linux a thread is a task);
    False where not permitted (no CAP_SYS_NICE) or ``priority`` is 0. Every loop that asks for
    it blocks in ``select`` between cycles, and the kernel's RT throttling
    (sched_rt_runtime_us) bounds any runaway."""
    if priority <= 0 or not hasattr(os, "sched_setscheduler"):
        return False
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        return True
    except OSError:
        return False
