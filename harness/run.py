"""Run one job: build robot, predictor, controller and backend from a validated config, run the
ledger's trials with resume, and write the records and the summary table.

This is the composition root's work, kept apart from the Hydra entry point so that tests and
scripts can call :func:`run_job` directly.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import os
import signal
import sys
import tempfile
import traceback
from collections.abc import Iterator
from pathlib import Path

import pandas as pd

from hydra.experimental.callback import Callback
from hydra.utils import get_class
from omegaconf import OmegaConf
from tqdm import tqdm

from harness.ball import Predictor
from harness.config import ConfigError, RootSchema, RunConfig, unknown_keys, validate
from harness.loop import RunIdentity, run_trial
from harness.quiet import silence_third_party_output
from harness.records import JOB_STATUS, SUMMARY_CSV, SUMMARY_MD, RunRecords, atomic_write_text  # noqa: F401
from harness.robot import load_robot
from harness.stats import format_markdown, summary_table
from harness.sweep import overrides_path
from harness.throws import make_ledger

log = logging.getLogger("harness.run")  # Hydra: console and the job's <run dir>/_run.log

if not OmegaConf.has_resolver("overrides_path"):  # the run layout of conf/config.yaml
    OmegaConf.register_new_resolver("overrides_path", overrides_path)


class StartupError(RuntimeError):
    """Building the controller or backend failed on its input (e.g. a damaged checkpoint)."""


def check_config(cfg) -> RunConfig:
    """Every key known (no typo'd ``+`` override slips through) and every value in range."""
    unknown_keys({k: None for k in cfg if k != "hydra"}, [f.name for f in dataclasses.fields(RootSchema)])
    return validate(cfg)


def check_writable(directory: Path) -> None:
    """ConfigError naming ``directory`` unless it can be created and written."""
    directory = Path(directory)
    try:
        directory.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=directory, prefix=".write_probe.", suffix=".tmp"):
            pass
    except OSError as exc:
        raise ConfigError(
            f"output directory {directory} is not writable ({exc.strerror or exc}); "
            "pass a writable hydra.run.dir=... (or hydra.sweep.dir=...)"
        ) from None


class PreflightCallback(Callback):
    """Hydra callback: before a single run creates its directory, reject bad input (unknown keys,
    values out of range, an unwritable output directory) with one ``config error:`` line and
    exit code 2; in a sweep, check the sweep directory and keep Hydra's ``multirun.yaml`` out of
    the table files (renamed ``_multirun.yaml``)."""

    def on_run_start(self, config, **kwargs) -> None:
        from hydra.core.hydra_config import HydraConfig

        HydraConfig.instance().set_config(config)
        try:
            check_config(OmegaConf.masked_copy(config, [k for k in config if k != "hydra"]))
            check_writable(Path(str(OmegaConf.select(config, "hydra.run.dir"))))
        except ConfigError as exc:
            print(f"config error: {exc}", file=sys.stderr)
            raise SystemExit(2) from None

    def on_multirun_start(self, config, **kwargs) -> None:
        try:
            check_writable(Path(str(config.hydra.sweep.dir)))
        except ConfigError as exc:
            print(f"config error: {exc}", file=sys.stderr)
            raise SystemExit(2) from None

    def on_job_start(self, config, **kwargs) -> None:
        from hydra.types import RunMode

        if config.hydra.mode == RunMode.MULTIRUN:
            _hide_multirun_yaml(Path(str(config.hydra.sweep.dir)))

    def on_multirun_end(self, config, **kwargs) -> None:
        _hide_multirun_yaml(Path(str(config.hydra.sweep.dir)))


def _hide_multirun_yaml(sweep_dir: Path) -> None:
    with contextlib.suppress(FileNotFoundError):
        os.replace(sweep_dir / "multirun.yaml", sweep_dir / "_multirun.yaml")


def build_controller(run: RunConfig, robot, predictor):
    """The registered controller target with its validated config (harness.plugins contract)."""
    return get_class(run.controller_target)(run.controller, robot=robot, predictor=predictor)


def build_backend(run: RunConfig, robot):
    return get_class(run.backend_target)(cfg=run.backend, ball=run.ball, robot=robot)


def write_summary(run_dir: Path, trials: pd.DataFrame) -> str:
    """The run's summary table (all shards) as ``_summary.csv``/``_summary.md``; returns the markdown."""
    table = summary_table(trials)
    atomic_write_text(run_dir / SUMMARY_CSV, table.to_csv(index=False))
    md = format_markdown(table)
    atomic_write_text(run_dir / SUMMARY_MD, md + "\n")
    return md


class Stopped(KeyboardInterrupt):
    """SIGTERM (a scheduler's pre-emption) or a vanished parent process: stop like Ctrl-C."""


@contextlib.contextmanager
def _stop_on_sigterm() -> Iterator[None]:
    """SIGTERM raises :class:`Stopped` in the main thread, so it ends a run like Ctrl-C."""
    def handler(signum, frame):
        raise Stopped(f"signal {signal.Signals(signum).name}")

    try:
        previous = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread: leave signals alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def run_job(run: RunConfig, run_dir: Path, *, identity: dict | None = None,
            hydra_files: dict[str, str] | None = None, stop_when_orphaned: bool = False,
            batch_trials: int = 1000) -> pd.DataFrame:
    """Run (or resume) the trials ``start_trial .. start_trial+trials-1`` of ``run`` in
    ``run_dir``; returns every trial of the run (all shards).

    Refusals (:class:`harness.records.ConfigMismatch`, :class:`~harness.records.RunBusy`)
    raise before anything is written. ``identity`` goes to ``_job.json`` on the first start,
    ``hydra_files`` (name -> text) to ``.hydra/`` once the start is accepted.
    ``stop_when_orphaned``: stop (as interrupted) when the parent process goes away (a sweep
    worker whose launcher was killed). SIGTERM and Ctrl-C stop after writing the status
    ("interrupted") and the summary; re-running resumes."""
    silence_third_party_output()  # also in a launcher's worker process: no JAX INFO lines
    run_dir = Path(run_dir)
    shard = range(run.start_trial, run.start_trial + run.trials)
    records = RunRecords(run_dir, run.config_hash, trials=shard, identity=identity, batch_trials=batch_trials)
    identity_ = RunIdentity(
        seed=run.seed, controller=run.controller.name, thrower=run.thrower.name,
        backend=run.backend.name, config_hash=run.config_hash, yaw_cmd_deg=float(run.thrower.yaw_deg),
    )
    parent = os.getppid()
    backend = controller = None
    try:
        with _stop_on_sigterm():
            for name, text in (hydra_files or {}).items():
                atomic_write_text(run_dir / ".hydra" / name, text)
            for problem in records.problems:
                log.warning(problem)
            records.mark("running")
            robot = load_robot()
            ledger = make_ledger(run.thrower, run.seed, run.trials, robot.workspace(), run.ball, start=run.start_trial)
            done = records.done()
            todo = [t for t in ledger if t.trial not in done]
            predictor = Predictor(model=run.predictor_model, ball=run.ball)
            if todo:
                try:
                    backend = build_backend(run, robot)
                    controller = build_controller(run, robot, predictor)
                except (ValueError, OSError) as exc:  # bad input files: one line, no traceback
                    raise StartupError(str(exc)) from exc
            skipped = len(ledger) - len(todo)
            if skipped:
                log.info(f"resuming: {skipped} finished trials found in {run_dir}")
            bar = tqdm(
                todo, desc=f"{identity_.controller}/{identity_.thrower}/{identity_.backend}",
                unit="throw", disable=not run.progress, file=sys.stderr, initial=0,
            )
            caught = 0
            for i, throw in enumerate(bar, start=1):
                record, trace = run_trial(controller, backend, throw, robot, run.loop, identity_)
                records.add(record, trace if run.save_trajectories else None)
                caught += record.caught
                bar.set_postfix(caught=f"{caught}/{i}")
                if stop_when_orphaned and os.getppid() != parent:
                    raise Stopped("the parent process (the sweep's launcher) is gone")
    except BaseException as exc:
        status = "interrupted" if isinstance(exc, KeyboardInterrupt) else "failed"
        _close_quietly(controller, backend)
        controller = backend = None
        table = records.close(status, error=f"{type(exc).__name__}: {exc}", traceback=traceback.format_exc(),
                              summarise=lambda df: write_summary(run_dir, df))
        log.info(f"{status}: {len(table.frame) if table else 0} finished trials kept in {run_dir}; "
                 "re-run the same command to resume")
        raise
    finally:
        _close_quietly(controller, backend)
    summary: list[str] = []
    table = records.close("complete", summarise=lambda df: summary.append(write_summary(run_dir, df)))
    log.info(f"{identity_.controller} / {identity_.thrower} / {identity_.backend}  (seed {run.seed}, "
             f"{len(table.frame)} trials, {run_dir})\n" + (summary[0] if summary else "no trials"))
    return table.frame


def _close_quietly(controller, backend) -> None:
    for part in (controller, backend):
        if part is not None:
            with contextlib.suppress(Exception):
                part.close()
