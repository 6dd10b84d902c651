"""Simulator-change equivalence: the same fixed ledgers on two trees, per-trial records compared.

For changes to ``sim/`` that must not change outcomes (issue 14's speed work). Runs, in each
tree's own process (``python -m harness``), SQP (planner latency ``modelled``) and BGS on the
mechanical and hand-lob throwers, ``trials`` throws each, ``loop.latency_mode=modelled``, so no
decision depends on wall time; then compares every record field by field with
:func:`benchmarks.equivalence.compare` (floats bit for bit; wall-clock fields ignored). A float
field that differs is also reported with its largest relative difference.

    git worktree add --detach /tmp/base <commit>
    git worktree add --detach /tmp/cur HEAD    # or --current . (uncommitted changes included)
    nice -n 10 python benchmarks/sim_equivalence.py --baseline /tmp/base --current /tmp/cur \\
        --out benchmarks/results/sim_equivalence.json

Exit code 0 when every compared value is identical, 1 otherwise.

``--traces N`` adds both trees' per-tick observation traces (``TRACES``: N mechanical and N lob
throws, 140 ticks each, under five configurations -- the full step, ``fast_flight``, the old path,
sensors on the servo's tick grid with jittered / dropped / outlier frames, PD motors with the
rigid pocket and ideal sensors -- each with a fixed joint sweep and with commands computed from
the observations), compared bit for bit tick by tick, with the diagnostics per episode.

Records are compared on the full step (``backend.fast_flight=false`` in both trees, the path that
stays bit-identical; ``fast_flight``, the default since session 6, differs from it by float
round-off). ``--current-overrides KEY=VALUE ...`` runs the current tree with those Hydra overrides
(e.g. ``backend.fast_flight=true``: the default path's records against the baseline's full step);
``--baseline-overrides`` the baseline's (both ``backend.fast_flight=true``: the default path
against the baseline's default path, bit for bit for a change that keeps it).

``--ball-paths N`` adds, in the current tree, the ``fast_flight`` path (``backend.fast_flight=true``)
and the full step (``reuse_world`` on) each against the old one (both off) on the speed
benchmark's fixed joint sweep (``benchmarks/sim_speed.py``, N throws, 1.6 s each): per tick the
ball's position and velocity, the contact and pocket flags and the perception counters (the
commands do not depend on what either path observes, so the ball's state is compared on one and
the same arm motion).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from benchmarks.equivalence import READER, compare  # noqa: E402

OUTCOME_FIELDS = ("outcome", "caught", "catch_side", "catch_time_s")  # the trial's result, as a study counts it
JOBS = (
    ("sqp", ("controller.latency_mode=modelled",)),
    ("bgs", ()),
)


def run_tree(tree: Path, out: Path, trials: int, seed: int, throwers: str,
             overrides: tuple[str, ...] = ()) -> tuple[list[dict], float]:
    env = dict(os.environ, PYTHONPATH=str(tree), JAX_PLATFORMS="cpu")
    if not any(o.startswith("backend.fast_flight=") for o in overrides):
        overrides = ("backend.fast_flight=false", *overrides)  # the full step: the bit-identity reference
    t0 = time.perf_counter()
    for controller, extra in JOBS:
        cmd = [sys.executable, "-m", "harness", "-m", f"controller={controller}", f"thrower={throwers}",
               f"trials={trials}", f"seed={seed}", "loop.latency_mode=modelled", *extra, *overrides, "progress=false",
               f"hydra.sweep.dir={out / controller}"]
        with open(out.parent / f"{out.name}_{controller}.log", "w") as log:
            subprocess.run(cmd, cwd=tree, env=env, stdout=log, stderr=subprocess.STDOUT, check=True)
    wall = time.perf_counter() - t0
    rows_file = out.parent / f"{out.name}_rows.json"
    subprocess.run([sys.executable, "-c", READER, str(out), str(rows_file)], cwd=tree, env=env, check=True)
    return json.loads(rows_file.read_text()), wall


BALL_PATHS = r"""
import json, sys
import numpy as np
sys.path.insert(0, "benchmarks")
from sim_speed import EPISODE_S, fixed_trajectory
from harness.ball import LACROSSE
from harness.protocols import CONTROL_PERIOD_S
from harness.robot import load_robot
from harness.throws import ThrowerConfig, make_ledger
from sim.backend import PyBulletBackend, SimConfig
robot = load_robot()
throws = make_ledger(ThrowerConfig(), 0, int(sys.argv[1]), robot.workspace(), LACROSSE)
ticks = int(round(EPISODE_S / CONTROL_PERIOD_S))
def run(cfg):
    backend, out = PyBulletBackend(cfg, robot=robot), []
    for throw in throws:
        backend.reset(throw)
        rows, flags = [], []
        for k in range(ticks):
            backend.step(fixed_trajectory(robot, k), compute_time_s=0.001)
            g = backend.ground_truth()
            rows.append(np.concatenate([g.ball_pos, g.ball_vel]))
            flags.append([g.ball_in_pocket, g.touched_frame, g.touched_net, g.ball_on_floor])
        out.append((np.array(rows), flags, backend.diagnostics()["perception"], backend.free_ticks))
    backend.close()
    return out
old = run(SimConfig(fast_flight=False, reuse_world=False))
out = {}
for name, cfg in (("fast_flight", SimConfig(fast_flight=True)), ("full_step", SimConfig(fast_flight=False))):
    episodes = out[name] = []
    for (r0, f0, p0, _), (r1, f1, p1, free) in zip(old, run(cfg)):
        same = np.all(r0 == r1, axis=1)
        episodes.append({"max_position_difference_m": float(np.max(np.abs(r1[:, :3] - r0[:, :3]))),
                         "max_velocity_difference_mps": float(np.max(np.abs(r1[:, 3:] - r0[:, 3:]))),
                         "first_tick_differing": None if same.all() else int(np.argmin(same)),
                         "contact_flags_identical": f0 == f1, "perception_counters_identical": p0 == p1,
                         "free_tick_fraction": free / ticks})
print(json.dumps(out))
"""


def ball_paths(tree: Path, episodes: int) -> dict:
    """The fast_flight and the default path each against the old one in ``tree`` on the speed
    benchmark's sweep (see above): per path the summary and the per-episode rows."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    out = subprocess.run([sys.executable, "-c", BALL_PATHS, str(episodes)], cwd=tree, env=env,
                         capture_output=True, text=True, check=True).stdout
    paths = {}
    for name, per_episode in json.loads(out.strip().splitlines()[-1]).items():
        paths[name] = {"episodes": len(per_episode),
                       "max_position_difference_m": max(e["max_position_difference_m"] for e in per_episode),
                       "max_velocity_difference_mps": max(e["max_velocity_difference_mps"] for e in per_episode),
                       "contact_flags_identical": all(e["contact_flags_identical"] for e in per_episode),
                       "perception_counters_identical": sum(e["perception_counters_identical"] for e in per_episode),
                       "bit_identical_episodes": sum(e["first_tick_differing"] is None for e in per_episode),
                       "per_episode": per_episode}
    return paths


# Per-tick observation traces of the backend (written to an .npz per configuration and policy):
# every tick's observation (joint reading, stamp, proximity, ball estimate with its covariance) and
# ground truth (ball, head, contact flags), and per episode the diagnostics as JSON text.
TRACES = r"""
import json, math, sys
import numpy as np
from harness.ball import LACROSSE
from harness.protocols import CONTROL_PERIOD_S, Command
from harness.robot import load_robot
from harness.throws import ThrowerConfig, make_ledger
from sim.backend import PyBulletBackend, SimConfig
from sim.net import NetConfig
from sim.sensors import JointSensorConfig, ProximityConfig
from sim.servo import ActuatorConfig
from sim.stereo import PerceptionConfig
robot = load_robot()
n = int(sys.argv[2])
throws = (make_ledger(ThrowerConfig(), 0, n, robot.workspace(), LACROSSE)
          + make_ledger(ThrowerConfig(name="lob", speed_mps=3.0, elevation_deg=60.0), 1, n, robot.workspace(), LACROSSE))
CONFIGS = {
    "full_step": SimConfig(fast_flight=False), "fast_flight": SimConfig(fast_flight=True),
    "old_path": SimConfig(fast_flight=False, reuse_world=False),
    "sensor_grid": SimConfig(joint_sensor=JointSensorConfig(random_phase=False, period_s=0.002),
                             perception=PerceptionConfig(random_phase=True, latency_jitter_s=0.01, dropout_prob=0.05,
                                                         outlier_prob=0.05), proximity=ProximityConfig(rate_hz=1000.0)),
    "pd_rigid_ideal": SimConfig(actuator=ActuatorConfig(model="pd"), net=NetConfig(model="rigid"),
                                joint_sensor=JointSensorConfig(model="ideal"), proximity=ProximityConfig(model="truth")),
}
def sweep(k, obs):
    w, t = 2 * math.pi / 1.6, k * CONTROL_PERIOD_S
    q, qd = robot.home.copy(), np.zeros(7)
    q[0] += 0.3 * math.sin(w * t); q[1] += 0.4 * math.sin(w * t)
    qd[0] = 0.3 * w * math.cos(w * t); qd[1] = 0.4 * w * math.cos(w * t)
    return Command(q=q, qd=qd)
def reactive(k, obs):  # commands from what is observed: a difference there changes the motion
    q, qd = np.array(obs.q, dtype=float), np.zeros(7)
    if obs.ball is not None:
        q[0] = float(np.clip(obs.ball.position[1], -0.4, 0.4))
        q[1] = robot.home[1] + 0.2 * float(np.tanh(obs.ball.position[2] - 1.0))
    q[2:] = robot.home[2:]
    q[3] += 0.05 * bool(obs.proximity)
    return Command(q=q, qd=qd)
arrays = {}
for name, cfg in CONFIGS.items():
    for policy in (sweep, reactive):
        b, rows, diag = PyBulletBackend(cfg, robot=robot), [], []
        for th in throws:
            obs = b.reset(th)
            for k in range(140):
                obs = b.step(policy(k, obs), compute_time_s=0.001 + 0.0003 * (k % 3))
                g, e = b.ground_truth(), obs.ball
                row = [obs.t, *obs.q, *obs.qd, obs.joint_stamp, float(obs.proximity), *g.ball_pos, *g.ball_vel,
                       *g.head_pos, g.ball_in_pocket, g.touched_frame, g.touched_net, g.ball_on_floor]
                est = [math.nan] * 44 if e is None else [e.stamp, *e.position, *e.velocity, *e.covariance.ravel(),
                                                         e.n_measurements]
                rows.append(np.array(row + est, dtype=float))
            diag.append(json.dumps(b.diagnostics(), sort_keys=True, default=str))
        b.close()
        arrays[f"{name}/{policy.__name__}"] = np.array(rows)
        arrays[f"{name}/{policy.__name__}/diagnostics"] = np.array(diag)
np.savez(sys.argv[1], **arrays)
"""
TRACE_TICKS = 140


def traces(baseline: Path, current: Path, throws: int, work: Path) -> dict:
    """Per configuration and policy of ``TRACES``, both trees' per-tick traces compared bit for
    bit: ticks differing, the first (episode, tick), the largest relative difference of a float,
    and the episodes whose diagnostics (perception counters, ...) differ."""
    files = {}
    for side, tree in (("baseline", baseline), ("current", current)):
        files[side] = work / f"traces_{side}.npz"
        env = dict(os.environ, PYTHONPATH=str(tree))
        subprocess.run([sys.executable, "-c", TRACES, str(files[side]), str(throws)], cwd=tree, env=env,
                       capture_output=True, text=True, check=True)
    import numpy as np

    a, b = np.load(files["baseline"]), np.load(files["current"])
    out = {}
    for key in a.files:
        if key.endswith("/diagnostics"):
            continue
        x, y = a[key], b[key]
        same = np.all((x == y) | (np.isnan(x) & np.isnan(y)), axis=1)
        both = np.isfinite(x) & np.isfinite(y)
        rel = np.abs(x - y)[both] / np.maximum(np.abs(x[both]), 1e-300)
        first = None if same.all() else int(np.argmin(same))
        diag = [i for i, (p, q) in enumerate(zip(a[key + "/diagnostics"], b[key + "/diagnostics"])) if p != q]
        out[key] = {"ticks": int(len(same)), "ticks_differing": int((~same).sum()),
                    "first_differing": None if first is None else {"episode": first // TRACE_TICKS,
                                                                   "tick": first % TRACE_TICKS},
                    "max_relative_difference": float(rel.max(initial=0.0)), "episodes_diagnostics_differing": diag}
    return out


def max_relative(result: dict) -> dict:
    """Largest relative difference per differing float field (from the kept examples)."""
    out = {}
    for field, d in result["differences"].items():
        rel = [abs(e["baseline"] - e["current"]) / max(abs(e["baseline"]), 1e-300)
               for e in d["examples"]
               if isinstance(e["baseline"], float) and isinstance(e["current"], float)
               and math.isfinite(e["baseline"]) and math.isfinite(e["current"])]
        if rel:
            out[field] = max(rel)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", type=Path, required=True, help="checkout of the reference code")
    ap.add_argument("--current", type=Path, default=Path(__file__).resolve().parent.parent)
    ap.add_argument("--throwers", default="mechanical,hand_lob")
    ap.add_argument("--trials", type=int, default=30)
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--out", type=Path, default=None, help="JSON report (default: print only)")
    ap.add_argument("--current-overrides", nargs="*", default=[], metavar="KEY=VALUE",
                    help="Hydra overrides for the current tree's runs only, e.g. backend.fast_flight=true: "
                         "an opt-in path's records against the baseline's default ones")
    ap.add_argument("--baseline-overrides", nargs="*", default=[], metavar="KEY=VALUE",
                    help="Hydra overrides for the baseline tree's runs only, e.g. backend.fast_flight=true with the "
                         "same for the current tree: the default path against the baseline's default path")
    ap.add_argument("--ball-paths", type=int, default=0, metavar="N",
                    help="also compare the fast path with the old one on N speed-benchmark sweeps (current tree)")
    ap.add_argument("--traces", type=int, default=0, metavar="N",
                    help="also compare both trees' per-tick observation traces (N mechanical + N lob throws, "
                         "five configurations, a fixed sweep and an observation-driven policy)")
    args = ap.parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix="sim_equivalence_"))
    base, wall_b = run_tree(args.baseline.resolve(), work / "baseline", args.trials, args.seed, args.throwers,
                            tuple(args.baseline_overrides))
    cur, wall_c = run_tree(args.current.resolve(), work / "current", args.trials, args.seed, args.throwers,
                           tuple(args.current_overrides))
    result = compare(base, cur)
    identical = not result["differences"] and result["n_compared"] == len(base) == len(cur) > 0
    report = {"identical": identical, "baseline_tree": str(args.baseline), "current_tree": str(args.current),
              "jobs": [c for c, _ in JOBS], "throwers": args.throwers.split(","), "trials": args.trials,
              "seed": args.seed, "current_overrides": args.current_overrides,
              "baseline_overrides": args.baseline_overrides, "wall_s": {"baseline": round(wall_b, 1), "current": round(wall_c, 1)},
              "max_relative_difference": max_relative(result), "work_dir": str(work), **result}
    for job, j in sorted(result["per_job"].items()):
        print(f"{job}: {j['identical']}/{j['n']} identical, caught {j['caught_baseline']} -> {j['caught_current']}")
    for field, d in sorted(result["differences"].items()):
        print(f"  differs: {field}: {d['count']} trials, e.g. {d['examples'][0]}")
    outcome_fields = [f for f in result["differences"] if f in OUTCOME_FIELDS]
    report["outcome_fields_differing"] = outcome_fields
    print(("IDENTICAL" if identical else "DIFFERENT") + f": {result['n_compared']} trials compared; "
          f"outcome / catch fields differing: {outcome_fields or 'none'}")
    if args.ball_paths:
        report["ball_paths"] = ball_paths(args.current.resolve(), args.ball_paths)
        for name, paths in report["ball_paths"].items():
            print(f"ball paths ({name} vs old path, {paths['episodes']} sweeps): max |dp| "
                  f"{paths['max_position_difference_m']:.3g} m, max |dv| {paths['max_velocity_difference_mps']:.3g} m/s, "
                  f"contact flags identical: {paths['contact_flags_identical']}, bit-identical episodes "
                  f"{paths['bit_identical_episodes']}/{paths['episodes']}, perception counters identical "
                  f"{paths['perception_counters_identical']}/{paths['episodes']}")
    if args.traces:
        report["traces"] = found = traces(args.baseline.resolve(), args.current.resolve(), args.traces, work)
        for key, d in found.items():
            print(f"trace {key}: {d['ticks_differing']}/{d['ticks']} ticks differ (first {d['first_differing']}), "
                  f"max relative difference {d['max_relative_difference']:.3g}, diagnostics differing in "
                  f"{len(d['episodes_diagnostics_differing'])} episodes")
        identical = identical and not any(d["ticks_differing"] or d["episodes_diagnostics_differing"]
                                          for d in found.values())
        report["identical"] = identical
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(report, indent=2, default=str) + "\n")
    return 0 if identical else 1


if __name__ == "__main__":
    raise SystemExit(main())
