"""The generic tuning loop: any :class:`Strategy` on any :class:`Tunable`, resumable.

One iteration::

    proposal = strategy.ask(state)                       # candidates in search coordinates
    x_i = space.to_natural(z_i)                          # the tunable's values
    rollouts = pool.map((x_i, throws_i) for each i)      # CRN: a group shares its throws
    fitness_i = mean objective of candidate i            # NaN when an episode failed
    state = strategy.tell(state, proposal, fitness)

Every ``eval_every`` iterations the strategy's current point (BGS: θ; CMA-ES: the mean) runs on
the fixed held-out throws (``eval_trials`` reachable throws of ledger ``seed + eval_seed_offset``;
row 0 of the log is the initial point's evaluation). The best evaluated point is exported as
``best``, the current one as ``current`` at every checkpoint (the tunable decides the format: a
policy ``.npz``, a tuned-parameter ``.yaml``).

Run directory: ``train_log.csv`` (:mod:`harness.training_log`'s format, which the report reads:
one row per iteration), ``state.npz`` (:mod:`harness.tune.checkpoint`) and the exports. The run
stops at ``iterations`` or once ``max_episodes`` rollouts (training + evaluation) are spent;
re-running the same command resumes exactly where the last checkpoint stopped (same state, same
throws, same log), and a bigger ``iterations`` / ``max_episodes`` continues it. A run directory
holding a different configuration (``resume_key``) is refused.
"""

from __future__ import annotations

import contextlib
import csv
import io
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
from tqdm import tqdm
from tqdm.contrib.logging import logging_redirect_tqdm

from harness.config import ConfigError
from harness.records import atomic_write_text
from harness.training_log import OPTIONAL_COLUMNS, REQUIRED_COLUMNS
from harness.tune.checkpoint import STATE_FILE, load_state, save_state
from harness.tune.evaluator import WorkerSpec, candidate_throws, chunked, make_pool, reachable_throws
from harness.tune.strategies import Strategy
from harness.tune.tunable import Tunable

LOG_FILE = "train_log.csv"
LOG_EXTRA = ("train_catch_rate", "eval_reward", "n_valid")


class ResumeError(ConfigError):
    """The run directory holds another configuration's run."""


@dataclass(frozen=True)
class Schedule:
    """How long and on what a run tunes (``train.*`` / ``tune.*`` schedule fields)."""

    iterations: int
    throws_per_candidate: int
    eval_every: int  # 0: never evaluate
    eval_trials: int
    seed: int  # training ledger seed; eval ledger = seed + eval_seed_offset
    eval_seed_offset: int
    checkpoint_every: int
    max_episodes: int
    common_random_numbers: bool
    workers: str
    n_workers: int
    ray_address: str = ""
    config_key: str = "tune"  # names the config node in errors


@dataclass(frozen=True)
class World:
    """The task: where the rollouts run (validated config values of the harness)."""

    thrower: Any
    ball: Any
    backend_target: str
    backend_cfg: Any
    predictor_model: str
    loop: Any
    workspace: Any


@dataclass(frozen=True)
class Start:
    """What a fresh run starts from: the tunable (with its run-fixed data) and z0."""

    tunable: Tunable
    z0: np.ndarray
    extra: dict = field(default_factory=dict)  # recorded in state extra (e.g. pre-training info)


@dataclass(frozen=True)
class TuneResult:
    iteration: int
    episodes: int
    wall_s: float
    best_catch_rate: float  # -1 when never evaluated
    best_iteration: int
    z: np.ndarray  # the strategy's current point (search coordinates)
    x: np.ndarray  # the same in natural values
    best_x: np.ndarray | None  # natural values of the best point found by this invocation (None: none)
    run_dir: Path


def _log_columns(extra: tuple[str, ...]) -> tuple[str, ...]:
    return (*REQUIRED_COLUMNS, *OPTIONAL_COLUMNS, *LOG_EXTRA, *extra)


def _row_text(row: dict, columns: tuple[str, ...]) -> str:
    def fmt(v):
        if v is None or (isinstance(v, float) and math.isnan(v)):
            return ""
        return repr(float(v)) if isinstance(v, float) else v

    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow([fmt(row.get(c)) for c in columns])
    return buf.getvalue()


def run_tuner(
    run_dir: Path,
    strategy: Strategy,
    world: World,
    schedule: Schedule,
    objective: Callable,
    resume_key: str,
    start: Callable[[], Start],
    restore: Callable[[dict[str, np.ndarray]], Tunable],
    log_base: dict,
    log: Callable[[str], None],
    export_names: tuple[str, str] = ("current", "best"),
    log_extra_columns: tuple[str, ...] = (),
    meta: dict | None = None,
    progress: bool = False,
    best_tiebreak_reward: bool = False,
) -> TuneResult:
    """Run (or resume) a tuning run in ``run_dir`` (see the module docstring).

    ``start()`` is called for a fresh run only; ``restore(arrays)`` rebuilds the tunable from a
    checkpoint's arrays. ``log_base``: constant log columns (phase, backend, thrower, ...);
    ``meta``: constant metadata of every export. ``progress``: a bar over the iterations on stderr
    (log lines print above it). The best point is the one with the highest held-out catch rate
    (the first to reach it); with ``best_tiebreak_reward`` equal catch rates are decided by the
    held-out mean objective (for controllers that already catch everything).
    """
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    columns = _log_columns(log_extra_columns)
    if (run_dir / STATE_FILE).exists():
        ck = load_state(run_dir)
        extra, log_text = ck.extra, ck.log_text
        if extra.get("resume_key") != resume_key:
            raise ResumeError(
                f"{run_dir}: holds a run of a different config (resume key {extra.get('resume_key')} != "
                f"{resume_key}); use another run dir (hydra.run.dir=...)")
        tunable = restore(ck.arrays)
        state = strategy.from_arrays(ck.arrays)
        log(f"resuming at iteration {strategy.iteration(state)} ({extra['episodes']} episodes) from {run_dir}")
    else:
        init = start()
        tunable = init.tunable
        space = tunable.space()
        state = strategy.init(np.asarray(init.z0), space.search_bounds())
        extra = {"resume_key": resume_key, "episodes": 0, "wall_s": 0.0, "best_catch_rate": -1.0,
                 "best_iteration": -1, **init.extra}
        log_text = ",".join(columns) + "\n"
    space = tunable.space()
    atomic_write_text(run_dir / LOG_FILE, log_text)  # rewind the log to the checkpoint

    sc = schedule
    eval_throws = reachable_throws(world.thrower, sc.seed + sc.eval_seed_offset, 0, sc.eval_trials,
                                   world.workspace, world.ball)
    spec = WorkerSpec(world.backend_target, world.backend_cfg, world.ball, world.predictor_model, world.loop,
                      tunable, objective)
    pool = make_pool(sc.workers, sc.n_workers, spec, sc.ray_address, sc.config_key)
    n_par = max(1, sc.n_workers)
    t_start = time.perf_counter() - float(extra["wall_s"])
    meta = dict(meta or {})
    current_name, best_name = export_names
    best_x: list = [None]

    def evaluate(z) -> tuple[float, float]:
        x = space.to_natural(z)
        res = pool.map([(x, c) for c in chunked(eval_throws, n_par * 2)])
        flat = [r for part in res for r in part]
        caught = np.mean([r.caught for r in flat])
        finite = [r.objective for r in flat if math.isfinite(r.objective)]
        return float(caught), (float(np.mean(finite)) if finite else float("nan"))

    def append(row: dict) -> None:
        nonlocal log_text
        text = _row_text(row, columns)
        log_text += text
        with open(run_dir / LOG_FILE, "a") as f:
            f.write(text)
            f.flush()

    def export_meta() -> dict:
        return {**meta, "iteration": strategy.iteration(state), "episodes": extra["episodes"]}

    def checkpoint() -> None:
        extra["wall_s"] = time.perf_counter() - t_start
        tunable.export(run_dir / current_name, space.to_natural(strategy.estimate(state)), export_meta())
        save_state(run_dir, {**strategy.to_arrays(state), **tunable.arrays()}, extra, log_text)

    def maybe_best(rate: float, reward: float) -> None:
        best_reward = extra.get("best_eval_reward", -math.inf)
        tie_won = best_tiebreak_reward and rate == extra["best_catch_rate"] and math.isfinite(reward) and reward > best_reward
        if rate > extra["best_catch_rate"] or tie_won:
            extra["best_catch_rate"] = rate
            extra["best_eval_reward"] = reward if math.isfinite(reward) else -math.inf
            extra["best_iteration"] = strategy.iteration(state)
            best_x[0] = space.to_natural(strategy.estimate(state))
            tunable.export(run_dir / best_name, best_x[0],
                           {**export_meta(), "eval_catch_rate": rate, "eval_n": len(eval_throws)})

    bar = tqdm(total=sc.iterations, initial=min(strategy.iteration(state), sc.iterations), unit="it",
               desc=sc.config_key, disable=not progress, file=sys.stderr, dynamic_ncols=True)
    log_above_bar = contextlib.ExitStack()
    if progress:
        log_above_bar.enter_context(logging_redirect_tqdm())
    try:
        if strategy.iteration(state) == 0 and "initial_eval" not in extra and sc.eval_every > 0:
            rate, rew = evaluate(strategy.estimate(state))
            extra["episodes"] += len(eval_throws)
            extra["initial_eval"] = rate
            maybe_best(rate, rew)
            append({**log_base, "iteration": 0, "episodes": extra["episodes"],
                    "wall_s": time.perf_counter() - t_start, "mean_reward": None,
                    "eval_catch_rate": rate, "eval_n": len(eval_throws), "eval_reward": rew})
            log(f"iteration 0: held-out catch rate {rate:.3f} (n={len(eval_throws)})")
            checkpoint()
        while strategy.iteration(state) < sc.iterations and extra["episodes"] < sc.max_episodes:
            it = strategy.iteration(state)
            proposal = strategy.ask(state)
            throws = candidate_throws(proposal.groups, it, sc.seed, sc.throws_per_candidate,
                                      sc.common_random_numbers, world.thrower, world.workspace, world.ball)
            tasks = [(space.to_natural(z), t) for z, t in zip(proposal.candidates, throws)]
            res = pool.map(tasks)
            fitness = np.array([np.mean([r.objective for r in part]) for part in res], dtype=np.float32)
            caught = np.mean([r.caught for part in res for r in part])
            summary = strategy.summary(proposal, fitness)
            state = strategy.tell(state, proposal, fitness)
            extra["episodes"] += len(tasks) * sc.throws_per_candidate
            row = {**log_base, "iteration": strategy.iteration(state), "mean_reward": float(np.nanmean(fitness))
                   if np.isfinite(fitness).any() else None, "train_catch_rate": float(caught), **summary}
            if sc.eval_every and strategy.iteration(state) % sc.eval_every == 0:
                rate, rew = evaluate(strategy.estimate(state))
                extra["episodes"] += len(eval_throws)
                maybe_best(rate, rew)
                row.update(eval_catch_rate=rate, eval_n=len(eval_throws), eval_reward=rew)
            row.update(episodes=extra["episodes"], wall_s=time.perf_counter() - t_start)
            append(row)
            bar.update(1)
            bar.set_postfix(catch=f"{caught:.2f}", episodes=extra["episodes"])
            mr = row["mean_reward"]
            log(f"iteration {row['iteration']}: objective {mr if mr is None else f'{mr:.3f}'}, train catch {caught:.2f}"
                + (f", held-out catch {row['eval_catch_rate']:.3f}" if "eval_catch_rate" in row else "")
                + f", {extra['episodes']} episodes, {row['wall_s']:.0f} s")
            if strategy.iteration(state) % sc.checkpoint_every == 0:
                checkpoint()
        checkpoint()
    finally:
        bar.close()
        log_above_bar.close()
        pool.close()
    z = strategy.estimate(state)
    return TuneResult(strategy.iteration(state), int(extra["episodes"]), float(extra["wall_s"]),
                      float(extra["best_catch_rate"]), int(extra["best_iteration"]), z, space.to_natural(z),
                      best_x[0], run_dir)
