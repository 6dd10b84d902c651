"""Simulator speed: full catch episodes (throw, fixed joint trajectory, perception on), one core.

    python benchmarks/sim_speed.py [--out benchmarks/results/sim_speed.json] [--episodes 20]

Writes ``real_time_factor`` (simulated seconds per wall second, median over episodes),
``steps_per_s`` (physics steps per wall second) and, as a baseline measured in the same run,
the bare ``stepSimulation`` rate of the same world (no control, aerodynamics or perception).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np
import pybullet as p

from harness.ball import LACROSSE
from harness.protocols import CONTROL_PERIOD_S, Command
from harness.robot import load_robot
from harness.throws import ThrowerConfig, make_ledger
from sim.backend import PyBulletBackend, SimConfig

EPISODE_S = 1.6


def fixed_trajectory(robot, k: int) -> Command:
    """A smooth joint sweep (rail and shoulder), the same for every episode."""
    t = k * CONTROL_PERIOD_S
    w = 2 * np.pi / 1.6
    q = robot.home.copy()
    q[0] += 0.3 * np.sin(w * t)
    q[1] += 0.4 * np.sin(w * t)
    qd = np.zeros(7)
    qd[0] = 0.3 * w * np.cos(w * t)
    qd[1] = 0.4 * w * np.cos(w * t)
    return Command(q=q, qd=qd)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="benchmarks/results/sim_speed.json")
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--physics-rate", type=float, default=600.0)
    ap.add_argument("--solver-iterations", type=int, default=SimConfig().solver_iterations)
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    robot = load_robot()
    throws = make_ledger(ThrowerConfig(), 0, args.episodes, robot.workspace(), LACROSSE)
    backend = PyBulletBackend(SimConfig(physics_rate_hz=args.physics_rate, solver_iterations=args.solver_iterations), robot=robot)
    n_ticks = int(round(EPISODE_S / CONTROL_PERIOD_S))
    rtf, sps, resets = [], [], []
    for th in throws:
        t0 = time.perf_counter()
        backend.reset(th)
        t1 = time.perf_counter()
        for k in range(n_ticks):
            backend.step(fixed_trajectory(robot, k), compute_time_s=0.001)
            backend.ground_truth()
        t2 = time.perf_counter()
        resets.append(t1 - t0)
        rtf.append(EPISODE_S / (t2 - t0))
        sps.append(n_ticks * backend.substeps / (t2 - t1))
    # baseline: bare physics steps of the same world
    backend.reset(throws[0])
    n = n_ticks * backend.substeps
    t0 = time.perf_counter()
    for _ in range(n):
        p.stepSimulation(physicsClientId=backend.client)
    bare_sps = n / (time.perf_counter() - t0)
    backend.close()
    result = {
        "real_time_factor": float(np.median(rtf)),
        "real_time_factor_min": float(np.min(rtf)),
        "steps_per_s": float(np.median(sps)),
        "bare_step_simulation_per_s": float(bare_sps),
        "overhead_ratio": float(bare_sps / np.median(sps)),
        "reset_ms_median": float(np.median(resets) * 1e3),
        "episodes": len(throws),
        "episode_s": EPISODE_S,
        "physics_rate_hz": args.physics_rate,
        "solver_iterations": args.solver_iterations,
        "perception": "on (noisy stereo + EKF + occlusion ray casts)",
        "machine": platform.processor() or platform.machine(),
        "pybullet_api": p.getAPIVersion(),
    }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
