"""EGM loop benchmark: the hardware backend against the emulated IRC5 on loopback.

One emulated cell (``backend.emulated=true``), one throw's reset, then ``--seconds`` (60) of
75 Hz steps through the safety supervisor with a moving command (rail and A1 on sines, so the
250 Hz extrapolation and the limit filter run). Reported:

* missed EGM cycles: robot cycles answered by no EgmSensor before the next one (the emulator's
  count; goal 0), and seqno gaps seen by the endpoint;
* round trip: EgmRobot sent -> the EgmSensor answer received, at the emulator (median, p99, max);
* 75 Hz deadline misses: consecutive observation stamps more than 1.5 control periods apart.

    python benchmarks/egm_loop.py [--seconds 60] [--out benchmarks/results/egm_loop.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

from harness.protocols import CONTROL_PERIOD_S, Command
from harness.robot import load_robot
from harness.throws import ThrowerConfig, make_ledger

from hardware.backend import HardwareBackend
from hardware.config import HardwareConfig


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "egm_loop.json"))
    args = ap.parse_args()
    robot = load_robot()
    backend = HardwareBackend(HardwareConfig(emulated=True), robot=robot)
    try:
        throw = make_ledger(ThrowerConfig(), 0, 1, robot.workspace())[0]
        obs = backend.reset(throw)
        cell = backend.inner.cell
        before = cell.egm_stats()
        egm_before = backend.inner.endpoint.snapshot()
        q0 = np.asarray(obs.q, float).copy()
        stamps, faults = [], []
        t_end = obs.t + args.seconds
        wall0 = time.monotonic()
        while obs.t < t_end:
            w = 2 * np.pi * 0.5
            q, qd = q0.copy(), np.zeros(7)
            q[0] += 0.1 * np.sin(w * obs.t)
            qd[0] = 0.1 * w * np.cos(w * obs.t)
            q[1] += 0.2 * np.sin(w * obs.t)
            qd[1] = 0.2 * w * np.cos(w * obs.t)
            obs = backend.step(Command(q=q, qd=qd))
            stamps.append(obs.t)
            if obs.fault is not None:
                faults.append(obs.fault)
                break
        wall = time.monotonic() - wall0
        after = cell.egm_stats()
        egm = backend.inner.endpoint.snapshot()
        realtime = backend.inner.endpoint.realtime
    finally:
        backend.close()
    gaps = np.diff(np.asarray(stamps))
    result = {
        "seconds": args.seconds,
        "wall_s": wall,
        "ticks": len(stamps),
        "deadline_misses_75hz": int(np.sum(gaps > 1.5 * CONTROL_PERIOD_S)),
        "tick_interval_ms": {"median": float(np.median(gaps) * 1e3), "p99": float(np.quantile(gaps, 0.99) * 1e3),
                             "max": float(gaps.max() * 1e3)},
        "egm_cycles": after["cycles"] - before["cycles"],
        "missed_egm_cycles": after["missed"] - before["missed"],
        "emulator_late_cycles": after["late_cycles"] - before["late_cycles"],
        "round_trip_ms": {"median": after["rtt_median_s"] * 1e3, "p99": after["rtt_p99_s"] * 1e3,
                          "max": after["rtt_max_s"] * 1e3, "n": after["rtt_n"],
                          "note": "over the emulator's whole life (reset included)"},
        "endpoint": {k: egm[k] - egm_before.get(k, 0) for k in egm},
        "faults": faults,
        "conditions": {"machine": platform.machine(), "cpus": os.cpu_count(), "load_avg_1m_at_end": os.getloadavg()[0],
                       "endpoint_sched_fifo": realtime, "python": platform.python_version()},
    }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
