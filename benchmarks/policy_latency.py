"""Latency of one BGS policy action, observation assembly included, on one CPU core.

Times ``BGSController.act(obs)`` — history push, ball prediction at n_pred times, normalisation,
forward pass, command integration — for observations that carry a ball estimate, after a
warm-up, for both inference paths (numpy twin and ``jax.jit`` apply), plus the two largest
pieces alone. Writes JSON (default ``benchmarks/results/policy_latency.json``); the top-level
``median_ms`` / ``p95_ms`` are those of the controller's default inference (numpy).

    python benchmarks/policy_latency.py [--out FILE] [--n 5000] [--core N]
"""

from __future__ import annotations

import argparse
import os
import sys


def _pin(core: int | None) -> int:
    cores = sorted(os.sched_getaffinity(0))
    core = cores[-1] if core is None else core
    os.sched_setaffinity(0, {core})
    return core


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=os.path.join("benchmarks", "results", "policy_latency.json"))
    ap.add_argument("--n", type=int, default=5000, help="timed actions per inference path (>= 1000)")
    ap.add_argument("--warmup", type=int, default=300)
    ap.add_argument("--core", type=int, default=None, help="CPU to pin to (default: the last allowed)")
    args = ap.parse_args(argv)
    if args.n < 1000:
        ap.error("--n must be >= 1000")

    # one core, one thread everywhere, before numpy / jax start their pools
    core = _pin(args.core)
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"
    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " --xla_cpu_multi_thread_eigen=false").strip()

    import json
    import platform
    import time
    from types import SimpleNamespace

    import jax
    import numpy as np

    from controllers.bgs import DEFAULT_CHECKPOINT, BGSController, load_checkpoint
    from controllers.bgs import normaliser as nz
    from controllers.bgs.policy import PolicyArch, init_flat, num_params
    from harness.ball import Predictor
    from harness.protocols import CONTROL_PERIOD_S, BallEstimate, Observation

    try:
        from harness.robot import load_robot

        robot, robot_source = load_robot(), "harness.robot.load_robot()"
    except (ImportError, AttributeError, NotImplementedError, FileNotFoundError) as exc:
        robot_source = f"stub limits (harness.robot unavailable: {type(exc).__name__})"
        robot = SimpleNamespace(
            q_min=np.array([-0.9, -2.88, -1.92, -1.92, -2.793, -2.094, -6.981]),
            q_max=np.array([0.9, 2.88, 1.92, 1.222, 2.793, 2.094, 6.981]),
            qd_max=np.array([2.5, 4.363, 4.363, 4.363, 7.33, 10.297, 10.472]),
            qdd_max=np.array([25.0, 20.0, 20.0, 20.0, 60.0, 60.0, 60.0]),
            jerk_max=np.full(7, 500.0),
        )
    home = np.asarray(getattr(robot, "home", np.zeros(7)), float)

    if os.path.exists(DEFAULT_CHECKPOINT):
        ck = load_checkpoint(DEFAULT_CHECKPOINT)
        theta, norm, arch, params_source = ck.theta, ck.normaliser, ck.arch, DEFAULT_CHECKPOINT
    else:
        arch = PolicyArch()
        theta = np.asarray(init_flat(jax.random.PRNGKey(0), arch, out_scale=1.0))
        norm, params_source = nz.normaliser_init(), "random init (no checkpoint yet)"
    predictor = Predictor("ballistic")

    rng = np.random.default_rng(0)
    total = args.warmup + args.n
    obs_list = []
    for i in range(total):
        t = (i % 120) * CONTROL_PERIOD_S
        ball = BallEstimate(
            stamp=t - 0.005,
            position=np.array([3.9, 0.0, 1.2]) + rng.normal(0, 0.01, 3),
            velocity=np.array([-4.5, 0.1, 2.5]) + rng.normal(0, 0.01, 3),
            covariance=np.eye(6) * 1e-4,
            n_measurements=10,
        )
        obs_list.append(Observation(t, home + rng.normal(0, 0.01, 7), np.zeros(7), t, ball, False))

    def time_calls(fn, items) -> np.ndarray:
        out = np.empty(len(items))
        clock = time.perf_counter_ns
        for k, item in enumerate(items):
            t0 = clock()
            fn(item)
            out[k] = clock() - t0
        return out[args.warmup :] * 1e-6  # ms

    def summary(ms: np.ndarray) -> dict:
        return {
            "n": int(ms.size),
            "median_ms": float(np.median(ms)),
            "p95_ms": float(np.percentile(ms, 95)),
            "mean_ms": float(ms.mean()),
            "max_ms": float(ms.max()),
        }

    results = {}
    for inference in ("numpy", "jax"):
        c = BGSController.from_params(theta, norm, arch, robot, predictor, inference=inference)
        c.reset(obs_list[0])
        results[inference] = summary(time_calls(c.act, obs_list))

    # pieces (numpy path): the ball prediction alone, and the forward pass alone
    offsets = arch.pred_offsets_s
    pieces = {
        "predictor": summary(
            time_calls(lambda o: predictor.predict(o.ball.position, o.ball.velocity, o.ball.stamp, o.t + offsets), obs_list)
        )
    }
    c = BGSController.from_params(theta, norm, arch, robot, predictor, inference="numpy")
    h, b = np.zeros(arch.n_hist * 7), np.zeros(arch.n_pred * 6)
    pieces["numpy_forward"] = summary(time_calls(lambda _: c._numpy_policy(h, b, c._qd_out), obs_list))

    default = results["numpy"]
    report = {
        "benchmark": "policy_latency",
        "what": "BGSController.act(obs) with a ball estimate: history, prediction, normalisation, forward, integration",
        "median_ms": default["median_ms"],
        "p95_ms": default["p95_ms"],
        "default_inference": "numpy",
        "goal_median_ms": 0.1,
        "by_inference": results,
        "pieces": pieces,
        "num_params": num_params(arch),
        "arch": json.loads(arch.to_json()),
        "params_source": params_source,
        "robot_source": robot_source,
        "warmup": args.warmup,
        "core": core,
        "cpu_count_visible": os.cpu_count(),
        "load_avg_1min": os.getloadavg()[0],
        "python": platform.python_version(),
        "numpy": np.__version__,
        "jax": jax.__version__,
        "machine": platform.machine(),
    }
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    tmp = args.out + ".tmp"
    with open(tmp, "w") as f:
        json.dump(report, f, indent=2)
        f.write("\n")
    os.replace(tmp, args.out)
    print(json.dumps({k: report[k] for k in ("median_ms", "p95_ms", "by_inference", "pieces")}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
