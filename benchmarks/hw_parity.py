"""Sim vs emulated-hardware parity (issue 13): the same throws on ``sim`` and on the loopback
emulators of ``backend=hardware``, first with no dead time on either side, then with 40 ms on both.

    python benchmarks/hw_parity.py                         # everything, then the JSON
    nice -n 10 python benchmarks/hw_parity.py --phase sim  # the simulated half (batch job)
    python benchmarks/hw_parity.py --phase hardware        # the real-time half, normal priority
    python benchmarks/hw_parity.py --phase analyse         # only benchmarks/results/hw_parity.json
    python -m reports /work/runs/d/parity/sim /work/runs/d/parity/hardware --out /tmp/parity_report
    # a second sample of the real-time half (its sim a link to the first's), and the head gap
    # between the two hardware samples (the floor that two noise realisations give):
    python benchmarks/hw_parity.py --phase hardware --out <out2>
    python benchmarks/hw_parity.py --phase analyse --out <out2> --compare-hardware <out1>
    # the same on sim (another noise realisation: the frame phase drawn per trial), in analyse's JSON
    nice -n 10 python benchmarks/hw_parity.py --phase sim-floor --out <out1>
    # diagnostic: exact ball measurements on both sides (no noise, dropouts or outliers)
    nice -n 10 python benchmarks/hw_parity.py --phase sim --noise-free --out <out3>; ...
    # diagnostics one change at a time: --tracker isotropic, --feedback-latency 0,
    # --hw-set/--sim-set KEY=VALUE, and --compare-sim <out4> (sim against a variant of itself)

Matching (the emulator is told sim's actuator, read from the composed ``backend=sim`` config,
so it cannot drift): ``backend.emulator.bandwidth_hz`` = sim's ``actuator.bandwidth_hz``,
``damping`` 1 (sim's loop is critically damped), ``jerk_limit_scale`` and
``acceleration_limit_scale`` sim's (the emulator then runs sim's drive model: model following
within the jerk limits, tests/test_emulator_servo.py), the dead time the same on both
(``backend.actuator.dead_time_s`` / ``backend.emulator.dead_time_s``). The emulated tracker is
sim's stereo rig on sim's perception stream of each throw (``--tracker stereo``: common random
numbers, hardware/emulate/stereo.py), set to sim's composed ``backend.perception``, and the EGM
feedback carries sim's joint-sensor latency (``--feedback-latency sim``). Both sides detect the
catch with their proximity sensor (``loop.catch_source=proximity``) and save trajectories.
Both heads have sim's rigid frame (the URDF's ``lacrosse_frame`` boxes, sim's
``net.frame_restitution`` / ``frame_friction``), so a ball that strikes the rim is deflected
on both, and both pockets are sim's compliant mesh (:mod:`harness.pocket_contact`, the emulator
told every ``backend.net`` value as ``backend.emulator.mesh``), so a catch is a catch on both:
the ball held, bounced out or dropped by the same law. What stays different is listed in
docs/hardware.md. ``--hw-set backend.emulator.pocket_model=kinematic`` runs the first emulated
pocket (a ball that enters the volume is kept; compare it with sim's *entered*).

Each job is ``<out>/<backend>/<controller>/dead<ms>/`` with the job override
``parity.dead_time_s`` (the one label both backends share, so ``python -m reports`` puts the
two backends of one controller and dead time in one condition). Jobs resume. Figures:
:func:`reports.tables.parity_table` (the report's own table) -> benchmarks/results/hw_parity.json,
one entry per ``--out`` directory under ``runs`` (a second sample of the real-time half: a new
``--out`` whose ``sim`` is a link to the first one's).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from harness.config import register  # noqa: E402
from harness.quiet import silence_third_party_output  # noqa: E402
from harness.records import atomic_write_text  # noqa: E402
from harness.run import check_config, run_job  # noqa: E402

PARITY_KEY = "parity.dead_time_s"
RESULT = ROOT / "benchmarks" / "results" / "hw_parity.json"
RUN_LOG = "_hw_parity_runs.jsonl"


def common_overrides(controller: str, args) -> list[str]:
    return [f"controller={controller}", f"thrower={args.thrower}", f"seed={args.seed}",
            f"trials={args.trials}", "save_trajectories=true", "progress=false",
            "loop.catch_source=proximity"]


# --noise-free (a diagnostic, not the parity): exact ball measurements on both sides, no dropouts
# or outliers, so the two controllers see (nearly) the same ball and what is left of the head gap
# is the backends' own difference, not the controller's sensitivity to two noise realisations
NOISE_FREE = {"sim": ["backend.perception.noise_scale=0", "backend.perception.dropout_prob=0",
                      "backend.perception.outlier_prob=0"],
              "isotropic": ["backend.emulator.tracker_noise_m=0", "backend.emulator.tracker_dropout=0"],
              "stereo": ["backend.emulator.stereo.noise_scale=0", "backend.emulator.tracker_dropout=0",
                         "backend.emulator.stereo.outlier_prob=0"]}
# sim's rig keys the emulated stereo tracker takes as they are (hardware.config.StereoRigConfig)
RIG_KEYS = ("focal_px", "baseline_m", "image_width_px", "image_height_px", "disparity_sigma_px", "noise_scale",
            "rig_x", "rig_y", "rig_z", "rig_pitch_deg", "outlier_prob", "outlier_sigma_m", "latency_jitter_s",
            "filter_depth_sigma_m", "filter_lateral_sigma_m", "filter_reference_depth_m")


def stereo_tracker_overrides(perception: dict) -> list[str]:
    """The emulator's ``tracker_model=stereo`` set to sim's composed ``backend.perception``: the
    same rig, frame rate, latency, dropouts and outliers, so with the same throw the emulated
    tracker draws sim's noise frame by frame (hardware/emulate/stereo.py). Raises ValueError
    where sim's perception is something the emulator does not mirror (a random frame phase, the
    perfect debug mode, a filter tuned away from the harness's defaults, which the hardware
    tracker client uses)."""
    from harness.estimation import FilterConfig

    if perception["random_phase"] or perception["perfect"]:
        raise ValueError("common random numbers need sim's backend.perception.random_phase=false and perfect=false")
    f = FilterConfig()
    tuned = {"process_accel_sigma": f.process_accel_sigma, "gate_chi2": f.gate_chi2, "filter_model": f.model,
             "init_frames": f.init_frames, "max_rejects": f.max_rejects}
    off = [k for k, v in tuned.items() if perception[k] != v]
    if off:
        raise ValueError(f"sim's backend.perception.{off[0]} differs from the hardware tracker client's filter")
    return ["backend.emulator.tracker_model=stereo", f"backend.emulator.tracker_rate_hz={perception['rate_hz']}",
            f"backend.emulator.tracker_latency_s={perception['latency_s']}",
            f"backend.emulator.tracker_dropout={perception['dropout_prob']}",
            *(f"backend.emulator.stereo.{k}={perception[k]}" for k in RIG_KEYS)]


def job_overrides(backend: str, dead_time_s: float, sim_backend: dict, noise_free: bool = False,
                  tracker: str = "stereo", feedback_latency: str = "sim") -> list[str]:
    """``backend``: "sim", "hardware", or "sim_phase" -- sim again with the stereo frame grid's phase
    drawn per trial (``backend.perception.random_phase``): the same throws seen through another
    noise realisation, the floor under the sim-vs-hardware head gap. ``sim_backend``: the composed
    ``backend=sim`` (its actuator, perception and joint sensor are what the emulator is told).
    ``tracker``: "stereo" (sim's rig and noise stream, common random numbers) or "isotropic" (the
    emulator's own 3 mm noise). ``feedback_latency``: "sim" gives the EGM feedback sim's joint
    sensor latency, "0" the newest servo state."""
    if backend in ("sim", "sim_phase"):
        phase = ["backend.perception.random_phase=true"] if backend == "sim_phase" else []
        return ["backend=sim", f"backend.actuator.dead_time_s={dead_time_s}", *phase,
                *(NOISE_FREE["sim"] if noise_free else [])]
    actuator, sensor, net = sim_backend["actuator"], sim_backend["joint_sensor"], sim_backend["net"]
    latency = sensor["latency_s"] if feedback_latency == "sim" and sensor["model"] == "encoder" else 0.0
    if net["model"] != "mesh":
        raise ValueError("the emulated head is sim's frame around a pocket: sim's backend.net.model must be mesh")
    return ["backend=hardware", "backend.emulated=true", f"backend.emulator.dead_time_s={dead_time_s}",
            f"backend.emulator.bandwidth_hz={actuator['bandwidth_hz']}", "backend.emulator.damping=1.0",
            f"backend.emulator.jerk_limit_scale={actuator['jerk_limit_scale']}",
            f"backend.emulator.acceleration_limit_scale={actuator['acceleration_limit_scale']}",
            f"backend.emulator.feedback_latency_s={latency}",
            # the head's rigid frame as sim's: the same URDF boxes, sim's frame material
            f"backend.emulator.frame_restitution={net['frame_restitution']}",
            f"backend.emulator.frame_friction={net['frame_friction']}",
            # the pocket as sim's: its compliant mesh law with sim's material (every backend.net key)
            *(f"backend.emulator.mesh.{k}={v}" for k, v in net.items()),
            *(stereo_tracker_overrides(sim_backend["perception"]) if tracker == "stereo" else []),
            "backend.home_speed_scale=0.5",  # homing between trials only; the trial is unchanged
            *(NOISE_FREE[tracker] if noise_free else [])]


def dead_dir(dead_time_s: float) -> str:
    """A job's directory (and result key part) for a dead time (s): ``dead40ms``."""
    return f"dead{round(dead_time_s * 1000):d}ms"


def condition_dead_time_s(conditions):
    """The dead time (s) of each record (a float Series) from its condition label (a string Series:
    ``... [parity.dead_time_s=<s>]``)."""
    return conditions.str.extract(r"dead_time_s=([0-9.]+)")[0].astype(float)


def run_one(out: Path, backend: str, controller: str, dead_time_s: float, args, sim_backend: dict) -> None:
    overrides = common_overrides(controller, args) + job_overrides(
        backend, dead_time_s, sim_backend, args.noise_free, args.tracker, args.feedback_latency)
    overrides += args.hw_set if backend == "hardware" else args.sim_set
    cfg = compose(config_name="config", overrides=overrides)
    run = check_config(cfg)
    run_dir = out / backend / controller / dead_dir(dead_time_s)
    identity = {"overrides": {PARITY_KEY: f"{dead_time_s:g}"}, "task_overrides": overrides,
                "choices": {"controller": controller, "backend": cfg.backend.name, "thrower": args.thrower},
                "config": OmegaConf.to_container(cfg, resolve=True)}
    t0, load0 = time.monotonic(), os.getloadavg()[0]
    print(f"[hw_parity] {backend} {controller} dead time {dead_time_s * 1000:g} ms -> {run_dir}", flush=True)
    run_job(run, run_dir, identity=identity)
    wall = time.monotonic() - t0
    print(f"[hw_parity]   done in {wall:.0f} s", flush=True)
    with open(out / RUN_LOG, "a") as f:  # the machine's load while each job ran (1-min averages)
        f.write(json.dumps({"job": str(run_dir.relative_to(out)), "overrides": overrides, "wall_s": wall, "load_start": load0,
                            "load_end": os.getloadavg()[0], "ended_unix": time.time()}) + "\n")


def head_gaps_between(out: Path, side_a: Path, side_b: Path) -> dict:
    """Two samples of the same throws (``side_a`` / ``side_b``: ``<root>/<controller>/dead<ms>ms``
    job trees): head_b - head_a (world, mm) at the moment the ball first entered *sim's* pocket
    (``out/sim``), both by FK of the measured joints, as the sim-vs-hardware head gap is
    measured. Per "<controller>/dead<ms>ms": {"median_mm" (of |.|), "mean_mm" (3,), "se_mm" (3,),
    "n"}; a mean many standard errors from 0 is a bias between the two sides, not noise. The same
    over the throws neither side had a deadline miss in, as ``"no_miss"`` (on the wall clock a miss
    is the process stalled for more than half a period: the machine, not the backend)."""
    import pandas as pd

    from harness.records import load_trace
    from harness.robot import load_robot

    def stats(rows: list) -> dict:
        """rows of (gap (3,) mm, side a's head velocity (3,) m/s); ``lead_ms``: the time shift
        along the head's motion that explains most of the gap (least squares of gap = lead x v),
        > 0 when side b's head is ahead of side a's."""
        v = np.asarray([r[0] for r in rows]).reshape(-1, 3)
        vel = np.asarray([r[1] for r in rows]).reshape(-1, 3)
        lead = float((v * vel).sum() / (vel * vel).sum()) if len(v) else None  # mm / (m/s) = ms
        cmd = np.asarray([r[2] for r in rows])
        return {"median_mm": float(np.median(np.linalg.norm(v, axis=1))) if len(v) else None,
                "mean_mm": v.mean(axis=0).tolist() if len(v) else None,
                "se_mm": (v.std(axis=0) / np.sqrt(len(v))).tolist() if len(v) > 1 else None, "n": len(v),
                "lead_ms": lead,
                "median_after_lead_mm": float(np.median(np.linalg.norm(v - lead * vel, axis=1))) if len(v) else None,
                # the commanded heads early in flight: largest gap at 0.1-0.4 s (the plans, before the catch)
                "cmd_gap_to_0.4s_median_mm": float(np.median(cmd)) if len(cmd) else None,
                "cmd_within_3mm_to_0.4s": int((cmd <= 3.0).sum())}

    def misses(job_dir: Path) -> dict[int, int]:
        f = job_dir / "trials.parquet"
        if not f.is_file():
            return {}
        t = pd.read_parquet(f, columns=["trial", "deadline_misses"])
        return dict(zip(t["trial"].astype(int), t["deadline_misses"].astype(int)))

    fk = load_robot().fk
    result = {}
    for job in sorted(side_a.glob("*/dead*ms")):
        rel = job.relative_to(side_a)
        gaps, clean = [], []
        missed = [misses(job), misses(side_b / rel)]
        for path in sorted((job / "_trajectories").glob("*.npz")):
            twins = [side_b / rel / "_trajectories" / path.name, out / "sim" / rel / "_trajectories" / path.name]
            if not all(t.is_file() for t in twins):
                continue
            a, b, s = load_trace(path), load_trace(twins[0]), load_trace(twins[1])
            hits = np.flatnonzero(np.asarray(s.in_pocket, dtype=bool))
            if not hits.size:
                continue
            t = float(s.t[hits[0]])
            if not all(tr.t[0] <= t <= tr.t[-1] for tr in (a, b)):
                continue
            def head(tr, tt):
                return fk(np.array([np.interp(tt, tr.t, tr.q[:, j]) for j in range(tr.q.shape[1])]))[0]
            velocity = (head(a, t + 0.002) - head(a, t - 0.002)) / 0.004

            def cmd_head(tr, tt):
                return fk(np.array([np.interp(tt, tr.t, tr.q_cmd[:, j]) for j in range(tr.q_cmd.shape[1])]))[0]
            cmd_gap = max(1000.0 * float(np.linalg.norm(cmd_head(b, tt) - cmd_head(a, tt))) for tt in (0.1, 0.2, 0.3, 0.4))
            gaps.append((1000.0 * (head(b, t) - head(a, t)), velocity, cmd_gap))
            if all(m.get(int(path.stem), 1) == 0 for m in missed):
                clean.append(gaps[-1])
        if (side_b / rel).is_dir():
            result[str(rel)] = {**stats(gaps), "no_miss": stats(clean)}
    return result


def release_offset_mm(extras) -> dict | None:
    """Measured - commanded release position (mm), mean (3,) and s.e. (3,) over the trials whose
    RELEASE frame detected the ball (hardware records only): the frame grid's phase against the
    release, as the tracker saw it; and ``track``: the median error norm of the measured release
    that a replay uses (the track flown back to the release, TrackerClient.release_fit) against the
    commanded one, position mm and velocity mm/s (the emulated thrower has no scatter by default)."""
    d, fit_p, fit_v = [], [], []
    for e in extras:
        e = json.loads(e) if isinstance(e, str) else (e or {})
        meas, cmd = e.get("measured_release"), e.get("commanded_release")
        if not (meas and cmd):
            continue
        frame = meas.get("frame", meas)  # records before the track fit: the frame's numbers at the top
        if frame.get("position") is not None:
            d.append(1000.0 * (np.asarray(frame["position"]) - np.asarray(cmd["position"])))
        if meas.get("source") == "track":
            fit_p.append(1000.0 * np.linalg.norm(np.subtract(meas["position"], cmd["position"])))
            fit_v.append(1000.0 * np.linalg.norm(np.subtract(meas["velocity"], cmd["velocity"])))
    if not (d or fit_p):
        return None
    v = np.asarray(d).reshape(-1, 3)
    track = {"position_err_mm_median": float(np.median(fit_p)), "velocity_err_mm_s_median": float(np.median(fit_v)),
             "n": len(fit_p)} if fit_p else None
    return {"mean_mm": v.mean(axis=0).tolist() if len(v) else None,
            "se_mm": (v.std(axis=0) / np.sqrt(len(v))).tolist() if len(v) else None, "n": len(v), "track": track}


def occluded_median(extras) -> float | None:
    counts = []
    for e in extras:
        e = json.loads(e) if isinstance(e, str) else (e or {})
        c = (e.get("perception") or {}).get("occluded", (e.get("tracker") or {}).get("occluded"))
        if c is not None:
            counts.append(c)
    return float(np.median(counts)) if counts else None


REPLAY_FROM_M = 0.3  # frame_replay starts each throw from sim's ball this far from the head
REPLAY_S = 0.15  # ... and follows it this long


def proximity_catch(trace, step_t: np.ndarray, in_volume: np.ndarray, sensor: dict) -> bool:
    """Sim's catch criterion on a replayed ball: at each tick of sim's ``trace`` (its ``t`` (T,) s) the
    proximity sensor reports its newest sample delivered by then (``sensor``: sim's composed
    ``backend.proximity``, samples at m / ``rate_hz`` delivered ``latency_s`` later), each
    sample the ball centre in the volume at the last world step ``step_t`` (N,) s at or before
    it (``in_volume`` (N,) bool; no ball before the first); caught = in for
    :func:`harness.metrics.hold_ticks` consecutive ticks (:func:`harness.metrics.detect_catch`).
    So a ball that grazes the volume's edge between two samples is held, as on sim."""
    from harness.metrics import hold_ticks, longest_run_start, sample_period

    rate, latency = float(sensor["rate_hz"]), float(sensor["latency_s"])
    if len(trace.t) < 2 or not len(step_t):
        return False
    sample_t = np.floor((np.asarray(trace.t) - latency) * rate + 1e-6) / rate  # newest sample delivered
    at = np.searchsorted(step_t, sample_t + 1e-9, side="right") - 1
    flags = (at >= 0) & in_volume[np.maximum(at, 0)]
    return longest_run_start(flags, hold_ticks(sample_period(trace))) >= 0


def frame_replay(sim_root: Path, trials) -> dict:
    """The emulated world's frame on sim's own motion, which no wall clock disturbs: per sim
    trial, :class:`hardware.emulate.world.World` restarted from sim's true ball at the last
    tick before it came within ``REPLAY_FROM_M`` of the head (the throw's ball from its ledger
    row, its release spin), the head at sim's true pose (75 Hz ticks interpolated: position
    linearly, rotation by slerp) for ``REPLAY_S``. Per "<controller>/dead<ms>ms", paired by
    throw: did the ball touch the frame before (or in the tick of) its entry into the pocket
    volume (sim: its contact flags; emulator: ``frame_hits`` before the capture) and did its
    centre enter the volume (sim: its in-pocket flag, any tick; emulator: the kinematic
    capture; and the frameless world's capture, the emulator of sessions 3-5), with the throws
    where they disagree. Then the catch itself: the emulated world with sim's mesh pocket
    (``pocket_model=mesh``) on sim's head motion (cubic / rotation splines through the ticks: the
    mesh feels the head's velocity) to the trace's end, caught when the ball centre
    is seen by the proximity sensor for sim's hold time (:func:`proximity_catch`, sim's criterion),
    against sim's ``caught``, paired by throw; and whether the ball is in the pocket volume when
    sim's trace ends (``held_at_end``: sim's trial stops at its catch, so a replayed ball that the
    sensor confirms a tick later is held but not caught)."""
    from scipy.interpolate import CubicSpline
    from scipy.spatial.transform import Rotation, RotationSpline, Slerp

    from harness.ball import BallParams
    from harness.records import load_trace

    from hardware.emulate.world import WORLD_DT_S, World

    framed = World(BallParams(), pocket_model="kinematic")
    frameless = World(BallParams(), frame_contact=False, pocket_model="kinematic")
    meshed = World(BallParams(), pocket_model="mesh")
    sim_rows = trials[trials["backend"] == "sim"]
    sim_caught = {(c, dead_dir(d), int(k)): bool(v) for c, d, k, v in zip(
        sim_rows["controller"], condition_dead_time_s(sim_rows["condition"]), sim_rows["trial"], sim_rows["caught"])}
    seed, thrower = int(trials["seed"].iloc[0]), str(trials["thrower"].iloc[0])
    spin = {(r.controller, int(r.trial)): np.array([r.spin_x, r.spin_y, r.spin_z]) for r in trials.itertuples()}
    result = {}
    proximity = {(job.parent.name, job.name): json.loads((job / "_job.json").read_text())["config"]["backend"]["proximity"]
                 for job in sim_root.glob("*/dead*ms")}
    for job in sorted(sim_root.glob("*/dead*ms")):
        ctrl = job.parent.name
        rows = []
        for path in sorted((job / "_trajectories").glob("*.npz")):
            tr, trial = load_trace(path), int(path.stem)
            dist = np.linalg.norm(tr.ball_pos - tr.head_pos, axis=1)
            near = np.flatnonzero(dist < REPLAY_FROM_M)
            if not near.size or near[0] == 0:
                continue
            k0 = int(near[0]) - 1
            slerp = Slerp(tr.t, Rotation.from_matrix(tr.head_rot))
            for world in (framed, frameless):
                world.release(float(tr.t[k0]), tr.ball_pos[k0], tr.ball_vel[k0],
                              spin.get((ctrl, trial), np.zeros(3)), (seed, thrower, trial))
                t = float(tr.t[k0])
                while t + WORLD_DT_S <= min(float(tr.t[-1]), float(tr.t[k0]) + REPLAY_S) and world.flying:
                    t += WORLD_DT_S
                    hp = np.array([np.interp(t, tr.t, tr.head_pos[:, j]) for j in range(3)])
                    world.step(WORLD_DT_S, hp, slerp([t]).as_matrix()[0])
                    if world.caught_local is not None:
                        break
            touched = np.flatnonzero(np.asarray(tr.touched_frame, dtype=bool)[k0 + 1:])
            entered = np.flatnonzero(np.asarray(tr.in_pocket, dtype=bool)[k0 + 1:])
            frame_first = touched.size > 0 and (entered.size == 0 or touched[0] <= entered[0])
            meshed.release(float(tr.t[k0]), tr.ball_pos[k0], tr.ball_vel[k0], spin.get((ctrl, trial), np.zeros(3)),
                           (seed, thrower, trial))
            # the mesh feels the head's velocity: a head moving smoothly between the 75 Hz ticks
            head_pos, head_rot = CubicSpline(tr.t, tr.head_pos), RotationSpline(tr.t, Rotation.from_matrix(tr.head_rot))
            t, step_t, in_volume = float(tr.t[k0]), [], []
            while t + WORLD_DT_S <= float(tr.t[-1]) and meshed.flying:
                t += WORLD_DT_S
                hp, hr = head_pos(t), head_rot([t]).as_matrix()[0]
                meshed.step(WORLD_DT_S, hp, hr)
                step_t.append(t)
                in_volume.append(meshed.robot.in_pocket(meshed.p, hp, hr, meshed.robot.proximity_volume))
            mesh_caught = proximity_catch(tr, np.asarray(step_t), np.asarray(in_volume, dtype=bool),
                                          proximity[(ctrl, job.name)])
            # in the pocket (sim's in-pocket volume) when sim's trial ended: held, not bounced out or dropped
            mesh_held = bool(step_t) and meshed.flying and meshed.robot.in_pocket(meshed.p, hp, hr)
            rows.append((trial, bool(frame_first), framed.frame_hits > 0, bool(entered.size),
                         framed.caught_local is not None, frameless.caught_local is not None,
                         sim_caught[(ctrl, job.name, trial)], mesh_caught, bool(tr.in_pocket[-1]), mesh_held))
        if rows:
            r = np.array([x[1:] for x in rows], dtype=bool)
            trial_ids = [x[0] for x in rows]
            result[f"{ctrl}/{job.name}"] = {
                # the catch on sim's motion: sim's mesh in PyBullet against the emulated world's mesh
                "sim_caught": int(r[:, 5].sum()), "emu_mesh_caught": int(r[:, 6].sum()),
                "caught_agree": int((r[:, 5] == r[:, 6]).sum()),
                "caught_disagree": {str(trial_ids[i]): {"sim": bool(r[i, 5]), "emu_mesh": bool(r[i, 6])}
                                    for i in range(len(rows)) if r[i, 5] != r[i, 6]},
                # the ball in the pocket at the end of sim's trace (a catch that sim's sensor
                # confirmed at its last tick is lost to the replay if it confirms a tick later)
                "sim_held_at_end": int(r[:, 7].sum()), "emu_held_at_end": int(r[:, 8].sum()),
                "held_agree": int((r[:, 7] == r[:, 8]).sum()),
                "n": len(rows), "sim_frame": int(r[:, 0].sum()), "emu_frame": int(r[:, 1].sum()),
                "frame_agree": int((r[:, 0] == r[:, 1]).sum()),
                "sim_entered_volume": int(r[:, 2].sum()), "emu_entered_volume": int(r[:, 3].sum()),
                "entered_agree": int((r[:, 2] == r[:, 3]).sum()),
                "frameless_entered_volume": int(r[:, 4].sum()),  # the emulator of sessions 3-5
                "sim_entered_trials": [trial_ids[i] for i in range(len(rows)) if r[i, 2]],
                "disagree": {str(trial_ids[i]): {"sim_frame": bool(r[i, 0]), "emu_frame": bool(r[i, 1]),
                                                  "sim_entered": bool(r[i, 2]), "emu_entered": bool(r[i, 3])}
                             for i in range(len(rows)) if (r[i, 0] != r[i, 1]) or (r[i, 2] != r[i, 3])}}
    return result


def volume_parity(trials, replay: dict) -> dict:
    """Like for like: hardware's catch (its kinematic pocket keeps every ball whose centre enters
    the pocket volume) against sim's ball centre entering that volume at any tick (whatever the
    mesh did then), per "<controller>/dead<ms>ms", paired by throw: the counts with
    Clopper-Pearson 95 % intervals and the exact McNemar p."""
    out = {}
    for (ctrl, dead), g in trials[trials["backend"] == "hardware"].groupby(
            ["controller", condition_dead_time_s(trials["condition"])]):
        key = f"{ctrl}/{dead_dir(dead)}"
        if key not in replay:
            continue
        hw = set(g.loc[g["caught"], "trial"].astype(int))
        out[key] = _paired_sets(set(replay[key]["sim_entered_trials"]), hw, len(g), "sim_entered_volume")
    return out


def _paired_sets(sim: set, hw: set, n: int, sim_key: str) -> dict:
    """Two sides' successes over the same ``n`` throws (sets of trial numbers): the counts with
    Clopper-Pearson 95 % intervals, each rate inside the other's interval, the exact McNemar p and
    the throws only one side has; sim's count under ``sim_key``."""
    from harness.stats import clopper_pearson, mcnemar_exact

    sim_ci, hw_ci = clopper_pearson(len(sim), n), clopper_pearson(len(hw), n)
    return {"n": n, sim_key: len(sim), "sim_ci": sim_ci, "hw_caught": len(hw), "hw_ci": hw_ci,
            "hw_inside_sim_ci": bool(sim_ci[0] <= len(hw) / n <= sim_ci[1]),
            "sim_inside_hw_ci": bool(hw_ci[0] <= len(sim) / n <= hw_ci[1]),
            "p_value": mcnemar_exact(len(sim - hw), len(hw - sim)), "sim_only": sorted(sim - hw),
            "hw_only": sorted(hw - sim)}


def catch_parity(trials) -> dict:
    """Hardware's catch against sim's, both pockets sim's mesh law, per "<controller>/dead<ms>ms",
    paired by throw: the counts with Clopper-Pearson 95 % intervals, each inside the other's,
    and the exact McNemar p; faulted hardware trials counted as not caught and listed."""
    out = {}
    dead = condition_dead_time_s(trials["condition"])
    for (ctrl, d), g in trials.groupby(["controller", dead]):
        sides = {b: h.set_index(h["trial"].astype(int)) for b, h in g.groupby("backend")}
        if set(sides) != {"sim", "hardware"}:
            continue
        sim, hw = sides["sim"], sides["hardware"]
        both = sorted(set(sim.index) & set(hw.index))
        s = {t for t in both if sim.at[t, "caught"]}
        h = {t for t in both if hw.at[t, "caught"]}
        out[f"{ctrl}/{dead_dir(d)}"] = {
            **_paired_sets(s, h, len(both), "sim_caught"),
            "hw_faults": sorted(t for t in both if hw.at[t, "outcome"] == "fault")}
    return out


def rim_hits(trials) -> dict:
    """Per "<controller>/<condition>": sim's rim hits (its contact flags) beside hardware's, which
    a real cell tells from its tracker (``extra.track.struck_head``, hardware/track.py: the
    track turned back out of the mouth at the head with the catch sensor silent), paired by
    throw: how many both call a rim hit, sim only, hardware only, and the hardware throws whose
    track could not tell (hidden at the head)."""
    def struck(e):
        e = json.loads(e) if isinstance(e, str) else (e or {})
        return (e.get("track") or {}).get("struck_head")

    out = {}
    for (ctrl, cond), g in trials.groupby(["controller", "condition"]):
        sim = g[g["backend"] != "hardware"].set_index("trial")
        hw = g[g["backend"] == "hardware"].set_index("trial")
        if sim.empty or hw.empty:
            continue
        both = sim.index.intersection(hw.index)
        sim_rim = {t for t in both if sim.at[t, "outcome"] == "rim_hit"}
        flags = {t: struck(hw.at[t, "extra"]) for t in both}
        hw_rim = {t for t, f in flags.items() if f is True and not hw.at[t, "caught"]}
        out[f"{ctrl}/{cond}"] = {"n": len(both), "sim_rim_hits": len(sim_rim), "hw_rim_hits": len(hw_rim),
                                 "both": len(sim_rim & hw_rim), "sim_only": len(sim_rim - hw_rim),
                                 "hw_only": len(hw_rim - sim_rim),
                                 "hw_undecided": sum(1 for t, f in flags.items() if f is None and not hw.at[t, "caught"]),
                                 "hw_outcomes": hw["outcome"].value_counts().to_dict()}
    return out


def analyse(out: Path, args) -> dict:
    from reports.load import load_dirs
    from reports.tables import parity_table

    data = load_dirs([out / "sim", out / "hardware"])
    table = parity_table(data.trials)
    trials = data.trials
    misses = {}  # per (backend, controller, condition): the loop's deadline misses and faults
    for (backend, ctrl, cond), g in trials.groupby(["backend", "controller", "condition"]):
        misses[f"{backend}/{ctrl}/{cond}"] = {
            "trials": len(g), "deadline_misses": int(g["deadline_misses"].sum()),
            "ticks": int(g["n_ticks"].sum()),
            "trials_with_a_miss": int((g["deadline_misses"] > 0).sum()),
            "faults": int((g["outcome"] == "fault").sum()),
            "solver_fails": int((g["outcome"] == "solver_fail").sum()),
            # ms: the median over trials of each trial's median solve / action time
            "solve_ms_median": float(g["solve_ms_median"].median()),
            "act_ms_median": float(g["act_ms_median"].median()),
            # camera frames hidden by the robot per trial (sim: its ray casts; hardware: the
            # emulated tracker's OCCLUDED flag, tracker_model=stereo), median over trials
            "occluded_frames_median": occluded_median(g["extra"]),
            "release_offset": release_offset_mm(g["extra"]),
        }
    result = {
        "command": "python benchmarks/hw_parity.py " + " ".join(sys.argv[1:]),
        "out": str(out), "trials_per_cell": args.trials, "thrower": args.thrower, "seed": args.seed,

        "load_average": os.getloadavg(),
        "parity": json.loads(table.to_json(orient="records")),
        "per_cell": misses,
        "jobs": [json.loads(line) for line in (out / RUN_LOG).read_text().splitlines()] if (out / RUN_LOG).is_file() else [],
        "problems": data.problems,
    }
    result["rim_hits"] = rim_hits(trials)
    result["catch_parity"] = catch_parity(trials)
    result["frame_replay"] = frame_replay(out / "sim", trials)
    result["volume_parity"] = volume_parity(trials, result["frame_replay"])
    # what the hardware half ran with (tracker model, feedback latency, diagnostics' overrides)
    result["hardware_overrides"] = next((j.get("overrides") for j in result["jobs"] if j["job"].startswith("hardware/")), None)
    result["head_offset_hw_minus_sim"] = head_gaps_between(out, out / "sim", out / "hardware")
    if args.compare_hardware is not None:  # two samples of the cell
        result["hardware_repeat"] = {"other": str(args.compare_hardware), "head_gap": head_gaps_between(
            out, out / "hardware", args.compare_hardware / "hardware")}
    if args.compare_sim is not None:  # sim against a variant of itself (e.g. another joint-sensor latency)
        result["sim_variant"] = {"other": str(args.compare_sim), "head_gap": head_gaps_between(
            out, out / "sim", args.compare_sim / "sim")}
    if (out / "sim_phase").is_dir():  # two noise realisations of sim
        result["sim_noise_floor"] = {"head_gap": head_gaps_between(out, out / "sim", out / "sim_phase")}
    # one entry per --out directory (a re-run of the real-time half is its own sample)
    runs = json.loads(RESULT.read_text()).get("runs", {}) if RESULT.is_file() else {}
    runs[str(out)] = result
    RESULT.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(RESULT, json.dumps({"runs": runs}, indent=2, default=float) + "\n")
    print(table.to_string(index=False))
    return result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("/work/runs/d/parity"))
    ap.add_argument("--trials", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--thrower", default="mechanical")
    ap.add_argument("--controllers", default="sqp,bgs")
    ap.add_argument("--dead-times", default="0,0.04", help="s, comma-separated")
    ap.add_argument("--phase", choices=("all", "sim", "sim-floor", "hardware", "analyse"), default="all",
                    help="sim-floor: sim once more with the frame phase drawn per trial (the noise floor)")
    ap.add_argument("--compare-hardware", type=Path, default=None,
                    help="analyse: also the head gap between this --out's hardware half and this other sample's")
    ap.add_argument("--compare-sim", type=Path, default=None,
                    help="analyse: also the head gap between this --out's sim half and this other --out's (a sim variant)")
    ap.add_argument("--noise-free", action="store_true",
                    help="diagnostic: exact ball measurements, no dropouts or outliers, on both sides")
    ap.add_argument("--tracker", choices=("stereo", "isotropic"), default="stereo",
                    help="the emulated tracker: sim's rig on sim's noise stream (common random numbers) or its own")
    ap.add_argument("--feedback-latency", choices=("0", "sim"), default="sim",
                    help="EGM feedback: sim's joint-sensor latency (sim) or the newest servo state (0)")
    ap.add_argument("--hw-set", action="append", default=[], metavar="KEY=VALUE",
                    help="diagnostic: one more override of the hardware jobs (repeatable)")
    ap.add_argument("--sim-set", action="append", default=[], metavar="KEY=VALUE",
                    help="diagnostic: one more override of the sim jobs (repeatable)")
    args = ap.parse_args()
    if args.trials < 1:
        ap.error(f"--trials must be >= 1, got {args.trials}")
    dead_times = [float(x) for x in args.dead_times.split(",")]
    if any(not 0.0 <= d <= 0.5 for d in dead_times):
        ap.error(f"--dead-times must each be in [0, 0.5] s, got {args.dead_times}")
    silence_third_party_output()
    register()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        sim_backend = OmegaConf.to_container(compose(config_name="config", overrides=["backend=sim"]).backend)
        backends = {"all": ["sim", "hardware"], "sim": ["sim"], "sim-floor": ["sim_phase"], "hardware": ["hardware"],
                    "analyse": []}[args.phase]
        for backend in backends:
            for dead in dead_times:
                for controller in args.controllers.split(","):
                    run_one(args.out, backend, controller, dead, args, sim_backend)
    if args.phase in ("all", "analyse") or (args.out / "sim").is_dir() and (args.out / "hardware").is_dir():
        analyse(args.out, args)


if __name__ == "__main__":
    main()
