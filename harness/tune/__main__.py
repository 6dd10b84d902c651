"""``python -m harness.tune``: blackbox tuning of any tunable controller (composition root).

Examples (presets in ``conf/tune/``; see docs/tuning.md)::

    python -m harness.tune tune=sqp_cma                      # SQP weights + timing, CMA-ES
    python -m harness.tune tune=sqp_bgs                      # the same task with BGS
    python -m harness.tune tune=hybrid_switch                # the hybrid's switch thresholds
    python -m harness.tune tune=contextual_sqp               # per-throw SQP parameters, BGS
    python -m harness.tune tune=sqp_cma tune.iterations=40   # continue a run (same run dir)

The tunable is built from ``tune.tunable._target_`` with the validated ``controller`` config
(this module names no plugin). Run directory ``outputs/tune/<preset>/<thrower>/<backend>/seed<seed>/<overrides>``:
``train_log.csv`` (the report's training-log format), ``state.npz`` (resume), ``current.*`` /
``best.*`` (the tunable's export: a ``# @package controller`` YAML of tuned values, or a
policy ``.npz``).
"""

from __future__ import annotations

import sys
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from harness.config import ConfigError, validate
from harness.tune.config import register_tune, resume_key, tune_config
from harness.tune.strategies import make_strategy
from harness.tune.tuner import Schedule, Start, TuneResult, World, run_tuner
from harness.tune.objectives import make_objective


def build_tunable(cfg: DictConfig, run):
    """The ``tune.tunable`` target called with the run's validated controller config."""
    from hydra.utils import get_method

    kwargs = dict(OmegaConf.to_container(cfg.tune.tunable, resolve=True))
    target = kwargs.pop("_target_")
    try:
        factory = get_method(target)
    except Exception as exc:  # noqa: BLE001 - Hydra wraps import errors of every kind
        raise ConfigError(f"tune.tunable._target_: cannot import {target!r} ({exc})") from None
    try:
        return factory(controller=run.controller, prefix="tune.tunable", **kwargs)
    except TypeError as exc:
        raise ConfigError(f"tune.tunable: {exc}") from None


def tune(cfg: DictConfig, run_dir: Path, log=None) -> TuneResult:
    """Run (or resume) the tuning run of ``cfg`` in ``run_dir``."""
    from harness.robot import load_robot

    if log is None:
        import logging

        log = logging.getLogger("harness.tune").info
    run = validate(cfg)
    tc = tune_config(cfg.tune)
    tunable = build_tunable(cfg, run)
    strategy = make_strategy(tc.strategy, tc.bgs, tc.cma)
    space = tunable.space()
    if tc.strategy == "cma" and not space.bounded and space.dim > 200 and not tc.cma.diagonal:
        raise ConfigError(f"tune.cma.diagonal must be true for a {space.dim}-dimensional unbounded space "
                          "(full-covariance CMA-ES is quadratic in the dimension)")
    robot = load_robot()
    world = World(run.thrower, run.ball, run.backend_target, run.backend, run.predictor_model, run.loop,
                  robot.workspace())
    schedule = Schedule(
        iterations=tc.iterations, throws_per_candidate=tc.throws_per_candidate, eval_every=tc.eval_every,
        eval_trials=tc.eval_trials, seed=tc.seed, eval_seed_offset=tc.eval_seed_offset,
        checkpoint_every=tc.checkpoint_every, max_episodes=tc.max_episodes,
        common_random_numbers=tc.common_random_numbers, workers=tc.workers, n_workers=tc.n_workers,
        ray_address=tc.ray_address, config_key="tune",
    )
    meta = {"strategy": tc.strategy, "tunable": tunable.name, "thrower": run.thrower.name,
            "backend": run.backend.name, "tune_seed": tc.seed, "eval_seed": tc.seed + tc.eval_seed_offset}
    return run_tuner(
        run_dir, strategy, world, schedule, make_objective(tc.objective), resume_key(cfg),
        start=lambda: Start(tunable, space.to_search(space.init)),
        restore=tunable.with_arrays,
        log_base={"phase": tc.phase, "backend": run.backend.name, "thrower": run.thrower.name,
                  "strategy": tc.strategy},
        log=log, export_names=("current", "best"), log_extra_columns=("strategy", "sigma"), meta=meta,
        progress=run.progress, best_tiebreak_reward=True,
    )


register_tune()


def main() -> None:
    import hydra
    from hydra.core.hydra_config import HydraConfig

    from harness.cli_help import register_help_resolver

    register_help_resolver()  # ${public_config_groups:} in conf/hydra/help/agile_tune.yaml

    @hydra.main(version_base="1.3", config_path="../../conf", config_name="tune")
    def _app(cfg: DictConfig) -> None:
        try:
            res = tune(cfg, Path(HydraConfig.get().runtime.output_dir))
        except ConfigError as exc:
            print(f"config error: {exc}", file=sys.stderr)
            raise SystemExit(2) from None
        print(f"tuned {res.iteration} iterations, {res.episodes} episodes, best held-out catch rate "
              f"{res.best_catch_rate:.3f} at iteration {res.best_iteration}; {res.run_dir}")

    _app()


if __name__ == "__main__":
    main()
