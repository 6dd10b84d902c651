"""Benchmark the catching NLP solvers on the same problems: first plans and re-plans.

    python benchmarks/sqp_solve.py [--out FILE] [--problems FILE] [--save-problems FILE]
                                   [--trials 10] [--seed 0] [--core 1] [--variants]

Problems
    By default (``--from-trials 5``): the plan requests the SQP controller makes in 5 real
    PyBullet harness trials (mechanical thrower, perception on): first plans and re-plans,
    ~50 per trial. With ``--from-trials 0``: a seeded set of plausible throws (release near (3.9, y0, 0.35) m,
    velocity ~(-4.5, vy, 5.3) m/s), each observed at 75 Hz through noisy estimates whose error
    shrinks with the number of measurements, replayed the way the controller plans: a first
    plan (multi-start) at the first usable estimate, then a re-plan at every tick from the state
    the *decoded* current plan has at ``t0 = t_obs + 5 ms`` (the modelled latency), until
    ``replan_stop_s`` before the catch. The N = 1 SQP chain generates the states.
    ``--problems FILE.npz`` replays recorded problems instead, with arrays (P = problems):
    ``trial (P,) int``, ``seq (P,) int`` (0 = a trial's first plan, then increasing),
    ``t0 (P,)``, ``q0 (P, 7)``, ``qd0 (P, 7)``, ``stamp (P,)``, ``ball_p (P, 3)``,
    ``ball_v (P, 3)`` and optionally ``predictor`` ("ballistic" | "drag"). These are exactly the
    fields of ``controllers.sqp.replanning.PlanRequest``. ``--save-problems`` writes the
    generated set in that format.

Protocol per solver and N
    Each solver replays every trial's sequence itself: the first problem by multi-start
    (:meth:`CatchPlanner.first_plan`), each later one warm-started from *its own* previous
    solution (:meth:`CatchPlanner.replan`), as in the controller. IPOPT (the reference
    optimum, tol 1e-10, uncompiled CasADi SX functions) sees the same problems the same way.
    Per-problem wall time is the planner call (guess construction and result checks included).
    success = a usable plan (feasible within 1e-6). objective_gap = median over problems both
    solved of (f - f_ipopt) / |f_ipopt|. ``ipopt_compiled_tol1e-6`` is IPOPT as a speed
    competitor (compiled C functions like the main solver, tol 1e-6), always run.

Output JSON (default ``benchmarks/results/sqp_solve.json``): per solver and N the solve-time
statistics of all problems, of the re-plans and of the first plans (multi-start totals), the
success rates, the gap, the ratio of IPOPT's median to the solver's, plus the decode time.
Timings are pinned to one core (``os.sched_setaffinity``); on a shared machine they are noisy:
the JSON records the machine's load average at start, and next to every wall-time block
(``*_ms``) the same statistics of the thread's CPU time (``*_cpu``), which excludes the time
the scheduler gave the core to other processes.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from controllers.sqp.controller import build_planner  # noqa: E402
from controllers.sqp.ball_polynomial import fit_prediction  # noqa: E402
from controllers.sqp.planner import CatchPlanner, PlannerOptions  # noqa: E402
from controllers.sqp.parameters import ProblemSpec  # noqa: E402
from controllers.sqp.solver import SolverOptions  # noqa: E402
from controllers.sqp.stages import N_Q, decode  # noqa: E402
from harness.ball import Predictor, ballistic  # noqa: E402
from harness.protocols import CONTROL_PERIOD_S  # noqa: E402
from harness.robot import load_robot  # noqa: E402

LATENCY_S = 0.005
REPLAN_STOP_S = 0.10


@dataclass
class ProblemSet:
    trial: np.ndarray
    seq: np.ndarray
    t0: np.ndarray
    q0: np.ndarray
    qd0: np.ndarray
    stamp: np.ndarray
    ball_p: np.ndarray
    ball_v: np.ndarray
    predictor: str = "ballistic"

    def __len__(self) -> int:
        return int(self.t0.size)

    def save(self, path: Path) -> None:
        np.savez(path, trial=self.trial, seq=self.seq, t0=self.t0, q0=self.q0, qd0=self.qd0, stamp=self.stamp, ball_p=self.ball_p, ball_v=self.ball_v, predictor=np.array(self.predictor))

    @staticmethod
    def load(path: Path) -> "ProblemSet":
        d = np.load(path, allow_pickle=False)
        pred = str(d["predictor"]) if "predictor" in d.files else "ballistic"
        return ProblemSet(d["trial"].astype(int), d["seq"].astype(int), d["t0"], d["q0"], d["qd0"], d["stamp"], d["ball_p"], d["ball_v"], pred)

    def trials(self) -> list[np.ndarray]:
        out = []
        for tr in np.unique(self.trial):
            idx = np.flatnonzero(self.trial == tr)
            out.append(idx[np.argsort(self.seq[idx])])
        return out


def record_from_trials(robot, n_trials: int, seed: int, thrower: str = "mechanical") -> ProblemSet:
    """The plan requests the SQP controller made in ``n_trials`` real PyBullet trials of the
    harness (``conf/`` defaults: perception on, modelled latency), as a ProblemSet."""
    from hydra import compose, initialize_config_dir

    from harness.config import register, validate
    from harness.loop import RunIdentity, run_trial
    from harness.run import build_backend, build_controller
    from harness.throws import make_ledger

    register()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose(config_name="config", overrides=["controller=sqp", f"thrower={thrower}", "loop.latency_mode=modelled"])
    run = validate(cfg)
    predictor = Predictor(run.predictor_model, run.ball)
    controller = build_controller(run, robot, predictor)
    backend = build_backend(run, robot)
    log = controller.record_requests()
    ident = RunIdentity(seed, "sqp", thrower, run.backend.name, run.config_hash)
    rows: list[tuple[int, int, object]] = []
    try:
        for throw in make_ledger(run.thrower, seed, n_trials, robot.workspace(), run.ball):
            start = len(log)
            run_trial(controller, backend, throw, robot, run.loop, ident)
            rows += [(throw.trial, k, req) for k, req in enumerate(log[start:])]
    finally:
        controller.close()
        backend.close()
    # a trial's sequence starts at its first plan (a request without a warm start)
    keep = []
    for tr in sorted({r[0] for r in rows}):
        reqs = [r for r in rows if r[0] == tr]
        first = next((i for i, r in enumerate(reqs) if r[2].previous is None), None)
        if first is not None:
            keep += [(tr, k, r[2]) for k, r in enumerate(reqs[first:])]
    return ProblemSet(
        trial=np.array([r[0] for r in keep]), seq=np.array([r[1] for r in keep]),
        t0=np.array([r[2].t0 for r in keep]), q0=np.array([r[2].q0 for r in keep]),
        qd0=np.array([r[2].qd0 for r in keep]), stamp=np.array([r[2].stamp for r in keep]),
        ball_p=np.array([r[2].ball_position for r in keep]), ball_v=np.array([r[2].ball_velocity for r in keep]),
        predictor=run.predictor_model,
    )


def generate(robot, n_trials: int, seed: int) -> ProblemSet:
    """Plausible throws -> noisy estimates at 75 Hz -> the controller's planning sequence."""
    rng = np.random.default_rng(seed)
    planner = build_planner(robot, ProblemSpec(n_stages=1), SolverOptions(), PlannerOptions())
    pred = Predictor("ballistic")
    rows = {k: [] for k in ("trial", "seq", "t0", "q0", "qd0", "stamp", "ball_p", "ball_v")}
    home = np.asarray(robot.home, float)
    tr = 0
    attempts = 0
    while tr < n_trials and attempts < 10 * n_trials:
        attempts += 1
        p0 = np.array([3.9 + rng.normal(0, 0.05), rng.uniform(-0.3, 0.3), 0.35 + rng.normal(0, 0.05)])
        v0 = np.array([-rng.uniform(4.2, 4.8), rng.uniform(-0.8, 0.8), rng.uniform(4.9, 5.7)])
        seq = 0
        prev = None
        local = []
        k = 8  # first estimate ~0.1 s after release
        while True:
            t_obs = k * CONTROL_PERIOD_S
            k += 1
            if t_obs > 1.2:
                break
            n_meas = int(t_obs * 125)
            flight = ballistic(p0, v0, t_obs)
            pb, vb = flight.position, flight.velocity
            sig = 1.0 / math.sqrt(max(n_meas, 5) / 5.0)
            p_est = pb + rng.normal(0, 0.006 * sig, 3)
            v_est = vb + rng.normal(0, 0.12 * sig, 3)
            t0 = t_obs + LATENCY_S
            if prev is not None and t0 >= prev.plan.t_f - REPLAN_STOP_S:
                break
            if prev is None:
                q0, qd0 = home.copy(), np.zeros(N_Q)
            else:
                state = decode(prev.plan, t0)
                q0, qd0 = state.q, state.qd
            ball = fit_prediction(pred, p_est, v_est, t_obs)
            if prev is None:
                res = planner.first_plan(q0, qd0, t0, ball).best
            else:
                res = planner.replan(q0, qd0, t0, ball, prev)
            local.append((seq, t0, q0, qd0, t_obs, p_est, v_est))
            seq += 1
            if res.ok:
                prev = res
            elif prev is None:
                local.pop()  # unreachable first plan: the controller would just wait
                seq -= 1
        if prev is None or len(local) < 5:
            continue
        for s, t0, q0, qd0, st, pe, ve in local:
            for key, val in zip(("trial", "seq", "t0", "q0", "qd0", "stamp", "ball_p", "ball_v"), (tr, s, t0, q0, qd0, st, pe, ve)):
                rows[key].append(val)
        tr += 1
    return ProblemSet(*(np.asarray(rows[k]) for k in ("trial", "seq", "t0", "q0", "qd0", "stamp", "ball_p", "ball_v")))


def replay(planner: CatchPlanner, ps: ProblemSet, predictor: Predictor) -> dict[str, np.ndarray]:
    """Solve every trial's sequence with ``planner`` (own warm starts)."""
    P = len(ps)
    t = np.full(P, np.nan)
    cpu = np.full(P, np.nan)
    ok = np.zeros(P, bool)
    f = np.full(P, np.nan)
    iters = np.zeros(P, int)
    first = np.zeros(P, bool)
    for idx in ps.trials():
        prev = None
        for j, i in enumerate(idx):
            ball = fit_prediction(predictor, ps.ball_p[i], ps.ball_v[i], float(ps.stamp[i]))
            t_s = time.perf_counter()
            c_s = time.thread_time()
            if prev is None:
                res = planner.first_plan(ps.q0[i], ps.qd0[i], float(ps.t0[i]), ball).best
                first[i] = True
            else:
                res = planner.replan(ps.q0[i], ps.qd0[i], float(ps.t0[i]), ball, prev)
            t[i] = time.perf_counter() - t_s
            cpu[i] = time.thread_time() - c_s
            ok[i] = res.ok
            f[i] = res.objective
            iters[i] = res.iterations
            if res.ok:
                prev = res
    return {"time_s": t, "cpu_s": cpu, "ok": ok, "f": f, "iters": iters, "first": first}


def _stats(ms: np.ndarray) -> dict:
    ms = ms[np.isfinite(ms)]
    if ms.size == 0:
        return {"n": 0}
    return {
        "n": int(ms.size),
        "median_ms": float(np.median(ms)),
        "p95_ms": float(np.percentile(ms, 95)),
        "max_ms": float(np.max(ms)),
    }


def summarize(run: dict, ref: dict | None) -> dict:
    ms = run["time_s"] * 1e3
    first = run["first"]
    cpu = run["cpu_s"] * 1e3
    all_ms = _stats(ms)
    out = {
        # the headline keys (all problems: first plans + re-plans, wall time)
        "median_ms": all_ms["median_ms"],
        "p95_ms": all_ms["p95_ms"],
        "max_ms": all_ms["max_ms"],
        "all": all_ms,
        "all_cpu": _stats(cpu),
        "replan_cpu": _stats(cpu[~first]),
        "first_plan_multistart_cpu": _stats(cpu[first]),
        "replan": _stats(ms[~first]),
        "first_plan_multistart": _stats(ms[first]),
        "success_rate": float(np.mean(run["ok"])),
        "success_rate_replan": float(np.mean(run["ok"][~first])),
        "success_rate_first_plan": float(np.mean(run["ok"][first])),
        "iterations_median_replan": float(np.median(run["iters"][~first])),
    }
    if ref is not None:
        both = run["ok"] & ref["ok"]
        gap = (run["f"][both] - ref["f"][both]) / np.abs(ref["f"][both])
        out["objective_gap"] = out["objective_gap_median"] = float(np.median(gap)) if gap.size else math.nan
        out["objective_gap_p95"] = float(np.percentile(gap, 95)) if gap.size else math.nan
        out["within_1e-4_of_ipopt"] = float(np.mean(gap <= 1e-4)) if gap.size else math.nan
        r_med = np.median(ref["time_s"]) / np.median(run["time_s"])
        out["ratio_of_medians"] = out["ipopt_median_over_solver_median"] = float(r_med)
        out["ipopt_median_over_solver_median_replan"] = float(np.median(ref["time_s"][~first]) / np.median(run["time_s"][~first]))
    return out


def first_plan_bench(robot, n: int, seed: int, n_stages: int = 1) -> dict:
    """Multi-start first plans from rest at home for ``n`` seeded throws (the 485-problem set
    has only one first plan per throw)."""
    rng = np.random.default_rng(seed + 1000)
    pl = build_planner(robot, ProblemSpec(n_stages=n_stages), SolverOptions(), PlannerOptions())
    pred = Predictor("ballistic")
    home = np.asarray(robot.home, float)
    wall, cpu, ok, both = [], [], [], []
    for i in range(n + 3):
        p0 = np.array([3.9, rng.uniform(-0.3, 0.3), 0.35])
        v0 = np.array([-rng.uniform(4.2, 4.8), rng.uniform(-0.8, 0.8), rng.uniform(4.9, 5.7)])
        t_obs = 0.1
        flight = ballistic(p0, v0, t_obs)
        pb, vb = flight.position, flight.velocity
        ball = fit_prediction(pred, pb, vb, t_obs)
        t_s, c_s = time.perf_counter(), time.thread_time()
        multi = pl.first_plan(home, np.zeros(N_Q), t_obs + LATENCY_S, ball)
        best, cands = multi.best, multi.candidates
        w, c = time.perf_counter() - t_s, time.thread_time() - c_s
        if i < 3:
            continue  # warm-up
        wall.append(w * 1e3)
        cpu.append(c * 1e3)
        ok.append(best.ok)
        both.append({"left", "right"} <= {x.mode for x in cands if x.ok})
    return {
        "n": n,
        "wall": _stats(np.array(wall)),
        "cpu": _stats(np.array(cpu)),
        "success_rate": float(np.mean(ok)),
        "both_modes_found_rate": float(np.mean(both)),
    }


def decode_time_us(robot) -> dict:
    planner = build_planner(robot, ProblemSpec(n_stages=1), SolverOptions(), PlannerOptions())
    from controllers.sqp.ball_polynomial import BallPrediction, ballistic_coefficients

    ball = BallPrediction(0.0, ballistic_coefficients(np.array([3.9, 0.1, 0.35]), np.array([-4.5, 0.3, 5.3])))
    res = planner.first_plan(np.asarray(robot.home, float), np.zeros(N_Q), 0.1, ball).best
    ts = np.random.default_rng(0).uniform(res.plan.t0, res.plan.t_f, 5000)
    out = np.empty(ts.size)
    for i, t in enumerate(ts):
        s = time.perf_counter()
        decode(res.plan, float(t))
        out[i] = time.perf_counter() - s
    us = out * 1e6
    return {"median_us": float(np.median(us)), "p95_us": float(np.percentile(us, 95)), "max_us": float(np.max(us))}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "sqp_solve.json")
    ap.add_argument("--problems", type=Path, default=None, help="recorded problems (.npz)")
    ap.add_argument("--save-problems", type=Path, default=None)
    ap.add_argument("--from-trials", type=int, default=5, metavar="N",
                    help="record the problems from N real PyBullet harness trials (default 5, "
                         "~250 problems); 0: generate them (--trials, --seed)")
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--core", type=int, default=-1, help="CPU to pin to (-1: the last allowed)")
    ap.add_argument("--stages", type=int, nargs="+", default=[1, 3])
    ap.add_argument("--variants", action="store_true", help="also run qpOASES/DAQP/GN/fatrop variants")
    args = ap.parse_args(argv)

    cores = sorted(os.sched_getaffinity(0))
    core = cores[-1] if args.core < 0 else args.core
    os.sched_setaffinity(0, {core})
    robot = load_robot()
    t_gen = time.perf_counter()
    if args.problems is not None:
        ps = ProblemSet.load(args.problems)
        source = str(args.problems)
    elif args.from_trials > 0:
        ps = record_from_trials(robot, args.from_trials, args.seed)
        source = f"recorded from {args.from_trials} PyBullet harness trials (mechanical, seed {args.seed})"
    else:
        ps = generate(robot, args.trials, args.seed)
        source = f"generated: {args.trials} throws, seed {args.seed}"
    if args.save_problems is not None:
        ps.save(args.save_problems)
    predictor = Predictor(ps.predictor)
    print(f"{len(ps)} problems ({int(np.sum(ps.seq == 0))} first plans) from {source} in {time.perf_counter() - t_gen:.1f} s", flush=True)

    results: dict = {
        "machine": {"platform": platform.platform(), "python": platform.python_version(), "pinned_core": core, "loadavg_at_start": os.getloadavg()},
        "problems": {"source": source, "n": len(ps), "n_first_plans": int(np.sum(ps.seq == 0)), "predictor": ps.predictor},
        "solvers": {},
    }
    for N in args.stages:
        spec = ProblemSpec(n_stages=N)
        variants = {"sqp": SolverOptions()}
        if args.variants:
            if N == 1:
                variants["sqp_qpoases_exact"] = SolverOptions(qpsol="qpoases", hessian="exact")
                variants["sqp_daqp_gauss_newton"] = SolverOptions(qpsol="daqp", hessian="gauss-newton")
                variants["sqp_qpoases_gauss_newton"] = SolverOptions(qpsol="qpoases", hessian="gauss-newton")
            else:
                variants["sqp_daqp_gauss_newton"] = SolverOptions(qpsol="daqp", hessian="gauss-newton")
            variants["fatrop"] = SolverOptions(name="fatrop", max_iter=200, max_wall_s=10.0, tol=1e-8)
            variants["sqp_uncompiled"] = SolverOptions(compile=False)
        # IPOPT as a speed competitor: compiled like the main solver, the main solver's tolerance
        variants["ipopt_compiled_tol1e-6"] = SolverOptions(name="ipopt", tol=1e-6, max_iter=3000, max_wall_s=10.0)
        ipopt_planner = build_planner(robot, spec, SolverOptions(name="ipopt", tol=1e-10, max_iter=3000, max_wall_s=10.0, compile=False), PlannerOptions())
        t_s = time.perf_counter()
        ref = replay(ipopt_planner, ps, predictor)
        print(f"N={N} ipopt done in {time.perf_counter() - t_s:.1f} s", flush=True)
        block = {"ipopt": summarize(ref, None)}
        for name, opts in variants.items():
            t_b = time.perf_counter()
            try:
                pl = build_planner(robot, spec, opts, PlannerOptions())
            except Exception as exc:  # noqa: BLE001 - report, go on
                block[name] = {"error": f"{type(exc).__name__}: {exc}"}
                continue
            build_s = time.perf_counter() - t_b
            replay(pl, ps, predictor)  # warm-up pass (page-in, caches); timings from the second
            run = replay(pl, ps, predictor)
            block[name] = summarize(run, ref)
            block[name]["build_s"] = build_s
            block[name]["compiled"] = bool(pl.solver.compiled)
            block[name]["hessian"] = pl.solver.hessian
            block[name]["qpsol"] = pl.solver.qpsol if opts.name == "sqp" else ""
            s = block[name]
            print(f"N={N} {name:26s} median {s['all']['median_ms']:.3f} ms p95 {s['all']['p95_ms']:.3f} ms (cpu p95 {s['all_cpu']['p95_ms']:.3f}) "
                  f"replan median {s['replan']['median_ms']:.3f} first {s['first_plan_multistart'].get('median_ms', math.nan):.3f} ms "
                  f"success {s['success_rate']:.3f} (ipopt {block['ipopt']['success_rate']:.3f}) gap {s['objective_gap_median']:.1e} "
                  f"x{s['ipopt_median_over_solver_median']:.1f} vs ipopt", flush=True)
        results["solvers"][f"N{N}"] = block
    results["first_plan_multistart"] = {f"N{N}": first_plan_bench(robot, 100, args.seed, N) for N in args.stages}
    for k, v in results["first_plan_multistart"].items():
        print(f"first plan {k}: wall median {v['wall']['median_ms']:.3f} ms p95 {v['wall']['p95_ms']:.3f}, cpu median {v['cpu']['median_ms']:.3f} ms, "
              f"success {v['success_rate']:.2f}, both modes {v['both_modes_found_rate']:.2f}", flush=True)
    results["decode"] = decode_time_us(robot)
    print(f"decode median {results['decode']['median_us']:.1f} us, p95 {results['decode']['p95_us']:.1f} us", flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2, default=float))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
