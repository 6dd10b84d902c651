"""``python -m harness``: the Hydra entry point (composition root).

Examples::

    python -m harness controller=sqp thrower=slow trials=200
    python -m harness -m controller=sqp,bgs,hold thrower=mechanical,slow,fast,hand_lob
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig

from harness.config import ConfigError, register, validate

register()


@hydra.main(version_base="1.3", config_path="../conf", config_name="config")
def main(cfg: DictConfig) -> None:
    hc = HydraConfig.get()
    try:
        run = validate(cfg)
    except ConfigError as exc:
        print(f"config error: {exc}", file=sys.stderr)
        if hc.mode == RunMode.MULTIRUN:
            # one bad job of a sweep: recorded as failed, the others still run and aggregate
            from harness.records import JOB_STATUS, atomic_write_text

            atomic_write_text(Path(hc.runtime.output_dir) / JOB_STATUS,
                              json.dumps({"status": "failed", "error": f"config error: {exc}"}))
            return
        raise SystemExit(2) from None
    from harness.run import run_job

    try:
        run_job(run, Path(hc.runtime.output_dir))
    except Exception as exc:
        if hc.mode != RunMode.MULTIRUN:
            raise
        # In a sweep a failed job must not stop the others or the aggregation: its trials and
        # traceback are in its job_status.json; the sweep exits non-zero at the end.
        print(f"job failed ({hc.runtime.output_dir}): {type(exc).__name__}: {exc}", file=sys.stderr)


if __name__ == "__main__":
    main()
