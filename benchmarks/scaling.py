"""Sweep throughput against the number of workers, and the per-job overheads that a cluster
estimate needs. Writes ``benchmarks/results/scaling.json``.

Measured (each a real ``python -m harness`` process, records in a temporary directory):

* trials/s of a 4-job sweep (thrower = mechanical, slow, fast, hand_lob; ``--trials`` each)
  through the joblib launcher at ``hydra.launcher.n_jobs`` = 1 and 2, for ``hold`` and ``sqp``;
* per-job overheads of a single run: interpreter start + imports (``import harness.__main__``,
  which registers every plugin), the fixed cost of a job (1 trial minus one trial's time, which
  includes Hydra's composition, building the PyBullet world and the controller), the per-trial
  time (from a 1-trial and an N-trial run), and the SQP solver's first compile with an empty
  cache (``AGILE_CACHE``) against a warm one.

    python benchmarks/scaling.py                 # ~4 min on 2 cores
    python benchmarks/scaling.py --trials 10     # quicker, noisier
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "benchmarks" / "results" / "scaling.json"
THROWERS = "mechanical,slow,fast,hand_lob"


def _cpu_children() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _timed(args: list[str], env: dict | None = None) -> tuple[float, float]:
    """(wall s, CPU s of the process and the workers it waited for)."""
    t0, c0 = time.perf_counter(), _cpu_children()
    res = subprocess.run(args, cwd=ROOT, capture_output=True, text=True, env={**os.environ, **(env or {})})
    wall, cpu = time.perf_counter() - t0, _cpu_children() - c0
    if res.returncode != 0:
        raise RuntimeError(f"{' '.join(args)} failed:\n{res.stdout[-2000:]}\n{res.stderr[-2000:]}")
    return wall, cpu


def harness(*args: str, env: dict | None = None) -> tuple[float, float]:
    flags = [a for a in args if a.startswith("-")]  # Hydra's flags go before the overrides
    overrides = [a for a in args if not a.startswith("-")]
    return _timed([sys.executable, "-m", "harness", *flags, "progress=false", "loop.latency_mode=modelled",
                   *overrides], env)


def sweep_rate(controller: str, workers: int, trials: int, tmp: Path) -> dict:
    out = tmp / f"sweep_{controller}_{workers}"
    wall, cpu = harness("-m", "hydra/launcher=joblib", f"hydra.launcher.n_jobs={workers}", f"controller={controller}",
                        f"thrower={THROWERS}", f"trials={trials}", f"hydra.sweep.dir={out}")
    n = 4 * trials
    return {"controller": controller, "workers": workers, "jobs": 4, "trials": n, "wall_s": round(wall, 2),
            "cpu_s": round(cpu, 2), "trials_per_s": round(n / wall, 2), "trials_per_cpu_s": round(n / cpu, 2)}


def job_overheads(controller: str, trials: int, tmp: Path, repeats: int) -> dict:
    one = [harness(f"controller={controller}", "trials=1", f"hydra.run.dir={tmp / f'one_{controller}_{i}'}")
           for i in range(repeats)]
    many = [harness(f"controller={controller}", f"trials={trials}", f"hydra.run.dir={tmp / f'many_{controller}_{i}'}")
            for i in range(repeats)]
    out = {"controller": controller}
    for kind, col in (("wall", 0), ("cpu", 1)):
        w1, wn = statistics.median(r[col] for r in one), statistics.median(r[col] for r in many)
        per_trial = (wn - w1) / (trials - 1)
        out.update({f"job_{kind}_1_trial_s": round(w1, 2), f"job_{kind}_{trials}_trials_s": round(wn, 2),
                    f"per_trial_{kind}_s": round(per_trial, 4), f"fixed_per_job_{kind}_s": round(w1 - per_trial, 2)})
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=25, help="trials per sweep job (default 25)")
    ap.add_argument("--repeats", type=int, default=2, help="repeats of each overhead measurement (median)")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    if args.trials < 2:
        ap.error("--trials must be >= 2")
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="scaling_") as tmpdir:
        tmp = Path(tmpdir)
        imports = [_timed([sys.executable, "-c", "import harness.__main__"])[0] for _ in range(args.repeats)]
        warm = Path(tmpdir) / "sqp_cache"
        cold = _timed([sys.executable, "-m", "harness", "progress=false", "controller=sqp", "trials=1",
                       f"hydra.run.dir={tmp / 'cold'}"], env={"AGILE_CACHE": str(warm)})[0]
        warm_wall = _timed([sys.executable, "-m", "harness", "progress=false", "controller=sqp", "trials=1",
                            f"hydra.run.dir={tmp / 'warm'}"], env={"AGILE_CACHE": str(warm)})[0]
        overheads = [job_overheads(c, args.trials, tmp, args.repeats) for c in ("hold", "sqp")]
        sweeps = [sweep_rate(c, w, args.trials, tmp) for c in ("hold", "sqp") for w in (1, 2)]
    result = {
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version(),
                    "load_avg_1min_before": round(load_before[0], 2), "load_avg_1min_after": round(os.getloadavg()[0], 2),
                    "note": "shared 2-core machine; other jobs were running (see load)"},
        "command": "python benchmarks/scaling.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        "import_s": round(statistics.median(imports), 2),
        "sqp_first_compile_s": round(cold - warm_wall, 2),
        "sqp_job_1_trial_cold_cache_s": round(cold, 2),
        "sqp_job_1_trial_warm_cache_s": round(warm_wall, 2),
        "overheads": overheads,
        "sweeps": sweeps,
    }
    for c in ("hold", "sqp"):
        r1, r2 = (next(s["trials_per_s"] for s in sweeps if s["controller"] == c and s["workers"] == w) for w in (1, 2))
        result[f"{c}_speedup_2_workers"] = round(r2 / r1, 2)
        c1, c2 = (next(s["trials_per_cpu_s"] for s in sweeps if s["controller"] == c and s["workers"] == w) for w in (1, 2))
        result[f"{c}_cpu_efficiency_2_workers"] = round(c2 / c1, 2)  # 1.0: two workers waste no CPU
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
