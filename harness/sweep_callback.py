"""The Hydra callback that aggregates a multirun's sweep directory when it ends.

Kept apart from :mod:`harness.sweep` so that readers of sweeps (``python -m reports``,
``python -m harness.sweep``) never import Hydra; ``conf/config.yaml`` names it in
``hydra.callbacks``.
"""

from __future__ import annotations

import sys
from pathlib import Path

from hydra.experimental.callback import Callback

from harness.stats import format_markdown
from harness.sweep import aggregate_sweep


class AggregateSweepCallback(Callback):
    """Hydra callback: aggregate the sweep directory when a multirun ends."""

    def on_multirun_end(self, config, **kwargs) -> None:
        sweep_dir = Path(config.hydra.sweep.dir)
        try:
            res = aggregate_sweep(sweep_dir)
        except FileNotFoundError as exc:  # no job recorded a single trial
            print(f"sweep aggregation: {exc}", file=sys.stderr)
            raise SystemExit(1) from None
        print(f"\nSweep summary ({sweep_dir}/_summary.md)")
        if len(res.table):
            print(format_markdown(res.table))
        print("\nCatch rate (95% CI), controller x condition")
        print(format_markdown(res.matrix))
        for problem in res.problems:
            print(f"warning: {problem}", file=sys.stderr)
        if len(res.paired):
            print("\nPaired comparisons (exact McNemar)")
            print(format_markdown(res.paired))
        for job, why in res.stopped:
            print(f"job stopped early: {job}: {why}")
        if res.incomplete:  # failed, refused, interrupted: the sweep exits non-zero
            for job, status in res.incomplete:
                print(f"job {status}: {job}", file=sys.stderr)
            raise SystemExit(1)
