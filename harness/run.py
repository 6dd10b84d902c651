"""Run one job: build robot, predictor, controller and backend from a validated config, run the
ledger's trials with resume, and write the records and the summary table.

This is the composition root's work, kept apart from the Hydra entry point so that tests and
scripts can call :func:`run_job` directly.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import math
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
from harness.records import (  # noqa: F401
    JOB_STATUS, SUMMARY_CSV, SUMMARY_MD, RunRecords, RunRefused, atomic_write_text, find_runs, load_trials,
    read_identity,
)
from harness.robot import load_robot
from harness.sequential import SequentialStop, StopDecision, outcomes_by_trial
from harness.stats import format_markdown, reachable_mask, summary_table
from harness.sweep import clear_refusals, overrides_of, overrides_path, write_refusal
from harness.throws import make_ledger

log = logging.getLogger("harness.run")  # Hydra: console and the job's <run dir>/_run.log

if not OmegaConf.has_resolver("overrides_path"):  # the run layout of conf/config.yaml
    OmegaConf.register_new_resolver("overrides_path", overrides_path)


class StartupError(RuntimeError):
    """Building the controller or backend failed on its input (e.g. a damaged checkpoint)."""


def check_config(cfg) -> RunConfig:
    """Every key known (no typo'd ``+`` override slips through), every value in range, and a
    ``stop.paired`` reference that ran this run's throws."""
    unknown_keys({k: None for k in cfg if k != "hydra"}, [f.name for f in dataclasses.fields(RootSchema)])
    run = validate(cfg)
    if run.stop.paired:
        paired_reference(run, make_ledger(run.thrower, run.seed, run.trials, load_robot().workspace(),
                                          run.ball, start=run.start_trial))
    return run


_LEDGER_COLUMNS = ("release_x", "release_y", "release_z", "release_vx", "release_vy", "release_vz")


def _same_throws(frame: pd.DataFrame, ledger) -> int:
    """How many of ``ledger``'s throws the records ``frame`` ran (0 if any shared trial index
    holds another throw: another seed, thrower or ball)."""
    mine = {t.trial: (*t.release_pos, *t.release_vel) for t in ledger}
    shared = frame[frame["trial"].isin(list(mine))]
    if not len(shared):
        return 0
    theirs = shared[list(_LEDGER_COLUMNS)].to_numpy(float)
    ours = pd.DataFrame([mine[int(t)] for t in shared["trial"]]).to_numpy(float)
    return len(shared) if bool((abs(theirs - ours) <= 1e-9 * (1 + abs(ours))).all()) else 0


def paired_reference(run: RunConfig, ledger) -> dict[int, bool]:
    """``stop.paired``'s reference outcomes (trial -> caught, reachable throws): the one run at
    or below that directory, on this run's backend and of another configuration, that ran
    this run's throws. ConfigError naming ``stop.paired`` when there is none or several."""
    where = Path(run.stop.paired)
    if not where.is_dir():
        raise ConfigError(f"stop.paired must be the run directory (or sweep) of another controller, "
                          f"got {run.stop.paired!r}: no such directory")
    matches: list[tuple[Path, pd.DataFrame]] = []
    for candidate in find_runs(where):
        try:
            identity = read_identity(candidate) or {}
            frame = load_trials(candidate).frame
        except (OSError, ValueError):  # no records, a damaged file: not a reference
            continue
        if identity.get("config_hash") == run.config_hash:  # this run itself (or a copy)
            continue
        if len(frame) and (frame["backend"] == run.backend.name).all() and _same_throws(frame, ledger):
            matches.append((candidate, frame))
    if not matches:
        raise ConfigError(f"stop.paired must hold a finished run of another configuration on backend "
                          f"{run.backend.name!r} with this run's throws (seed {run.seed}, thrower "
                          f"{run.thrower.name!r}); none found under {run.stop.paired!r}")
    if len(matches) > 1:
        names = ", ".join(str(p) for p, _ in matches[:5])
        raise ConfigError(f"stop.paired must name one reference run; {len(matches)} runs under "
                          f"{run.stop.paired!r} ran these throws ({names}): name one run directory")
    return outcomes_by_trial(matches[0][1])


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
        clear_refusals(Path(str(config.hydra.sweep.dir)))  # this multirun's refusals only

    def on_job_start(self, config, **kwargs) -> None:
        from hydra.types import RunMode

        if config.hydra.mode == RunMode.MULTIRUN:
            _hide_multirun_yaml(Path(str(config.hydra.sweep.dir)))
            try:  # a job with a bad config is listed as failed by the sweep's aggregation
                check_config(OmegaConf.masked_copy(config, [k for k in config if k != "hydra"]))
            except ConfigError as exc:
                _note_refusal(f"config error: {exc}", str(config.controller.get("name", "")))

    def on_multirun_end(self, config, **kwargs) -> None:
        _hide_multirun_yaml(Path(str(config.hydra.sweep.dir)))


def _note_refusal(message: str, controller: str) -> None:
    """Inside a Hydra multirun: record that this job was refused (harness.sweep.write_refusal),
    so the sweep lists it as failed; outside one (a single run, a direct call): nothing."""
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    if not HydraConfig.initialized() or HydraConfig.get().mode != RunMode.MULTIRUN:
        return
    hc = HydraConfig.get()
    sweep_dir, out = Path(hc.sweep.dir), Path(hc.runtime.output_dir)
    overrides = overrides_of(list(hc.overrides.task), list(hc.job.config.override_dirname.exclude_keys))
    with contextlib.suppress(OSError, ValueError):  # the refusal itself is also printed
        write_refusal(sweep_dir, out.resolve().relative_to(sweep_dir.resolve()).as_posix(), message,
                      controller=controller, overrides=overrides)


def _hide_multirun_yaml(sweep_dir: Path) -> None:
    with contextlib.suppress(FileNotFoundError):
        os.replace(sweep_dir / "multirun.yaml", sweep_dir / "_multirun.yaml")


def build_controller(run: RunConfig, robot, predictor):
    """The registered controller target with its validated config (harness.plugins contract)."""
    return get_class(run.controller_target)(run.controller, robot=robot, predictor=predictor)


def build_backend(run: RunConfig, robot):
    return get_class(run.backend_target)(cfg=run.backend, ball=run.ball, robot=robot)


def write_summary(run_dir: Path, trials: pd.DataFrame, note: str = "") -> str:
    """The run's summary table (all shards) as ``_summary.csv``/``_summary.md``; returns the
    markdown. ``note``: a line under the table (why a run stopped early)."""
    table = summary_table(trials)
    atomic_write_text(run_dir / SUMMARY_CSV, table.to_csv(index=False))
    md = format_markdown(table) + (f"\n\n{note}" if note else "")
    atomic_write_text(run_dir / SUMMARY_MD, md + "\n")
    return md


def stop_info(decision: StopDecision) -> dict:
    """What ``_status.json`` says about a run that stopped early: the reason, the message and
    the catch rate's anytime-valid interval (and the paired counts, with ``stop.paired``);
    an undefined number (no rate difference bound without ``stop.margin``) is null."""
    def number(x: float) -> float | None:
        return float(x) if math.isfinite(x) else None

    rate = decision.rate
    info = {"reason": decision.reason, "message": decision.message, "trials": rate.n, "caught": rate.successes,
            "rate": number(rate.estimate), "ci_low": rate.lower, "ci_high": rate.upper, "alpha": rate.alpha}
    if decision.paired is not None:
        p = decision.paired
        info["paired"] = {"a_only": p.a_only, "b_only": p.b_only, "pairs": p.n_pairs, "decision": p.decision,
                          "delta_low": number(p.delta_lower), "delta_high": number(p.delta_upper)}
    return info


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
    robot = load_robot()
    ledger = make_ledger(run.thrower, run.seed, run.trials, robot.workspace(), run.ball, start=run.start_trial)
    stopper = SequentialStop(run.stop, paired_reference(run, ledger) if run.stop.paired else None)
    try:
        records = RunRecords(run_dir, run.config_hash, trials=shard, identity=identity, batch_trials=batch_trials)
    except RunRefused as exc:  # nothing written; a sweep lists the job as failed
        _note_refusal(f"refused: {exc}", run.controller.name)
        raise
    identity_ = RunIdentity(
        seed=run.seed, controller=run.controller.name, thrower=run.thrower.name,
        backend=run.backend.name, config_hash=run.config_hash, yaw_cmd_deg=float(run.thrower.yaw_deg),
    )
    parent = os.getppid()
    backend = controller = None
    decision: StopDecision | None = None
    try:
        with _stop_on_sigterm():
            for name, text in (hydra_files or {}).items():
                atomic_write_text(run_dir / ".hydra" / name, text)
            for problem in records.problems:
                log.warning(problem)
            records.mark("running")
            done = records.done()
            todo = [t for t in ledger if t.trial not in done]
            if run.stop.enabled:  # a resumed run's finished trials of this shard count first
                finished = records.frame()
                finished = finished[finished["trial"].isin(list(shard))]
                stopper.extend(zip(finished["trial"], finished["caught"], reachable_mask(finished)))
                decision = stopper.decision()
                if decision.stop and todo:
                    log.info(f"already decided by the {len(finished)} finished trials: {decision.message}")
                    todo = []
            predictor = Predictor(model=run.predictor_model, ball=run.ball)
            if todo:
                try:
                    backend = build_backend(run, robot)
                    controller = build_controller(run, robot, predictor)
                except (ValueError, OSError) as exc:  # bad input files: one line, no traceback
                    raise StartupError(str(exc)) from exc
            skipped = len(ledger) - len(todo)
            if skipped and not (decision and decision.stop):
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
                if run.stop.enabled:
                    stopper.record(record.trial, record.caught,
                                   counted=record.reachable and record.outcome != "unreachable")
                    if i % run.stop.check_every == 0 or i == len(todo):
                        decision = stopper.decision()
                        if decision.stop:
                            break
                if stop_when_orphaned and os.getppid() != parent:
                    raise Stopped("the parent process (the sweep's launcher) is gone")
            bar.close()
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
    early = decision is not None and decision.stop and not set(shard) <= records.done()
    note = f"stopped early ({decision.reason}): {decision.message}" if early else ""
    summary: list[str] = []
    table = records.close("stopped_early" if early else "complete", stop=stop_info(decision) if early else None,
                          summarise=lambda df: summary.append(write_summary(run_dir, df, note)))
    log.info(f"{identity_.controller} / {identity_.thrower} / {identity_.backend}  (seed {run.seed}, "
             f"{len(table.frame)} trials, {run_dir})\n" + (summary[0] if summary else "no trials"))
    return table.frame


def _close_quietly(controller, backend) -> None:
    for part in (controller, backend):
        if part is not None:
            with contextlib.suppress(Exception):
                part.close()
