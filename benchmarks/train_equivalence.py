"""BGS training before and after the tuner: θ and the training log, bit for bit.

``python -m harness.train`` became the BGS-policy case of ``harness.tune`` (BGS moved into
``harness/tune/bgs.py``, the pools into ``harness/tune/evaluator.py``). This runs the same tiny
training (fresh initialisation, no pre-training, in-process rollouts, modelled latency) in a
temporary ``git worktree`` of a baseline commit (default 64eebc7, the last one before the
tuner) and in the current tree, each in its own process, and compares the final θ (float32,
bit for bit), every training-log cell but ``wall_s``, and the ``state.npz`` keys.

Writes ``benchmarks/results/train_equivalence.json``; exit code 0 when all are identical::

    python benchmarks/train_equivalence.py
    python benchmarks/train_equivalence.py --baseline 64eebc7 --iterations 4
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent

RUNNER = r"""
import sys
from pathlib import Path
import numpy as np
from hydra import compose, initialize_config_dir
from harness.train import train
root, out, iterations = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3]
ov = ["train.num_directions=3", "train.top_k=2", "train.eval_every=2", "train.eval_trials=4",
      "train.checkpoint_every=1", "train.n_workers=0", "train.pretrain.iterations=0",
      f"train.iterations={iterations}"]
with initialize_config_dir(config_dir=str(root / "conf"), version_base="1.3"):
    cfg = compose(config_name="train", overrides=ov)
res = train(cfg, out, log=lambda m: None)
np.save(out / "theta_final.npy", res["theta"])
"""


def run_tree(tree: Path, out: Path, iterations: int, cache: Path) -> None:
    env = {"PYTHONPATH": str(tree), "JAX_PLATFORMS": "cpu", "AGILE_CACHE": str(cache),
           "PATH": "/usr/bin:/bin", "HOME": str(Path.home())}
    subprocess.run([sys.executable, "-c", RUNNER, str(tree), str(out), str(iterations)], cwd=tree, env=env,
                   check=True, capture_output=True, text=True)


def log_rows(path: Path) -> list[dict]:
    rows = list(csv.DictReader(open(path)))
    for r in rows:
        r.pop("wall_s", None)
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--baseline", default="64eebc7")
    ap.add_argument("--iterations", type=int, default=3)
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "train_equivalence.json"))
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="train_eq_") as tmp:
        tmp = Path(tmp)
        base_tree = tmp / "baseline"
        subprocess.run(["git", "worktree", "add", "--detach", str(base_tree), args.baseline], cwd=ROOT, check=True,
                       capture_output=True)
        try:
            run_tree(base_tree, tmp / "run_baseline", args.iterations, tmp / "cache_baseline")
            run_tree(ROOT, tmp / "run_current", args.iterations, tmp / "cache_current")
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(base_tree)], cwd=ROOT, capture_output=True)
        a = np.load(tmp / "run_baseline" / "theta_final.npy")
        b = np.load(tmp / "run_current" / "theta_final.npy")
        rows_a, rows_b = log_rows(tmp / "run_baseline" / "train_log.csv"), log_rows(tmp / "run_current" / "train_log.csv")
        keys_a = sorted(np.load(tmp / "run_baseline" / "state.npz").files)
        keys_b = sorted(np.load(tmp / "run_current" / "state.npz").files)
    result = {
        "baseline": args.baseline,
        "iterations": args.iterations,
        "theta_identical": bool(a.dtype == b.dtype and np.array_equal(a, b)),
        "theta_max_abs_diff": float(np.max(np.abs(a.astype(np.float64) - b.astype(np.float64)))),
        "log_rows": len(rows_b),
        "log_identical_except_wall_s": rows_a == rows_b,
        "state_keys_identical": keys_a == keys_b,
        "state_keys": keys_b,
    }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))
    return 0 if result["theta_identical"] and result["log_identical_except_wall_s"] and result["state_keys_identical"] else 1


if __name__ == "__main__":
    sys.exit(main())
