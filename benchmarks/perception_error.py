"""Catch-point error of perception + predictor, and the filter's per-update cost.

    python benchmarks/perception_error.py [--out FILE] [--n-throws N] [--seed S] [--sweep]

For ``n_throws`` seeded throws around the paper's mechanical thrower (parameters.md), the true
flight of the world's ball (C_D and lift scale drawn per throw by
:func:`harness.ball.draw_trial_ball`; the filter and predictor know only the nominal ball) is
integrated with :func:`harness.ball.integrate` (drag + Magnus, random spin), fed to
:class:`sim.stereo.StereoPerception` frame by frame (default config: noise, dropouts,
outliers, latency; the last ``OCCLUSION_S`` before the catch occluded), and the estimate
available at ``t_c - delta`` is propagated with :class:`harness.ball.Predictor` to ``t_c``, the
time the true ball crosses x = ``CATCH_X``. The error is |p_hat(t_c) - p(t_c)|. Two pipelines
see identical measurements (same seeds): drag filter + drag predictor, and ballistic filter +
ballistic predictor (the paper's Newtonian predictor); a third, ``drag_noisy_rig``, is the drag
pipeline with the rig twice as noisy as the filter's own noise model assumes
(``noise_scale=2``, sim_shifted's value before its calibration). ``--sweep`` adds a process-noise sweep
(the basis of ``PerceptionConfig.process_accel_sigma``'s default).

Writes JSON (default ``benchmarks/results/perception_error.json``) and prints the table.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from harness.ball import LACROSSE, BallParams, Predictor, draw_trial_ball, integrate  # noqa: E402
from harness.estimation import Fusion  # noqa: E402
from sim.stereo import PerceptionConfig, StereoPerception  # noqa: E402

CATCH_X = 0.3  # m: the catch plane the error is measured at
DELTAS = (0.5, 0.3, 0.15, 0.05)  # s before t_c
OCCLUSION_S = 0.10  # the last 100 ms before t_c are occluded (parameters.md: 50-150 ms)
TRUTH_DT = 1.0 / 125.0  # s, truth grid = the default frame grid (random_phase off)
TRUTH_MAX_DT = 1.0 / 250.0  # RK4 sub-step of the truth (vs 1/2000: < 1e-12 m difference)
T_MAX = 1.1  # s (the slowest throws cross x = 0.3 m before ~0.95 s)


@dataclasses.dataclass(frozen=True)
class Throw:
    p0: np.ndarray
    v0: np.ndarray
    spin: np.ndarray


def sample_throw(rng: np.random.Generator) -> Throw:
    """Mechanical-thrower-like throw: 4.5 +- 0.15 m/s horizontal, yaw -6..6.3 deg, vz 5.3 +- 0.15,
    spin on a random axis at 0-10 Hz (assumptions around parameters.md's thrower)."""
    speed = 4.5 + rng.uniform(-0.15, 0.15)
    yaw = math.radians(rng.uniform(-6.0, 6.3))
    vz = 5.3 + rng.uniform(-0.15, 0.15)
    p0 = np.array([3.9, 0.1, 0.35]) + rng.normal(0.0, 0.01, 3)
    v0 = np.array([-speed * math.cos(yaw), speed * math.sin(yaw), vz])
    axis = rng.standard_normal(3)
    axis /= np.linalg.norm(axis)
    spin = axis * 2.0 * math.pi * rng.uniform(0.0, 10.0)
    return Throw(p0, v0, spin)


@dataclasses.dataclass(frozen=True)
class Truth:
    t: np.ndarray  # (T,) fine grid
    p: np.ndarray  # (T, 3)
    v: np.ndarray  # (T, 3)
    t_c: float  # crossing time of x = CATCH_X
    p_c: np.ndarray  # (3,) true position at t_c


def _hermite(t0, t1, p0, p1, v0, v1, t):
    h = t1 - t0
    s = (t - t0) / h
    h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
    return h00 * p0 + h10 * h * v0 + h01 * p1 + h11 * h * v1


def true_flight(throw: Throw, ball: BallParams) -> Truth:
    t = np.arange(1, int(round(T_MAX / TRUTH_DT)) + 1) * TRUTH_DT
    flight = integrate(throw.p0, throw.v0, throw.spin, t, ball, max_dt=TRUTH_MAX_DT)
    p, v = flight.position, flight.velocity
    i = int(np.argmax(p[:, 0] < CATCH_X))  # first sample past the plane
    assert i > 0 and p[i, 0] < CATCH_X, "the throw never reaches the catch plane"
    lo, hi = t[i - 1], t[i]
    for _ in range(60):  # bisection on the Hermite interpolant
        mid = 0.5 * (lo + hi)
        x = _hermite(t[i - 1], t[i], p[i - 1], p[i], v[i - 1], v[i], mid)[0]
        lo, hi = (mid, hi) if x > CATCH_X else (lo, mid)
    t_c = 0.5 * (lo + hi)
    p_c = _hermite(t[i - 1], t[i], p[i - 1], p[i], v[i - 1], v[i], t_c)
    return Truth(t, p, v, t_c, p_c)


def run_track(
    cfg: PerceptionConfig,
    ball: BallParams,
    truth: Truth,
    rng: np.random.Generator,
    query_times: list[float],
    occlusion_s: float = OCCLUSION_S,
):
    """Drive a StereoPerception over the true flight; the estimate available at each query time."""
    if cfg.random_phase or abs(cfg.rate_hz - 1.0 / TRUTH_DT) > 1e-9:
        raise ValueError("run_track needs frames on the truth grid (rate 125 Hz, random_phase off)")
    per = StereoPerception(cfg, ball)
    per.reset(rng)
    frames = per.frame_times(0.0, max(query_times))
    idx = np.rint(frames / TRUTH_DT).astype(int) - 1
    out = {}
    queries = sorted(query_times)
    qi = 0
    for t, j in zip(frames, idx):
        while qi < len(queries) and queries[qi] < t:
            out[queries[qi]] = per.estimate(queries[qi])
            qi += 1
        per.capture(t, truth.p[j], truth.v[j], occluded=bool(t > truth.t_c - occlusion_s))
    for q in queries[qi:]:
        out[q] = per.estimate(q)
    return out, per


def catch_point_errors(
    n_throws: int,
    seed: int,
    pipelines: dict[str, tuple[PerceptionConfig, Predictor]],
    ball: BallParams = LACROSSE,
    deltas: tuple[float, ...] = DELTAS,
    gated: dict[str, list[float]] | None = None,
) -> dict[str, np.ndarray]:
    """Errors (n_throws, len(deltas)) in m per pipeline; NaN where there was no estimate.
    ``gated``: if given, per pipeline the fraction of measured frames the gate rejected, per throw."""
    root = np.random.SeedSequence(seed)
    throw_seeds = root.spawn(n_throws)
    errs = {name: np.full((n_throws, len(deltas)), np.nan) for name in pipelines}
    for n, ss in enumerate(throw_seeds):
        throw_ss, percep_ss, aero_ss = ss.spawn(3)  # the first two as before the aero draw existed
        world = draw_trial_ball(ball, np.random.default_rng(aero_ss))
        truth = true_flight(sample_throw(np.random.default_rng(throw_ss)), world)
        queries = [truth.t_c - d for d in deltas]
        for name, (cfg, pred) in pipelines.items():
            ests, per = run_track(cfg, ball, truth, np.random.default_rng(percep_ss), queries)
            if gated is not None:
                st = per.stats()
                gated.setdefault(name, []).append(st.gated / max(1, st.frames - st.occluded - st.dropped))
            for k, q in enumerate(queries):
                e = ests[q]
                if e is None:
                    continue
                p_hat = pred.predict(e.position, e.velocity, e.stamp, np.array([truth.t_c])).position
                errs[name][n, k] = float(np.linalg.norm(p_hat[0] - truth.p_c))
    return errs


def summarise(err: np.ndarray, deltas=DELTAS) -> list[dict]:
    rows = []
    for k, d in enumerate(deltas):
        e = err[:, k]
        ok = e[np.isfinite(e)]
        rows.append(
            {
                "delta_s": d,
                "n": int(ok.size),
                "mean_mm": float(np.mean(ok) * 1e3) if ok.size else None,
                "median_mm": float(np.median(ok) * 1e3) if ok.size else None,
                "p90_mm": float(np.percentile(ok, 90) * 1e3) if ok.size else None,
            }
        )
    return rows


def _summary_us(ns: list[int]) -> dict:
    us = np.asarray(ns, dtype=float) * 1e-3
    return {
        "mean": float(us.mean()),
        "median": float(np.median(us)),
        "p99": float(np.percentile(us, 99)),
        "n": int(us.size),
    }


def time_updates(cfg: PerceptionConfig, ball: BallParams, n_throws: int = 20, seed: int = 7) -> dict:
    """Per-frame cost: ``BallKalmanFilter.update`` alone (accepted/gated frames), and the
    backend's ``capture`` + the loop's ``estimate`` per frame. Wall time (perf_counter) and the
    thread's CPU time (thread_time: immune to preemption on a shared machine)."""
    root = np.random.SeedSequence(seed)
    upd_wall, upd_cpu, cap_wall, cap_cpu = [], [], [], []
    wall, cpu = time.perf_counter_ns, time.thread_time_ns
    for ss in root.spawn(n_throws):
        throw_ss, percep_ss = ss.spawn(2)
        truth = true_flight(sample_throw(np.random.default_rng(throw_ss)), ball)
        per = StereoPerception(cfg, ball)
        per.reset(np.random.default_rng(percep_ss))
        frames = per.frame_times(0.0, truth.t_c)
        idx = np.rint(frames / TRUTH_DT).astype(int) - 1
        for t, j in zip(frames, idx):
            w0, c0 = wall(), cpu()
            per.capture(t, truth.p[j], truth.v[j], occluded=False)
            per.estimate(t + cfg.latency_s)
            c1, w1 = cpu(), wall()
            cap_wall.append(w1 - w0)
            cap_cpu.append(c1 - c0)
        # replay the same measurement stream through a fresh filter, timing update() alone
        per2 = StereoPerception(cfg, ball)
        per2.reset(np.random.default_rng(percep_ss))
        for t, j in zip(frames, idx):
            per2.capture(t, truth.p[j], truth.v[j], occluded=False)
        filt = per2.filter
        for m in sorted((item[2] for item in per2._pending), key=lambda m: m.stamp):
            w0, c0 = wall(), cpu()
            res = filt.update(m)
            c1, w1 = cpu(), wall()
            if res is Fusion.ACCEPTED or res is Fusion.REJECTED:
                upd_wall.append(w1 - w0)
                upd_cpu.append(c1 - c0)
    return {
        "filter_update_wall_us": _summary_us(upd_wall),
        "filter_update_cpu_us": _summary_us(upd_cpu),
        "capture_plus_estimate_wall_us": _summary_us(cap_wall),
        "capture_plus_estimate_cpu_us": _summary_us(cap_cpu),
        "machine": f"{platform.machine()}, {os.cpu_count()} cpus, load avg {os.getloadavg()[0]:.1f}",
        "python": platform.python_version(),
        "numpy": np.__version__,
    }


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "perception_error.json")
    ap.add_argument("--n-throws", type=int, default=200)
    ap.add_argument("--seed", type=int, default=2023)
    ap.add_argument("--sweep", action="store_true", help="also sweep process_accel_sigma")
    args = ap.parse_args(argv)

    base = PerceptionConfig()
    drag_cfg = dataclasses.replace(base, filter_model="drag")
    ball_cfg = dataclasses.replace(base, filter_model="ballistic")
    pipelines = {
        "drag": (drag_cfg, Predictor("drag", LACROSSE)),
        "ballistic": (ball_cfg, Predictor("ballistic", LACROSSE)),
        "drag_noisy_rig": (dataclasses.replace(drag_cfg, noise_scale=2.0), Predictor("drag", LACROSSE)),
    }
    t0 = time.perf_counter()
    gated: dict[str, list[float]] = {}
    errs = catch_point_errors(args.n_throws, args.seed, pipelines, gated=gated)
    result = {
        "description": "catch-point error |p_hat(t_c) - p(t_c)| of the estimate available at "
        "t_c - delta propagated by the predictor; t_c: true crossing of x = %.2f m; last %.0f ms "
        "occluded" % (CATCH_X, OCCLUSION_S * 1e3),
        "n_throws": args.n_throws,
        "seed": args.seed,
        "config": dataclasses.asdict(base),
        "ball": dataclasses.asdict(LACROSSE),  # nominal (filter, predictor); the world's: drawn from its variation
        "gated_fraction_mean": {name: float(np.mean(g)) for name, g in gated.items()},
        "pipelines": {name: summarise(e) for name, e in errs.items()},
        "ratio_drag_over_ballistic_mean": [
            float(np.nanmean(errs["drag"][:, k]) / np.nanmean(errs["ballistic"][:, k]))
            for k in range(len(DELTAS))
        ],
        "timing": time_updates(drag_cfg, LACROSSE),
    }
    if args.sweep:
        sweep = {}
        for sigma in (0.1, 0.3, 1.0, 3.0, 10.0):
            cfgs = {
                "drag": (dataclasses.replace(drag_cfg, process_accel_sigma=sigma), Predictor("drag", LACROSSE)),
                "ballistic": (
                    dataclasses.replace(ball_cfg, process_accel_sigma=sigma),
                    Predictor("ballistic", LACROSSE),
                ),
            }
            e = catch_point_errors(min(args.n_throws, 100), args.seed + 1, cfgs)
            sweep[str(sigma)] = {name: summarise(v) for name, v in e.items()}
        result["process_accel_sigma_sweep"] = sweep
    result["wall_s"] = time.perf_counter() - t0
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2))

    print(f"catch-point error (mm) over {args.n_throws} throws, seed {args.seed}")
    print(f"{'delta_s':>8} {'pipeline':>10} {'mean':>8} {'median':>8} {'p90':>8} {'n':>5}")
    for k, d in enumerate(DELTAS):
        for name in errs:
            r = result["pipelines"][name][k]
            print(f"{d:8.2f} {name:>10} {r['mean_mm']:8.1f} {r['median_mm']:8.1f} {r['p90_mm']:8.1f} {r['n']:5d}")
    tm = result["timing"]
    for key in ("filter_update", "capture_plus_estimate"):
        for clock in ("cpu", "wall"):
            s = tm[f"{key}_{clock}_us"]
            print(
                f"{key:>22} {clock:>4}: median {s['median']:.1f} us, mean {s['mean']:.1f} us, "
                f"p99 {s['p99']:.1f} us (n={s['n']})"
            )
    print(f"  ({tm['machine']})")
    if args.sweep:
        print("process_accel_sigma sweep (mean mm at deltas %s):" % (DELTAS,))
        for s, v in result["process_accel_sigma_sweep"].items():
            print(
                f"  sigma={s:>5}: "
                + "  ".join(
                    f"{name} " + "/".join(f"{r['mean_mm']:.1f}" for r in rows) for name, rows in v.items()
                )
            )
    print(f"wrote {args.out}")
    return result


if __name__ == "__main__":
    main()
