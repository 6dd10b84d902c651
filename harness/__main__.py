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
from omegaconf import DictConfig, OmegaConf

from harness.cli_help import register_help_resolver
from harness.config import ConfigError, register
from harness.records import JOB_STATUS, ConfigMismatch, RunRefused, atomic_write_text, read_identity
from harness.run import StartupError, Stopped, check_config, run_job
from harness.sweep import overrides_of
from harness.quiet import silence_third_party_output

silence_third_party_output()  # before register(): the plugins import PyBullet (its banner)
register()
register_help_resolver()  # ${public_config_groups:} in conf/hydra/help/agile_catch.yaml


def job_identity(cfg: DictConfig, hc) -> dict:
    """What ``_job.json`` records about a run: the overrides in its path, the group choices,
    the command's task overrides and the resolved config."""
    exclude = list(hc.job.config.override_dirname.exclude_keys)
    return {
        "overrides": overrides_of(list(hc.overrides.task), exclude),
        "choices": {k: v for k, v in OmegaConf.to_container(hc.runtime.choices).items() if not k.startswith("hydra")},
        "task_overrides": list(hc.overrides.task),
        "config": OmegaConf.to_container(cfg, resolve=True),
    }


def hydra_files(cfg: DictConfig, hc) -> dict[str, str]:
    """Hydra's usual ``.hydra/`` files, written by run_job only once the start is accepted."""
    return {"config.yaml": OmegaConf.to_yaml(cfg), "overrides.yaml": OmegaConf.to_yaml(hc.overrides.task),
            "hydra.yaml": OmegaConf.to_yaml(OmegaConf.create({"hydra": OmegaConf.to_container(hc)}))}


@hydra.main(version_base="1.3", config_path="../conf", config_name="config")
def main(cfg: DictConfig) -> None:
    hc = HydraConfig.get()
    sweep = hc.mode == RunMode.MULTIRUN
    out = Path(hc.runtime.output_dir)
    try:
        run = check_config(cfg)
    except ConfigError as exc:
        print(f"config error: {exc}", file=sys.stderr)
        if sweep and read_identity(out) is None:
            # one bad job of a sweep: recorded as failed (never over a run that has records),
            # the others still run and aggregate
            atomic_write_text(out / JOB_STATUS, json.dumps({"status": "failed", "error": f"config error: {exc}"}))
            return
        if sweep:
            return
        raise SystemExit(2) from None
    try:
        run_job(run, out, identity=job_identity(cfg, hc), hydra_files=hydra_files(cfg, hc),
                stop_when_orphaned=sweep and "joblib" in str(hc.launcher.get("_target_", "")))
    except RunRefused as exc:  # nothing was written
        print(f"{'config error' if isinstance(exc, ConfigMismatch) else 'error'}: {exc}", file=sys.stderr)
        if not sweep:
            raise SystemExit(2) from None
    except StartupError as exc:  # e.g. a damaged checkpoint: the job's status says failed
        print(f"error: {exc}", file=sys.stderr)
        if not sweep:
            raise SystemExit(2) from None
    except KeyboardInterrupt as exc:  # Ctrl-C or SIGTERM: interrupted, summary written, resumable
        if sweep:
            raise
        print(f"interrupted ({exc or 'Ctrl-C'}): finished trials are kept in {out}; re-run the same "
              "command to resume", file=sys.stderr)
        raise SystemExit(143 if isinstance(exc, Stopped) else 130) from None
    except Exception as exc:
        if not sweep:
            raise
        # In a sweep a failed job must not stop the others or the aggregation: its trials and
        # traceback are in its _status.json; the sweep exits non-zero at the end.
        print(f"job failed ({out}): {type(exc).__name__}: {exc}", file=sys.stderr)


if __name__ == "__main__":
    main()
