"""``python -m harness.train``: BGS policy training — the BGS-policy case of the generic tuner.

The loop itself is :func:`harness.tune.tuner.run_tuner` with :class:`~harness.tune.strategies.BGSStrategy`
on :class:`controllers.bgs.tunable.BGSPolicyTunable` and the paper's reward
(:class:`harness.tune.objectives.RewardObjective`); this module keeps the training CLI, its
config (``train.*``, unchanged) and the policy's initialisation (checkpoint, pre-training, fresh).

Example (the shipped policy; see docs/bgs_training.md)::

    python -m harness.train controller=bgs backend=sim thrower=mechanical

It shares the harness's config groups (``conf/train.yaml`` = ``conf/config.yaml``'s defaults plus
a ``train:`` node validated by :class:`TrainConfig`). One iteration:

1. ``BGS.ask`` → n directions δ; candidates θ ± σδ;
2. every candidate runs ``throws_per_direction`` PyBullet episodes through
   :func:`harness.loop.run_episode` with ``BGSController.from_params`` and is scored by
   :func:`harness.rewards.episode_reward`. With ``common_random_numbers=true`` both signs
   of a direction get the same throw rows (same ledger trial ⇒ same release, same perception
   noise, same pocket restitution); with ``false`` (fine-tuning, as on a real robot) each
   candidate gets its own throws;
3. ``BGS.tell`` (top-k, NaN pruning) updates θ.

Rollouts run on the tuner's pools (:mod:`harness.tune.evaluator`): a local ``spawn`` process
pool (one PyBullet client, robot and backend per worker, built once in the worker initialiser)
or Ray actors (``train.workers=ray``, optional dependency ``pip install -e .[ray]``);
``n_workers=0`` runs them in this process.

Throws: training throws come from the ledger ``(train.seed, thrower)``, trial blocks per
iteration; evaluation throws from ``(train.seed + train.eval_seed_offset, thrower)`` trials
``0 .. eval_trials-1``, a fixed held-out set — disjoint from the training throws and from the
harness's default evaluation ledger (seed 0) when ``train.seed >= 1``.

Run directory: ``train_log.csv`` (harness/training_log.py format, one row per iteration, row 0
= the initial policy's evaluation), ``state.npz`` (atomic, :mod:`harness.tune.checkpoint`: θ,
optimiser moments, iteration, rng key, normaliser, episodes, wall time, the log so far; the same
keys as before the tuner existed, so older run directories resume), ``policy.npz`` / ``best.npz``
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
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig

from controllers.bgs.pretrain import PretrainConfig
from harness.config import ConfigError, config_hash, validate
from harness.rewards import RewardConfig
from harness.tune.bgs import BGSConfig
from harness.tune.checkpoint import STATE_FILE  # noqa: F401 - the run dir's names, part of this CLI's API
from harness.tune.config import node_config, register_root
from harness.tune.evaluator import WORKERS, candidate_throws, reachable_throws
from harness.tune.objectives import RewardObjective
from harness.tune.strategies import BGSStrategy
from harness.tune.tuner import LOG_FILE, Schedule, Start, World, run_tuner  # noqa: F401 - LOG_FILE as above

PHASES = ("sim", "finetune")
BGS_TARGET = "controllers.bgs.BGSController"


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
    ray_address: str = ""  # workers=ray: "" = a local Ray, else ray.init(address=...) of an existing cluster ("auto")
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

def register_train() -> None:
    """Store ``base_train_config`` (RootSchema + ``train``) in Hydra's ConfigStore (idempotent)."""
    register_root("base_train_config", "train", TrainConfig, "TrainRootSchema")


def train_config(node: DictConfig | dict) -> TrainConfig:
    """The ``train`` node -> :class:`TrainConfig`; ConfigError names ``train.<field>``."""
    return node_config(TrainConfig, node, "train", "training", {"reward.": "train.", "pretrain.": "train."})


RESUMABLE_TRAIN_KEYS = ("iterations", "max_episodes", "workers", "n_workers", "ray_address", "export_path",
                        "checkpoint_every")


def _resume_key(cfg: DictConfig) -> str:
    """Hash of what must not change across a resume (not the schedule length or the workers)."""
    return config_hash(cfg, ignore=tuple(f"train.{k}" for k in RESUMABLE_TRAIN_KEYS), fingerprint_checkpoint=False)


# ----------------------------------------------------------------------------- throws


def iteration_throws(tc: TrainConfig, it: int, thrower, workspace, ball) -> tuple[list, list]:
    """(plus, minus) throw lists of iteration ``it``, one list of ``throws_per_direction`` per
    direction (:func:`harness.tune.evaluator.candidate_throws` with BGS's antithetic groups:
    with common random numbers both signs of a direction share the rows)."""
    n = tc.num_directions
    lists = candidate_throws(np.concatenate([np.arange(n), np.arange(n)]), it, tc.seed, tc.throws_per_direction,
                             tc.common_random_numbers, thrower, workspace, ball)
    return lists[:n], lists[n:]


# ----------------------------------------------------------------------------- initialisation


def initial_policy(tc: TrainConfig, run, robot, run_dir: Path, log) -> tuple[np.ndarray, Any, dict]:
    """θ0 and the (fixed) normaliser: init_checkpoint, else pre-training, else a fresh init."""
    import jax

    from controllers.bgs import pretrain as pt
    from controllers.bgs.controller import load_checkpoint, resolve_checkpoint, save_checkpoint
    from controllers.bgs.policy import init_flat

    arch = run.controller.arch()
    if tc.init_checkpoint:
        key = "train.init_checkpoint"
        ck = load_checkpoint(resolve_checkpoint(tc.init_checkpoint, key=key), key=key)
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


def schedule_of(tc: TrainConfig) -> Schedule:
    return Schedule(
        iterations=tc.iterations, throws_per_candidate=tc.throws_per_direction, eval_every=tc.eval_every,
        eval_trials=tc.eval_trials, seed=tc.seed, eval_seed_offset=tc.eval_seed_offset,
        checkpoint_every=tc.checkpoint_every, max_episodes=tc.max_episodes,
        common_random_numbers=tc.common_random_numbers, workers=tc.workers, n_workers=tc.n_workers,
        ray_address=tc.ray_address, config_key="train",
    )


def train(cfg: DictConfig, run_dir: Path, log=None) -> dict:
    """Run (or resume) the training of ``cfg`` in ``run_dir``; returns a summary dict."""
    from controllers.bgs.controller import load_checkpoint, save_checkpoint
    from controllers.bgs.tunable import BGSPolicyTunable
    from harness.robot import load_robot

    if log is None:
        import logging

        log = logging.getLogger("harness.train").info  # Hydra: console + <run dir>/train.log
    run = validate(cfg)
    tc = train_config(cfg.train)
    if run.controller_target != BGS_TARGET:
        raise ConfigError(f"harness.train trains controller=bgs, got {run.controller_target}")
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    robot = load_robot()
    arch = run.controller.arch()
    world = World(run.thrower, run.ball, run.backend_target, run.backend, run.predictor_model, run.loop,
                  robot.workspace())

    def start() -> Start:
        theta0, normaliser, init_meta = initial_policy(tc, run, robot, run_dir, log)
        extra = {"init": init_meta.get("init", ""), "pretrain_episodes": init_meta.get("pretrain_episodes", 0),
                 "pretrain_wall_s": init_meta.get("pretrain_wall_s", 0.0)}
        return Start(BGSPolicyTunable(arch, normaliser, theta0), theta0, extra)

    def restore(arrays: dict) -> BGSPolicyTunable:
        return BGSPolicyTunable.restore(arch, arrays, arrays["theta"])

    meta = {"arch": arch.to_json(), "thrower": run.thrower.name, "backend": run.backend.name,
            "train_seed": tc.seed, "eval_seed": tc.seed + tc.eval_seed_offset}
    result = run_tuner(
        run_dir, BGSStrategy(tc.bgs(), prefix="train"), world, schedule_of(tc), RewardObjective(tc.reward),
        _resume_key(cfg), start, restore,
        log_base={"phase": tc.phase, "backend": run.backend.name, "thrower": run.thrower.name},
        log=log, export_names=("policy", "best"), meta=meta, progress=run.progress,
    )
    if tc.export_path:
        src = run_dir / ("best.npz" if (run_dir / "best.npz").exists() else "policy.npz")
        ck = load_checkpoint(src)
        save_checkpoint(tc.export_path, ck.theta, ck.normaliser, ck.arch, {**ck.metadata, "source": str(src)})
        log(f"exported {src} -> {tc.export_path}")
    return {"iteration": result.iteration, "episodes": result.episodes, "wall_s": result.wall_s,
            "best_catch_rate": result.best_catch_rate, "best_iteration": result.best_iteration,
            "theta": np.asarray(result.x)}


register_train()


def _main() -> None:
    import hydra
    from hydra.core.hydra_config import HydraConfig

    from harness.cli_help import register_help_resolver

    register_help_resolver()  # ${public_config_groups:} in conf/hydra/help/agile_train.yaml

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
