"""``python -m harness.train``: BGS policy training, the composition root of the training loop.

Example (the shipped policy; see docs/bgs_training.md)::

    python -m harness.train controller=bgs backend=sim thrower=mechanical

It shares the harness's config groups (``conf/train.yaml`` = ``conf/config.yaml``'s defaults plus
a ``train:`` node validated by :class:`TrainConfig`). One iteration:

1. ``BGS.ask`` → n directions δ; candidates θ ± σδ;
2. every candidate runs ``throws_per_direction`` PyBullet episodes through
   :func:`harness.loop.run_episode` with ``BGSController.from_params`` and is scored by
   :func:`controllers.bgs.rewards.episode_reward`. With ``common_random_numbers=true`` both signs
   of a direction get the same throw rows (same ledger trial ⇒ same release, same perception
   noise, same pocket restitution); with ``false`` (fine-tuning, as on a real robot) each
   candidate gets its own throws;
3. ``BGS.tell`` (top-k, NaN pruning) updates θ.

Rollouts run on a local process pool (``spawn``; one PyBullet client, robot and backend per
worker, built once in the worker initialiser) or on Ray actors (``train.workers=ray``, optional
dependency ``pip install -e .[ray]``); ``n_workers=0`` runs them in this process.

Throws: training throws come from the ledger ``(train.seed, thrower)``, trial blocks per
iteration; evaluation throws from ``(train.seed + train.eval_seed_offset, thrower)`` trials
``0 .. eval_trials-1``, a fixed held-out set — disjoint from the training throws and from the
harness's default evaluation ledger (seed 0) when ``train.seed >= 1``.

Run directory: ``train_log.csv`` (reports/training_log.py format, one row per iteration, row 0
= the initial policy's evaluation), ``state.npz`` (atomic: θ, optimiser moments, iteration,
rng key, normaliser, episodes, wall time, best θ, the log so far), ``policy.npz`` / ``best.npz``
(controller checkpoints of the current and of the best-evaluated θ) and ``pretrain.npz`` when
the kinematic pre-training stage (:mod:`controllers.bgs.pretrain`) ran. Re-running the same
command resumes exactly where the last checkpoint stopped (the log is rewound to it). The
pre-training stage is not resumable inside itself (minutes); once ``pretrain.npz`` exists it is
reused. The log's ``episodes`` and ``wall_s`` count the PyBullet phase (rollouts + evaluations);
the pre-training's model episodes and wall time are in ``pretrain.npz``'s metadata and in
``state.npz`` (``pretrain_episodes``, ``pretrain_wall_s``).

The input normaliser is fixed for a run (from the pre-training stage or ``init_checkpoint``):
training rollouts do not update it, which keeps every rollout a pure function of (θ, trial).
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import os
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf

from controllers.bgs.optimizer import BGSConfig
from controllers.bgs.pretrain import PretrainConfig
from controllers.bgs.rewards import RewardConfig
from harness.config import ConfigError, RootSchema, config_hash, register, schema_of, to_domain, validate

WORKERS = ("local", "ray")
PHASES = ("sim", "finetune")
STATE_FILE = "state.npz"
LOG_FILE = "train_log.csv"
LOG_EXTRA = ("train_catch_rate", "eval_reward", "n_valid")


@dataclass(frozen=True)
class TrainConfig:
    """Hydra schema ``train`` (conf/train.yaml). Errors name ``train.<field>``."""

    # -- BGS (controllers.bgs.optimizer.BGSConfig fields)
    sigma: float = 0.02
    step_size: float = 0.01
    optimizer: str = "adam"
    num_directions: int = 16
    top_k: int = 8
    orthogonal: bool = True
    ranking: str = "abs_diff"
    reward_norm: str = "std"
    adam_beta1: float = 0.9
    adam_beta2: float = 0.999
    adam_eps: float = 1e-8
    seed: int = 1000  # training ledger seed and BGS key (>= 1: disjoint from the harness's seed 0)
    # -- schedule
    iterations: int = 200
    throws_per_direction: int = 1
    eval_every: int = 10  # 0: never evaluate
    eval_trials: int = 100
    eval_seed_offset: int = 10_000  # evaluation ledger seed = seed + offset
    checkpoint_every: int = 5
    max_episodes: int = 300_000  # training + evaluation rollouts, across resumes
    common_random_numbers: bool = True
    phase: str = "sim"  # "sim" | "finetune" (the log's phase column)
    # -- execution
    workers: str = "local"  # "local" (spawn process pool) | "ray"
    n_workers: int = 2  # 0: in this process
    # -- initialisation / output
    init_checkpoint: str = ""  # a controller .npz to start from (fine-tuning); "" = pre-train/init
    init_out_scale: float = 0.01  # output-layer scale of a fresh initialisation
    export_path: str = ""  # copy the best checkpoint here at the end ("" = don't)
    reward: RewardConfig = field(default_factory=RewardConfig)
    pretrain: PretrainConfig = field(default_factory=lambda: PretrainConfig(iterations=0))

    def __post_init__(self) -> None:
        self.validate()

    def bgs(self) -> BGSConfig:
        names = {f.name for f in dataclasses.fields(BGSConfig)}
        return BGSConfig(**{k: getattr(self, k) for k in names})

    def validate(self) -> None:
        def bad(name: str, allowed: str) -> ConfigError:
            return ConfigError(f"train.{name} must be {allowed}, got {getattr(self, name)!r}")

        try:
            self.bgs().validate()
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
        for name, lo in (("iterations", 0), ("throws_per_direction", 1), ("eval_every", 0),
                         ("eval_trials", 1), ("checkpoint_every", 1), ("max_episodes", 1),
                         ("n_workers", 0), ("eval_seed_offset", 1)):
            v = getattr(self, name)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= lo):
                raise bad(name, f"an int >= {lo}")
        if self.n_workers > 64:
            raise bad("n_workers", "<= 64")
        if self.workers not in WORKERS:
            raise bad("workers", f"one of {WORKERS}")
        if self.phase not in PHASES:
            raise bad("phase", f"one of {PHASES}")
        if not isinstance(self.common_random_numbers, bool):
            raise bad("common_random_numbers", "a bool")
        if self.init_checkpoint and not str(self.init_checkpoint).endswith(".npz"):
            raise bad("init_checkpoint", "'' or a path to a .npz checkpoint")
        if self.export_path and not str(self.export_path).endswith(".npz"):
            raise bad("export_path", "'' or a path ending in .npz")
        if not (self.init_out_scale > 0 and math.isfinite(self.init_out_scale)):
            raise bad("init_out_scale", "a finite float > 0")
        if self.seed + self.eval_seed_offset >= 2**32:
            raise bad("eval_seed_offset", "such that seed + offset < 2**32")
        if self.pretrain.iterations > 0:
            self.pretrain.validate()


# ----------------------------------------------------------------------------- config plumbing

_REGISTERED = False


def register_train() -> None:
    """Store ``base_train_config`` (RootSchema + ``train``) in Hydra's ConfigStore (idempotent)."""
    global _REGISTERED
    register()
    if _REGISTERED:
        return
    train_schema = schema_of(TrainConfig)
    import typing

    hints = typing.get_type_hints(RootSchema)
    fields = [(f.name, hints[f.name], f) for f in dataclasses.fields(RootSchema)]
    fields = [(n, t, dataclasses.field(default=f.default) if f.default is not dataclasses.MISSING
               else dataclasses.field(default_factory=f.default_factory)) for n, t, f in fields]
    fields.append(("train", train_schema, dataclasses.field(default_factory=train_schema)))
    root = dataclasses.make_dataclass("TrainRootSchema", fields)
    ConfigStore.instance().store(name="base_train_config", node=root)
    _REGISTERED = True


def train_config(node: DictConfig | dict) -> TrainConfig:
    """The ``train`` node -> :class:`TrainConfig`; ConfigError names ``train.<field>``."""
    values = OmegaConf.to_container(node, resolve=True) if isinstance(node, DictConfig) else dict(node)
    known = {f.name for f in dataclasses.fields(TrainConfig)}
    unknown = sorted(set(values) - known)
    if unknown:
        raise ConfigError(f"train.{unknown[0]} is not a training option (known: {sorted(known)})")
    try:
        return to_domain(TrainConfig, values)
    except ConfigError:
        raise
    except (ValueError, TypeError) as exc:
        msg = str(exc)
        if msg.startswith("train."):
            pass
        elif msg.startswith(("reward.", "pretrain.")):
            msg = "train." + msg
        else:
            msg = f"train: {msg}"
        raise ConfigError(msg) from None


RESUMABLE_TRAIN_KEYS = ("iterations", "max_episodes", "workers", "n_workers", "export_path", "checkpoint_every")


def _resume_key(cfg: DictConfig) -> str:
    """Hash of what must not change across a resume (not the schedule length or the workers)."""
    return config_hash(cfg, ignore=tuple(f"train.{k}" for k in RESUMABLE_TRAIN_KEYS), fingerprint_checkpoint=False)


# ----------------------------------------------------------------------------- rollouts


@dataclass(frozen=True)
class WorkerSpec:
    """Everything a worker needs to build its world once (picklable)."""

    backend_target: str
    backend_cfg: Any
    ball: Any
    predictor_model: str
    arch: Any
    loop: Any
    reward: Any


_W: dict[str, Any] = {}


def _init_worker(spec: WorkerSpec) -> None:
    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    from hydra.utils import get_class

    from controllers.bgs.limits import JointLimits
    from harness.ball import Predictor
    from harness.robot import load_robot

    robot = load_robot()
    if "backend" in _W:
        _W["backend"].close()
    _W.update(
        spec=spec,
        robot=robot,
        backend=get_class(spec.backend_target)(cfg=spec.backend_cfg, ball=spec.ball, robot=robot),
        predictor=Predictor(model=spec.predictor_model, ball=spec.ball),
        limits=JointLimits.from_robot(robot),
    )


def _rollouts(theta: np.ndarray, normaliser, throws: list) -> list[tuple[float, bool, float]]:
    """(reward, caught, closest distance) of θ on each throw (in a worker, or in-process)."""
    from controllers.bgs.controller import BGSController
    from controllers.bgs.rewards import episode_reward
    from harness.loop import run_episode
    from harness.metrics import detect_catch

    spec: WorkerSpec = _W["spec"]
    ctrl = BGSController.from_params(theta, normaliser, spec.arch, _W["robot"], _W["predictor"])
    out = []
    for throw in throws:
        try:
            trace, stats = run_episode(ctrl, _W["backend"], throw, _W["robot"].fk, spec.loop)
            if stats["error"]:
                out.append((float("nan"), False, float("nan")))
                continue
            r = episode_reward(trace, spec.reward, _W["limits"])
            caught = detect_catch(trace, source=spec.loop.catch_source).caught
            out.append((float(r.total), bool(caught), float(r.closest_distance_m)))
        except Exception:  # a crashed rollout is pruned by BGS (NaN), never fatal
            out.append((float("nan"), False, float("nan")))
    return out


class InlinePool:
    def __init__(self, spec: WorkerSpec):
        _init_worker(spec)

    def map(self, tasks: list[tuple]) -> list:
        return [_rollouts(*t) for t in tasks]

    def close(self) -> None:
        if "backend" in _W:
            _W.pop("backend").close()


class LocalPool:
    """A spawn process pool; each worker builds its backend once (``_init_worker``)."""

    def __init__(self, spec: WorkerSpec, n: int):
        import multiprocessing as mp

        self._ex = ProcessPoolExecutor(max_workers=n, mp_context=mp.get_context("spawn"),
                                       initializer=_init_worker, initargs=(spec,))

    def map(self, tasks: list[tuple]) -> list:
        return list(self._ex.map(_rollouts, *zip(*tasks)))

    def close(self) -> None:
        self._ex.shutdown(wait=True, cancel_futures=True)


class RayPool:
    """Ray actors, one backend each (``train.workers=ray``; ``pip install -e .[ray]``)."""

    def __init__(self, spec: WorkerSpec, n: int):
        try:
            import ray
        except ImportError:
            raise ConfigError("train.workers=ray needs the optional dependency: pip install -e .[ray]") from None
        self._ray = ray
        if not ray.is_initialized():
            ray.init(num_cpus=max(n, 1), include_dashboard=False, log_to_driver=False)

        @ray.remote
        class Worker:
            def __init__(self, spec):
                _init_worker(spec)

            def run(self, theta, normaliser, throws):
                return _rollouts(theta, normaliser, throws)

        self._actors = [Worker.remote(spec) for _ in range(max(n, 1))]

    def map(self, tasks: list[tuple]) -> list:
        refs = [self._actors[i % len(self._actors)].run.remote(*t) for i, t in enumerate(tasks)]
        return self._ray.get(refs)

    def close(self) -> None:
        for a in self._actors:
            self._ray.kill(a)


def make_pool(tc: TrainConfig, spec: WorkerSpec):
    if tc.workers == "ray":
        return RayPool(spec, tc.n_workers)
    if tc.n_workers == 0:
        return InlinePool(spec)
    return LocalPool(spec, tc.n_workers)


# ----------------------------------------------------------------------------- throws


def reachable_throws(thrower, seed: int, start: int, n: int, workspace, ball) -> list:
    """The first ``n`` reachable throws of the ledger ``(seed, thrower)`` from trial ``start``."""
    from harness.throws import make_ledger

    out: list = []
    k = start
    while len(out) < n:
        m = max(2 * (n - len(out)), 8)
        out += [t for t in make_ledger(thrower, seed, m, workspace, ball, start=k) if t.reachable]
        k += m
    return out[:n]


def iteration_throws(tc: TrainConfig, it: int, thrower, workspace, ball) -> tuple[list, list]:
    """(plus, minus) throw lists, one list of ``throws_per_direction`` per direction.

    Iteration ``it`` owns ledger trials ``[it * B, (it + 1) * B)`` with ``B`` = 4 × the throws it
    needs (room for unreachable ones). With common random numbers both signs share the rows.
    """
    n, m = tc.num_directions, tc.throws_per_direction
    need = n * m * (1 if tc.common_random_numbers else 2)
    block = 4 * 2 * n * m
    rows = reachable_throws(thrower, tc.seed, it * block, need, workspace, ball)
    plus = [rows[i * m:(i + 1) * m] for i in range(n)]
    if tc.common_random_numbers:
        return plus, plus
    return plus, [rows[(n + i) * m:(n + i + 1) * m] for i in range(n)]


# ----------------------------------------------------------------------------- checkpoints


def _atomic_savez(path: Path, **arrays) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **arrays)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def save_state(run_dir: Path, state, normaliser, extra: dict, log_text: str) -> None:
    import jax

    from controllers.bgs import normaliser as nz

    key = np.asarray(jax.random.key_data(state.key) if jax.dtypes.issubdtype(state.key.dtype, jax.dtypes.prng_key)
                     else state.key, dtype=np.uint32)
    _atomic_savez(
        run_dir / STATE_FILE,
        theta=np.asarray(state.theta, np.float32), m=np.asarray(state.m, np.float32),
        v=np.asarray(state.v, np.float32), iteration=np.int64(state.iteration),
        num_updates=np.int64(state.num_updates), key=key,
        extra_json=np.array(json.dumps(extra, sort_keys=True)), log_csv=np.array(log_text),
        **nz.to_arrays(normaliser),
    )


def load_state(run_dir: Path):
    import jax.numpy as jnp

    from controllers.bgs import normaliser as nz
    from controllers.bgs.optimizer import BGSState

    with np.load(run_dir / STATE_FILE, allow_pickle=False) as z:
        state = BGSState(
            theta=jnp.asarray(z["theta"]), m=jnp.asarray(z["m"]), v=jnp.asarray(z["v"]),
            iteration=jnp.int32(int(z["iteration"])), num_updates=jnp.int32(int(z["num_updates"])),
            key=jnp.asarray(z["key"], jnp.uint32),
        )
        return state, nz.from_arrays(dict(z)), json.loads(str(z["extra_json"])), str(z["log_csv"])


# ----------------------------------------------------------------------------- initialisation


def initial_policy(tc: TrainConfig, run, robot, run_dir: Path, log) -> tuple[np.ndarray, Any, dict]:
    """θ0 and the (fixed) normaliser: init_checkpoint, else pre-training, else a fresh init."""
    import jax

    from controllers.bgs import pretrain as pt
    from controllers.bgs.controller import load_checkpoint, resolve_checkpoint, save_checkpoint
    from controllers.bgs.policy import init_flat

    arch = run.controller.arch()
    if tc.init_checkpoint:
        ck = load_checkpoint(resolve_checkpoint(tc.init_checkpoint))
        if ck.arch != arch:
            raise ConfigError(f"train.init_checkpoint: architecture {ck.arch} differs from controller's {arch}")
        return np.asarray(ck.theta, np.float32), ck.normaliser, {"init": str(tc.init_checkpoint)}
    pre_path = run_dir / "pretrain.npz"
    if pre_path.exists():
        ck = load_checkpoint(pre_path)
        return np.asarray(ck.theta, np.float32), ck.normaliser, dict(ck.metadata)
    theta0 = np.asarray(init_flat(jax.random.PRNGKey(tc.seed), arch, tc.init_out_scale), np.float32)
    pc = tc.pretrain
    throws = reachable_throws(run.thrower, pc.seed, 0, pc.n_throws, robot.workspace(), run.ball)
    if pc.iterations == 0:
        n_ticks = int(round(run.loop.time_limit_s * 75)) + 1
        bp, bv = pt.ball_truth(throws[:256], run.ball, n_ticks)
        return theta0, pt.default_normaliser(robot, arch, bp, bv, pc.first_estimate_s), {"init": "fresh"}
    log(f"pre-training in the kinematic model: {pc.method}, {pc.iterations} iterations")
    theta, norm, rows = pt.pretrain(robot, arch, pc, tc.bgs(), throws, run.ball, theta0,
                                    log=lambda r: log(f"pretrain {json.dumps(r)}"))
    meta = {"init": "pretrain", "pretrain_rows": rows, "pretrain_episodes": rows[-1]["episodes"],
            "pretrain_wall_s": rows[-1]["wall_s"]}
    save_checkpoint(pre_path, theta, norm, arch, meta)
    return theta, norm, meta


# ----------------------------------------------------------------------------- training loop


def _log_text_header() -> str:
    from harness.training_log import OPTIONAL_COLUMNS, REQUIRED_COLUMNS

    return ",".join((*REQUIRED_COLUMNS, *OPTIONAL_COLUMNS, *LOG_EXTRA)) + "\n"


def _log_row_text(row: dict) -> str:
    import csv

    from harness.training_log import OPTIONAL_COLUMNS, REQUIRED_COLUMNS

    cols = (*REQUIRED_COLUMNS, *OPTIONAL_COLUMNS, *LOG_EXTRA)

    def fmt(v):
        if v is None:
            return ""
        if isinstance(v, float) and math.isnan(v):
            return ""
        return repr(float(v)) if isinstance(v, float) else v

    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow([fmt(row.get(c)) for c in cols])
    return buf.getvalue()


def train(cfg: DictConfig, run_dir: Path, log=None) -> dict:
    """Run (or resume) the training of ``cfg`` in ``run_dir``; returns a summary dict."""
    import jax.numpy as jnp

    from controllers.bgs.controller import save_checkpoint
    from controllers.bgs.optimizer import BGS
    from harness.robot import load_robot
    from harness.records import atomic_write_text

    if log is None:
        import logging

        log = logging.getLogger("harness.train").info  # Hydra: console + <run dir>/train.log
    run = validate(cfg)
    tc = train_config(cfg.train)
    if run.controller_target != "controllers.bgs.BGSController":
        raise ConfigError(f"harness.train trains controller=bgs, got {run.controller_target}")
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    robot = load_robot()
    arch = run.controller.arch()
    ws = robot.workspace()
    resume_key = _resume_key(cfg)
    opt = BGS(tc.bgs())

    if (run_dir / STATE_FILE).exists():
        state, normaliser, extra, log_text = load_state(run_dir)
        if extra.get("resume_key") != resume_key:
            raise ConfigError(
                f"{run_dir}: holds a run of a different config (resume key {extra.get('resume_key')} != "
                f"{resume_key}); use another run dir (hydra.run.dir=...)")
        log(f"resuming at iteration {int(state.iteration)} ({extra['episodes']} episodes) from {run_dir}")
    else:
        theta0, normaliser, init_meta = initial_policy(tc, run, robot, run_dir, log)
        state = opt.init(theta0)
        extra = {"resume_key": resume_key, "episodes": 0, "wall_s": 0.0, "best_catch_rate": -1.0,
                 "best_iteration": -1, "init": init_meta.get("init", ""),
                 "pretrain_episodes": init_meta.get("pretrain_episodes", 0),
                 "pretrain_wall_s": init_meta.get("pretrain_wall_s", 0.0)}
        log_text = _log_text_header()
    atomic_write_text(run_dir / LOG_FILE, log_text)  # rewind the log to the checkpoint

    eval_throws = reachable_throws(run.thrower, tc.seed + tc.eval_seed_offset, 0, tc.eval_trials, ws, run.ball)
    spec = WorkerSpec(run.backend_target, run.backend, run.ball, run.predictor_model, arch, run.loop, tc.reward)
    pool = make_pool(tc, spec)
    n_par = max(1, tc.n_workers)
    t_start = time.perf_counter() - float(extra["wall_s"])
    meta_common = {"arch": arch.to_json(), "thrower": run.thrower.name, "backend": run.backend.name,
                   "train_seed": tc.seed, "eval_seed": tc.seed + tc.eval_seed_offset}

    def evaluate(theta) -> tuple[float, float]:
        chunks = [eval_throws[i::n_par * 2] for i in range(n_par * 2)]
        res = pool.map([(np.asarray(theta, np.float32), normaliser, c) for c in chunks if c])
        flat = [r for part in res for r in part]
        caught = np.mean([c for _, c, _ in flat])
        rew = np.nanmean([r for r, _, _ in flat]) if any(math.isfinite(r) for r, _, _ in flat) else float("nan")
        return float(caught), float(rew)

    def append(row: dict) -> None:
        nonlocal log_text
        text = _log_row_text(row)
        log_text += text
        with open(run_dir / LOG_FILE, "a") as f:
            f.write(text)
            f.flush()

    def checkpoint() -> None:
        extra["wall_s"] = time.perf_counter() - t_start
        save_checkpoint(run_dir / "policy.npz", np.asarray(state.theta), normaliser, arch,
                        {**meta_common, "iteration": int(state.iteration), "episodes": extra["episodes"]})
        save_state(run_dir, state, normaliser, extra, log_text)

    def maybe_best(rate: float) -> None:
        if rate > extra["best_catch_rate"]:
            extra["best_catch_rate"] = rate
            extra["best_iteration"] = int(state.iteration)
            save_checkpoint(run_dir / "best.npz", np.asarray(state.theta), normaliser, arch,
                            {**meta_common, "iteration": int(state.iteration), "episodes": extra["episodes"],
                             "eval_catch_rate": rate, "eval_n": len(eval_throws)})

    base = {"phase": tc.phase, "backend": run.backend.name, "thrower": run.thrower.name}
    try:
        if int(state.iteration) == 0 and "initial_eval" not in extra and tc.eval_every > 0:
            rate, rew = evaluate(state.theta)
            extra["episodes"] += len(eval_throws)
            extra["initial_eval"] = rate
            maybe_best(rate)
            append({**base, "iteration": 0, "episodes": extra["episodes"],
                    "wall_s": time.perf_counter() - t_start, "mean_reward": None,
                    "eval_catch_rate": rate, "eval_n": len(eval_throws), "eval_reward": rew})
            log(f"iteration 0: held-out catch rate {rate:.3f} (n={len(eval_throws)})")
            checkpoint()
        while int(state.iteration) < tc.iterations and extra["episodes"] < tc.max_episodes:
            it = int(state.iteration)
            deltas = opt.ask(state)
            plus, minus = opt.candidates(state, deltas)
            plus, minus = np.asarray(plus, np.float32), np.asarray(minus, np.float32)
            tp, tm = iteration_throws(tc, it, run.thrower, ws, run.ball)
            n = tc.num_directions
            tasks = [(plus[i], normaliser, tp[i]) for i in range(n)] + [(minus[i], normaliser, tm[i]) for i in range(n)]
            res = pool.map(tasks)
            rewards = np.array([np.mean([r for r, _, _ in part]) for part in res], dtype=np.float32)
            caught = np.mean([c for part in res for _, c, _ in part])
            r_plus, r_minus = rewards[:n], rewards[n:]
            est = opt.gradient_estimate(deltas, jnp.asarray(r_plus), jnp.asarray(r_minus))
            state = opt.tell(state, deltas, jnp.asarray(r_plus), jnp.asarray(r_minus))
            extra["episodes"] += 2 * n * tc.throws_per_direction
            row = {**base, "iteration": int(state.iteration), "mean_reward": float(np.nanmean(rewards)),
                   "train_catch_rate": float(caught), "n_valid": int(est.n_valid)}
            if tc.eval_every and int(state.iteration) % tc.eval_every == 0:
                rate, rew = evaluate(state.theta)
                extra["episodes"] += len(eval_throws)
                maybe_best(rate)
                row.update(eval_catch_rate=rate, eval_n=len(eval_throws), eval_reward=rew)
            row.update(episodes=extra["episodes"], wall_s=time.perf_counter() - t_start)
            append(row)
            log(f"iteration {row['iteration']}: reward {row['mean_reward']:.3f}, train catch {caught:.2f}"
                + (f", held-out catch {row['eval_catch_rate']:.3f}" if "eval_catch_rate" in row else "")
                + f", {extra['episodes']} episodes, {row['wall_s']:.0f} s")
            if int(state.iteration) % tc.checkpoint_every == 0:
                checkpoint()
        checkpoint()
    finally:
        pool.close()
    if tc.export_path:
        src = run_dir / ("best.npz" if (run_dir / "best.npz").exists() else "policy.npz")
        from controllers.bgs.controller import load_checkpoint

        ck = load_checkpoint(src)
        save_checkpoint(tc.export_path, ck.theta, ck.normaliser, ck.arch, {**ck.metadata, "source": str(src)})
        log(f"exported {src} -> {tc.export_path}")
    return {"iteration": int(state.iteration), "episodes": extra["episodes"],
            "wall_s": extra["wall_s"], "best_catch_rate": extra["best_catch_rate"],
            "best_iteration": extra["best_iteration"], "theta": np.asarray(state.theta)}


register_train()


def _main() -> None:
    import hydra
    from hydra.core.hydra_config import HydraConfig

    @hydra.main(version_base="1.3", config_path="../conf", config_name="train")
    def main(cfg: DictConfig) -> None:
        try:
            train(cfg, Path(HydraConfig.get().runtime.output_dir))
        except ConfigError as exc:
            print(f"config error: {exc}", file=sys.stderr)
            raise SystemExit(2) from None

    main()


if __name__ == "__main__":
    _main()
