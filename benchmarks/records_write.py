"""Per-trial write overhead of the trial records (``harness.records.RunRecords``) by run size.

For each size n, a fresh run directory receives n records through the real writer: open,
``add`` per trial (journal line, fsync group commit every 1 s, a Parquet part every ``--batch``
trials), ``close``
(compaction into ``trials.parquet``, merged status). ``per_trial_ms`` is the whole wall time
divided by n; the add latencies (median / p99 / max) show that no single trial pays for the
size of the run, and ``resume_open_s`` is what a restart costs (reading back n trials).

Writes ``benchmarks/results/records_write.json``::

    python benchmarks/records_write.py                     # 1k, 10k, 100k trials
    python benchmarks/records_write.py --sizes 1000,1000000
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import shutil
import sys
import tempfile
import time
import typing
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from harness.records import RunRecords, TrialRecord  # noqa: E402

OUT = ROOT / "benchmarks" / "results" / "records_write.json"
_HINTS = typing.get_type_hints(TrialRecord)


def make_record(trial: int, rng: np.random.Generator) -> TrialRecord:
    """A record with a value of the right type in every field (realistic sizes, random floats)."""
    values = {}
    for f in dataclasses.fields(TrialRecord):
        tp = _HINTS[f.name]
        if f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING:
            continue
        if tp is bool:
            values[f.name] = bool(rng.integers(2))
        elif tp is int:
            values[f.name] = int(rng.integers(0, 200))
        elif tp is float:
            values[f.name] = float(rng.normal())
        else:
            values[f.name] = "mechanical" if f.name != "status_counts" else '{"success": 30, "fallback": 1}'
    values.update(trial=trial, config_hash="0123456789abcdef", git_commit="0" * 40 + "+dirty")
    return TrialRecord(**values)


def measure(n: int, batch: int, root: Path) -> dict:
    rng = np.random.default_rng(n)
    run = root / f"n{n}"
    lat = np.empty(n)
    t0 = time.perf_counter()
    rec = RunRecords(run, "0123456789abcdef", trials=range(n), batch_trials=batch)
    opened = time.perf_counter() - t0
    for i in range(n):
        r = make_record(i, rng)  # made outside the timed part
        a = time.perf_counter()
        rec.add(r)
        lat[i] = time.perf_counter() - a
    c = time.perf_counter()
    rec.close("complete")
    closed = time.perf_counter() - c
    total = opened + float(lat.sum()) + closed
    r0 = time.perf_counter()
    with RunRecords(run, "0123456789abcdef", trials=range(n), batch_trials=batch) as again:
        assert len(again.done()) == n
    resume = time.perf_counter() - r0
    size = sum(p.stat().st_size for p in run.rglob("*") if p.is_file())
    shutil.rmtree(run)
    return {
        "trials": n,
        "per_trial_ms": 1e3 * total / n,  # (open + every add + close) / n
        "add_ms_median": 1e3 * float(np.median(lat)),
        "add_ms_p99": 1e3 * float(np.percentile(lat, 99)),
        "add_ms_max": 1e3 * float(lat.max()),
        "open_s": opened,
        "close_s": closed,
        "resume_open_s": resume,
        "bytes_on_disk": size,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", default="1000,10000,100000")
    p.add_argument("--batch", type=int, default=1000, help="trials per Parquet part (RunRecords.batch_trials)")
    p.add_argument("--dir", default=None, help="where to write (default: a temporary directory)")
    p.add_argument("--out", type=Path, default=OUT)
    args = p.parse_args(argv)
    sizes = [int(s) for s in args.sizes.split(",")]
    root = Path(args.dir or tempfile.mkdtemp(prefix="records_write_"))
    rows = []
    for n in sizes:
        row = measure(n, args.batch, root)
        rows.append(row)
        print(f"{n:>9} trials: {row['per_trial_ms']:.3f} ms/trial overall; add median {row['add_ms_median']:.3f} "
              f"p99 {row['add_ms_p99']:.3f} max {row['add_ms_max']:.1f} ms; close {row['close_s']:.2f} s; "
              f"resume open {row['resume_open_s']:.2f} s; {row['bytes_on_disk'] / 1e6:.1f} MB", flush=True)
    result = {
        "benchmark": "records_write",
        "command": "python benchmarks/records_write.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        "per_trial_ms": {str(r["trials"]): r["per_trial_ms"] for r in rows},
        "target_per_trial_ms": 2.0,
        "batch_trials": args.batch,
        "fsync": "group commit: the journal is fsynced at most 1 s apart and before every Parquet part",
        "sizes": rows,
        "machine": {"platform": platform.platform(), "python": platform.python_version(),
                    "cpus": os.cpu_count(), "filesystem_dir": str(root),
                    "note": "2-core shared machine, other jobs running"},
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
