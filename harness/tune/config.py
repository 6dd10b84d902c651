"""``tune.*``: the schema of ``python -m harness.tune`` (validated before any rollout).

The run's world is the harness's own config groups (``controller``, ``thrower``, ``backend``,
``ball``, ``loop``, ``predictor``: ``conf/tune.yaml`` = ``conf/config.yaml``'s groups plus a
``tune:`` node); ``tune.tunable`` names what is tuned by its ``_target_``, a callable
``target(controller=<the validated controller config>, prefix="tune.tunable", **other keys)``
returning a :class:`~harness.tune.tunable.Tunable` (``controllers.sqp.tunable.SQPTunable``,
...). Presets: ``conf/tune/*.yaml`` (``python -m harness.tune tune=sqp_cma``).
"""

from __future__ import annotations

import dataclasses
import typing
from dataclasses import dataclass, field
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf

from harness.config import ConfigError, RootSchema, config_hash, register, schema_of, to_domain
from harness.tune.bgs import BGSConfig
from harness.tune.evaluator import WORKERS
from harness.tune.objectives import ObjectiveConfig
from harness.tune.strategies import STRATEGIES, CMAConfig

PHASES = ("sim", "finetune")
# schedule / execution keys that may change between chunks of one run (not in the resume key)
RESUMABLE_KEYS = ("iterations", "max_episodes", "workers", "n_workers", "ray_address", "checkpoint_every")


@dataclass(frozen=True)
class TuneConfig:
    """Hydra schema ``tune`` (``conf/tune.yaml``, presets ``conf/tune/*.yaml``)."""

    strategy: str = "cma"  # "cma" | "bgs"
    bgs: BGSConfig = field(default_factory=lambda: BGSConfig(sigma=0.05, step_size=0.02, num_directions=4, top_k=4))
    cma: CMAConfig = field(default_factory=CMAConfig)
    objective: ObjectiveConfig = field(default_factory=ObjectiveConfig)
    tunable: Any = field(default_factory=dict)  # {_target_: ..., other keys}: what is tuned
    # -- schedule
    seed: int = 2000  # training ledger (>= 1: disjoint from the harness's evaluation seed 0)
    iterations: int = 20
    throws_per_candidate: int = 2
    eval_every: int = 5  # 0: never evaluate
    eval_trials: int = 50
    eval_seed_offset: int = 10_000
    checkpoint_every: int = 1
    max_episodes: int = 100_000  # training + evaluation rollouts, across resumes
    common_random_numbers: bool = True
    phase: str = "sim"  # the log's phase column: "sim" | "finetune"
    # -- execution
    workers: str = "local"  # "local" (spawn pool) | "ray"
    n_workers: int = 2  # 0: in this process
    ray_address: str = ""  # workers=ray: "" = a local Ray, else ray.init(address=...) (e.g. "auto")

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        def bad(name: str, allowed: str) -> ConfigError:
            return ConfigError(f"tune.{name} must be {allowed}, got {getattr(self, name)!r}")

        if self.strategy not in STRATEGIES:
            raise bad("strategy", f"one of {list(STRATEGIES)}")
        try:
            self.bgs.validate("tune.bgs")
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
        self.cma.validate("tune.cma")
        for name, lo in (("iterations", 0), ("throws_per_candidate", 1), ("eval_every", 0), ("eval_trials", 1),
                         ("checkpoint_every", 1), ("max_episodes", 1), ("n_workers", 0), ("eval_seed_offset", 1),
                         ("seed", 0)):
            v = getattr(self, name)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= lo):
                raise bad(name, f"an int >= {lo}")
        if self.n_workers > 64:
            raise bad("n_workers", "<= 64")
        if self.seed + self.eval_seed_offset >= 2**32:
            raise bad("eval_seed_offset", "such that seed + offset < 2**32")
        if self.workers not in WORKERS:
            raise bad("workers", f"one of {list(WORKERS)}")
        if self.phase not in PHASES:
            raise bad("phase", f"one of {list(PHASES)}")
        if not isinstance(self.common_random_numbers, bool):
            raise bad("common_random_numbers", "a bool")
        if not isinstance(self.tunable, dict) or not isinstance(self.tunable.get("_target_"), str):
            raise ConfigError(f"tune.tunable must be a mapping with a _target_ (e.g. "
                              f"controllers.sqp.tunable.SQPTunable), got {self.tunable!r}")


def root_schema_with(node: str, schema: type, name: str) -> type:
    """``RootSchema`` plus one field ``node`` of ``schema`` (a ``base_<x>_config`` root)."""
    hints = typing.get_type_hints(RootSchema)
    fields = [(f.name, hints[f.name], dataclasses.field(default=f.default) if f.default is not dataclasses.MISSING
               else dataclasses.field(default_factory=f.default_factory)) for f in dataclasses.fields(RootSchema)]
    fields.append((node, schema, dataclasses.field(default_factory=schema)))
    return dataclasses.make_dataclass(name, fields)


_STORED: set[str] = set()


def register_root(name: str, node: str, cls: type, schema_name: str) -> None:
    """Store ``name`` (RootSchema + ``node`` validated by the frozen ``cls``) in Hydra's
    ConfigStore, after the harness's own schemas (idempotent)."""
    register()
    if name in _STORED:
        return
    ConfigStore.instance().store(name=name, node=root_schema_with(node, schema_of(cls), schema_name))
    _STORED.add(name)


def node_config(cls: type, node: DictConfig | dict, key: str, what: str, prefixes: dict[str, str]) -> Any:
    """A top-level node (``train`` / ``tune``) -> the frozen ``cls``; ConfigError names
    ``<key>.<field>`` (nested schemas' messages starting with a ``prefixes`` key get its value
    in front, e.g. ``reward.`` -> ``tune.objective.reward.``)."""
    values = OmegaConf.to_container(node, resolve=True) if isinstance(node, DictConfig) else dict(node)
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - known)
    if unknown:
        raise ConfigError(f"{key}.{unknown[0]} is not a {what} option (known: {sorted(known)})")
    try:
        return to_domain(cls, values)
    except ConfigError:
        raise
    except (ValueError, TypeError) as exc:
        msg = str(exc)
        front = next((v for p, v in prefixes.items() if msg.startswith(p)), None)
        if front is not None:
            msg = front + msg
        elif not msg.startswith(f"{key}."):
            msg = f"{key}: {msg}"
        raise ConfigError(msg) from None


def register_tune() -> None:
    """Store ``base_tune_config`` (RootSchema + ``tune``) in Hydra's ConfigStore (idempotent)."""
    register_root("base_tune_config", "tune", TuneConfig, "TuneRootSchema")


def tune_config(node: DictConfig | dict) -> TuneConfig:
    """The ``tune`` node -> :class:`TuneConfig`; ConfigError names ``tune.<field>``."""
    return node_config(TuneConfig, node, "tune", "tuning", {"reward.": "tune.objective."})


def resume_key(cfg: DictConfig) -> str:
    """Hash of what must not change across a resume (not the schedule length or the workers)."""
    return config_hash(cfg, ignore=tuple(f"tune.{k}" for k in RESUMABLE_KEYS), fingerprint_checkpoint=False)
