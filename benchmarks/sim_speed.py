"""Simulator speed: full catch episodes (throw, fixed joint trajectory, perception on), one core.

    python benchmarks/sim_speed.py [--out benchmarks/results/sim_speed.json] [--episodes 20] [--rounds 5]
    python benchmarks/sim_speed.py --baseline d0ef07d      # + the same measurement on that commit
    python benchmarks/sim_speed.py --profile 25 [--old-path]   # cProfile's top 25 instead

Writes ``real_time_factor`` (simulated seconds per wall second, median over episodes, the reset
included), ``real_time_factor_cpu`` (the same per second of this process's CPU time: what one
dedicated core gives, less sensitive to other load on a shared machine), ``steps_per_s``
(physics steps per wall second) and, as a ceiling measured in the same run, the bare
``stepSimulation`` rate of the same world (no control, aerodynamics or perception). One warm-up
episode runs first, untimed (the compiled servo kernels load on their first call).

Every run measures this tree's three paths (``PATHS``) in each of ``--rounds`` fresh processes,
episode by episode interleaved, so that each sees the same machine load, each path's switches
set explicitly (so a baseline tree runs the same paths whatever its defaults): ``fast_flight``
(``backend.fast_flight=true``, the default since session 6: the ball stepped alone while it surely
cannot reach the robot, the world reset instead of reloaded), ``full_step`` (``fast_flight`` off,
``reuse_world`` on: the default before) and ``old_path`` (both off). The top-level figures are the
``fast_flight`` path's; ``speedup_over_old_path`` is the ratio of the medians,
``paired_speedup_over_old_path`` the median of the per-episode ratios (the figure least disturbed
by other load on a shared machine), and the same for ``full_step``.

``--baseline REV`` measures commit ``REV`` too (a temporary ``git worktree``; this script run
with that tree first on ``PYTHONPATH``, the same three paths), alternating current and baseline
``--rounds`` times so that both see the same machine load, and reports per path the ratio of the
medians (``speedup``, ``speedup_cpu``). ``--profile N``
prints the timed episodes' top N functions instead (cProfile, CPU time; of this checkout's code
unless ``PYTHONPATH`` names another checkout).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from harness.protocols import CONTROL_PERIOD_S, Command

ROOT = Path(__file__).resolve().parent.parent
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


FAST_PATH = {"fast_flight": True, "reuse_world": True}  # the backend's default (session 6 on)
FULL_STEP = {"fast_flight": False, "reuse_world": True}  # every tick in the main world (the default before)
OLD_PATH = {"fast_flight": False, "reuse_world": False}  # the full path, the world reloaded per trial
PATHS = {"fast_flight": FAST_PATH, "full_step": FULL_STEP, "old_path": OLD_PATH}  # name -> SimConfig keys


def measure(episodes: int, physics_rate: float, solver_iterations: int | None, profiler=None,
            sides: dict[str, dict] | None = None) -> dict[str, dict]:
    """Time ``episodes`` full episodes (after one untimed warm-up each) in this process, per side
    of ``sides`` (name -> SimConfig keys; default one side, ``current``, with the backend's
    defaults), the sides' episodes interleaved so that each sees the same machine load;
    ``profiler`` (a ``cProfile.Profile``) runs over the timed episodes only."""
    import pybullet as p

    from harness.ball import LACROSSE
    from harness.robot import load_robot
    from harness.throws import ThrowerConfig, make_ledger
    from sim.backend import PyBulletBackend, SimConfig

    robot = load_robot()
    throws = make_ledger(ThrowerConfig(), 0, episodes + 1, robot.workspace(), LACROSSE)
    base = {"physics_rate_hz": physics_rate}
    if solver_iterations is not None:
        base["solver_iterations"] = solver_iterations
    sides = sides or {"current": {}}
    backends = {name: PyBulletBackend(SimConfig(**base, **keys), robot=robot) for name, keys in sides.items()}
    n_ticks = int(round(EPISODE_S / CONTROL_PERIOD_S))
    times = {name: {"rtf": [], "rtf_cpu": [], "sps": [], "resets": [], "free": []} for name in sides}
    for i, th in enumerate(throws):
        if i == 1 and profiler is not None:
            profiler.enable()
        for name, backend in backends.items():
            t0, c0 = time.perf_counter(), time.process_time()
            backend.reset(th)
            t1 = time.perf_counter()
            for k in range(n_ticks):
                backend.step(fixed_trajectory(robot, k), compute_time_s=0.001)
                backend.ground_truth()
            t2, c2 = time.perf_counter(), time.process_time()
            if i == 0:
                continue  # warm-up
            m = times[name]
            m["resets"].append(t1 - t0)
            m["rtf"].append(EPISODE_S / (t2 - t0))
            m["rtf_cpu"].append(EPISODE_S / (c2 - c0))
            m["sps"].append(n_ticks * backend.substeps / (t2 - t1))
            m["free"].append(getattr(backend, "free_ticks", 0) / n_ticks)
    if profiler is not None:
        profiler.disable()
    out = {}
    for name, backend in backends.items():
        # ceiling: bare physics steps of the same world
        backend.reset(throws[1])
        n = n_ticks * backend.substeps
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(n):
            p.stepSimulation(physicsClientId=backend.client)
        bare_sps = n / (time.perf_counter() - t0)
        bare_sps_cpu = n / (time.process_time() - c0)
        backend.close()
        m = times[name]
        out[name] = {
            "real_time_factor": float(np.median(m["rtf"])),
            "real_time_factor_min": float(np.min(m["rtf"])),
            "real_time_factor_cpu": float(np.median(m["rtf_cpu"])),
            "steps_per_s": float(np.median(m["sps"])),
            "bare_step_simulation_per_s": float(bare_sps),
            "bare_real_time_factor_cpu": float(bare_sps_cpu / physics_rate),
            "overhead_ratio": float(bare_sps / np.median(m["sps"])),
            "reset_ms_median": float(np.median(m["resets"]) * 1e3),
            "free_tick_fraction": float(np.mean(m["free"])),
            "episodes": len(m["rtf"]),
        }
    if "old_path" in sides:  # the paired ratios: per episode, the same throw and load
        for name in sides:
            if name != "old_path":
                out[f"paired_{name}"] = {
                    "paired_speedup": float(np.median(np.divide(times[name]["rtf"], times["old_path"]["rtf"]))),
                    "paired_speedup_cpu": float(np.median(np.divide(times[name]["rtf_cpu"],
                                                                    times["old_path"]["rtf_cpu"]))),
                }
    return out


def _worker(tree: Path, args: argparse.Namespace) -> dict:
    """This script's measurement of ``PATHS`` in a fresh process with ``tree`` first on the
    import path, episodes interleaved."""
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", "--episodes", str(args.episodes),
           "--physics-rate", str(args.physics_rate)]
    if args.solver_iterations is not None:
        cmd += ["--solver-iterations", str(args.solver_iterations)]
    env = dict(os.environ, PYTHONPATH=str(tree))
    out = subprocess.run(cmd, env=env, cwd=tree, capture_output=True, text=True, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def _machine() -> dict:
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": model, "cpu_count": os.cpu_count(), "python": platform.python_version(),
            "load_average_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else None}


def _head(tree: Path) -> str:
    return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=tree, capture_output=True,
                          text=True).stdout.strip()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="benchmarks/results/sim_speed.json")
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--physics-rate", type=float, default=600.0)
    ap.add_argument("--solver-iterations", type=int, default=None, help="default: SimConfig's")
    ap.add_argument("--baseline", default=None, help="commit to measure too (before/after in one run)")
    ap.add_argument("--rounds", type=int, default=3, help="alternations of current and baseline")
    ap.add_argument("--profile", type=int, default=0, metavar="N",
                    help="profile the episodes (cProfile, CPU time) and print the top N functions "
                         "by own and by cumulative time instead of writing results")
    ap.add_argument("--old-path", action="store_true",
                    help="with --profile: profile the old path (backend.fast_flight=false, reuse_world=false)")
    ap.add_argument("--full-step", action="store_true",
                    help="with --profile: profile the full-step path (reuse_world on, fast_flight off)")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    if args.worker:
        print(json.dumps(measure(args.episodes, args.physics_rate, args.solver_iterations, sides=PATHS)))
        return
    if args.profile:
        import cProfile
        import pstats

        if not os.environ.get("PYTHONPATH"):  # this checkout's code, not an installed one's: run again
            os.execve(sys.executable, [sys.executable, *sys.argv], dict(os.environ, PYTHONPATH=str(ROOT)))

        profiler = cProfile.Profile(time.process_time)
        measure(args.episodes, args.physics_rate, args.solver_iterations, profiler,
                sides={"old_path": OLD_PATH} if args.old_path else
                {"full_step": FULL_STEP} if args.full_step else {"fast_flight": FAST_PATH})
        for key in ("tottime", "cumulative"):
            pstats.Stats(profiler).sort_stats(key).print_stats(args.profile)
        return
    import pybullet as p

    from sim.backend import SimConfig

    facts = {
        "episode_s": EPISODE_S,
        "physics_rate_hz": args.physics_rate,
        "solver_iterations": args.solver_iterations or SimConfig().solver_iterations,
        "perception": "on (noisy stereo + EKF + occlusion ray casts)",
        "pybullet_api": p.getAPIVersion(),
        "command": "python benchmarks/sim_speed.py " + " ".join(sys.argv[1:]),
    }
    machine_start = _machine()
    trees = {"current": ROOT} | ({"baseline": None} if args.baseline else {})
    runs: dict[str, list[dict]] = {side: [] for side in trees}
    work = Path(tempfile.mkdtemp(prefix="sim_speed_"))
    if args.baseline:
        trees["baseline"] = work / "baseline"
        subprocess.run(["git", "worktree", "add", "--detach", str(trees["baseline"]), args.baseline], cwd=ROOT,
                       check=True, capture_output=True)
    try:
        for _ in range(args.rounds):  # alternating, so that every tree sees the same machine load
            for side, tree in trees.items():
                runs[side].append(_worker(tree, args))
    finally:
        if args.baseline:
            subprocess.run(["git", "worktree", "remove", "--force", str(trees["baseline"])], cwd=ROOT,
                           capture_output=True)
        shutil.rmtree(work, ignore_errors=True)

    def medians(side: str, key: str) -> dict:
        rows = [r[key] for r in runs[side]]
        return {k: float(np.median([r[k] for r in rows])) for k in rows[0]}

    def summary(side: str) -> dict:
        out = {name: {"config": " ".join(f"backend.{k}={str(v).lower()}" for k, v in keys.items()) or "defaults",
                      **medians(side, name)} for name, keys in PATHS.items()}
        for name in PATHS:
            if name != "old_path":
                paired = medians(side, f"paired_{name}")
                out[name]["speedup_over_old_path"] = out[name]["real_time_factor"] / out["old_path"]["real_time_factor"]
                out[name]["speedup_over_old_path_cpu"] = (out[name]["real_time_factor_cpu"]
                                                          / out["old_path"]["real_time_factor_cpu"])
                # per round the median over episodes of (this path / old path) on the same throw
                out[name]["paired_speedup_over_old_path"] = paired["paired_speedup"]
                out[name]["paired_speedup_over_old_path_cpu"] = paired["paired_speedup_cpu"]
        return out

    current = summary("current")
    result = {
        **{k: v for k, v in current["fast_flight"].items() if k != "config"},
        **facts,
        "headline_path": "fast_flight (backend.fast_flight=true, the default)",
        "timing_basis": "real_time_factor: simulated s per wall s; real_time_factor_cpu: per CPU s of the "
                        "benchmark process (pinned to one core); medians over rounds of per-round medians",
        "paths": current,
        "current_commit": _head(ROOT),
        "rounds": args.rounds,
    }
    if args.baseline:
        base = summary("baseline")
        result["baseline"] = {"commit": args.baseline, "paths": base}
        result["speedup_over_baseline"] = {
            name: {"speedup": current[name]["real_time_factor"] / base[name]["real_time_factor"],
                   "speedup_cpu": current[name]["real_time_factor_cpu"] / base[name]["real_time_factor_cpu"]}
            for name in PATHS}
    result["per_round"] = runs
    result["machine"] = {**machine_start, "load_average_1min_end": _machine()["load_average_1min"]}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps({k: v for k, v in result.items() if k != "per_round"}, indent=2))


if __name__ == "__main__":
    main()
