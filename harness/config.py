"""Hydra schemas: every config group is validated by a dataclass in the ConfigStore.

The domain modules own frozen config dataclasses with a ``validate()`` that names the field and
its allowed range (``ThrowerConfig``, ``BallParams``, ``LoopConfig``, and each plugin's schema).
Frozen dataclasses cannot be used as Hydra schemas directly (OmegaConf marks them read-only, which
forbids command-line overrides), so :func:`schema_of` derives a mutable twin with the same
fields and types. After composition :func:`validate` turns every group back into its frozen
domain object, which runs the range checks before any trial starts.

Schemas come from the framework (thrower, ball) and from the plugin registry
(:func:`harness.plugins.discover`: controllers, backends); this module never names a plugin.
They are stored under the private group ``_schema`` (``_schema/controller/sqp``,
``_schema/thrower``, ...), never in the group they validate, so ``controller=<schema>`` is not
a choosable option; an option's YAML file pulls its schema in with
``defaults: [/_schema/controller/sqp@_here_, _self_]``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import typing
from dataclasses import dataclass, field
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, DictConfig, OmegaConf

from harness import plugins
from harness.ball import BallParams
from harness.loop import LoopConfig
from harness.sequential import StopConfig


class ConfigError(ValueError):
    """A config value outside its allowed range (raised before any trial runs)."""


_SCHEMAS: dict[str, type] = {}  # schema class name -> frozen domain class
_TARGETS: dict[str, str] = {}  # schema class name -> the registered ``_target_``


def schema_of(cls: type, target: str | None = None) -> type:
    """A mutable dataclass twin of the frozen dataclass ``cls`` (nested dataclasses too).

    The twin is a module attribute of ``harness.config`` (named ``<Class>Schema``, or
    ``<Class>Schema_<target>``) so that configs pickle across processes (joblib launcher).
    """
    name = cls.__name__ + "Schema" + (("_" + target.replace(".", "_")) if target else "")
    if name in globals():
        return globals()[name]
    hints = typing.get_type_hints(cls)
    fields: list[tuple] = []
    if target is not None and "_target_" not in {f.name for f in dataclasses.fields(cls)}:
        fields.append(("_target_", str, dataclasses.field(default=target)))
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        if dataclasses.is_dataclass(tp):
            sub = schema_of(tp)
            fields.append((f.name, sub, dataclasses.field(default_factory=sub)))
        elif f.default is not dataclasses.MISSING:
            fields.append((f.name, tp, dataclasses.field(default=f.default)))
        elif f.default_factory is not dataclasses.MISSING:
            fields.append((f.name, tp, dataclasses.field(default_factory=f.default_factory)))
        else:
            fields.append((f.name, tp, dataclasses.field(default=MISSING)))
    schema = dataclasses.make_dataclass(name, fields)
    schema.__module__ = __name__
    globals()[name] = schema
    _SCHEMAS[name] = cls
    if target is not None:
        _TARGETS[name] = target
    return schema


def unknown_keys(values: dict, known: list[str], prefix: str = "") -> None:
    """Raise ConfigError naming the first key of ``values`` not in ``known`` (a typo'd or ``+``
    override), with the closest valid key; ``prefix``: the dotted path of ``values``."""
    import difflib

    unknown = sorted(set(values) - set(known))
    if unknown:
        key = unknown[0]
        close = difflib.get_close_matches(key, known, n=1)
        hint = f"did you mean {prefix}{close[0]}?" if close else f"valid keys: {', '.join(sorted(known))}"
        raise ConfigError(f"{prefix}{key} is not a config key ({hint})")


def to_domain(cls: type, values: dict, prefix: str = "") -> Any:
    """Build the frozen ``cls`` (recursively) from a plain dict; runs its validation. A key that
    is not a field raises ConfigError naming it (``prefix``: the dotted path of ``values``)."""
    hints = typing.get_type_hints(cls)
    unknown_keys(values, [f.name for f in dataclasses.fields(cls)], prefix)
    kwargs = {}
    for f in dataclasses.fields(cls):
        if f.name not in values:
            continue
        v = values[f.name]
        tp = hints[f.name]
        nested = dataclasses.is_dataclass(tp) and isinstance(v, dict)
        kwargs[f.name] = to_domain(tp, v, f"{prefix}{f.name}.") if nested else v
    return cls(**kwargs)


@dataclass
class PredictorSchema:
    model: str = "ballistic"  # "ballistic" (the paper's Newtonian predictor) | "drag"


@dataclass
class RootSchema:
    controller: Any = MISSING
    thrower: Any = MISSING
    backend: Any = MISSING
    ball: Any = MISSING
    predictor: PredictorSchema = field(default_factory=PredictorSchema)
    loop: Any = field(default_factory=lambda: schema_of(LoopConfig)())
    trials: int = 20
    seed: int = 0
    start_trial: int = 0
    save_trajectories: bool = False
    progress: bool = True
    sweep_name: str = "sweep"
    stop: Any = field(default_factory=lambda: schema_of(StopConfig)())  # sequential stopping (run-size keys)


SCHEMA_GROUP = "_schema"  # private ConfigStore group holding every schema (not a choosable option)


def _framework_schemas() -> dict[str, type]:
    """Schemas of the framework's own groups: ConfigStore name -> frozen domain class."""
    from harness.throws import ThrowerConfig

    return {"thrower": ThrowerConfig, "ball": BallParams}


_REGISTERED = False


def register() -> None:
    """Store the root schema and every group's schema in Hydra's ConfigStore (idempotent)."""
    global _REGISTERED
    if _REGISTERED:
        return
    cs = ConfigStore.instance()
    cs.store(name="base_config", node=RootSchema)
    for name, cls in _framework_schemas().items():
        cs.store(group=SCHEMA_GROUP, name=name, node=schema_of(cls))
    for entry in plugins.discover().entries():
        if entry.kind in plugins.CONFIGURABLE:
            cs.store(group=f"{SCHEMA_GROUP}/{entry.kind}", name=entry.name, node=schema_of(entry.schema, entry.target))
    _REGISTERED = True


@dataclass(frozen=True)
class RunConfig:
    """The validated run: frozen domain configs for every group."""

    controller: Any
    thrower: Any
    backend: Any
    ball: BallParams
    predictor_model: str
    loop: LoopConfig
    trials: int
    seed: int
    start_trial: int
    save_trajectories: bool
    progress: bool
    controller_target: str
    backend_target: str
    config_hash: str
    stop: StopConfig = StopConfig()  # sequential stopping (harness.sequential); not in the hash


def _domain_of(node: DictConfig, group: str) -> Any:
    schema_name = getattr(OmegaConf.get_type(node), "__name__", "")
    cls = _SCHEMAS.get(schema_name)
    if cls is None:
        raise ConfigError(
            f"{group}: config has no registered schema (its YAML needs `defaults: [/{SCHEMA_GROUP}/{group}/<name>@_here_, _self_]`)"
        )
    values = OmegaConf.to_container(node, resolve=True)
    target = values.pop("_target_", None)
    if schema_name in _TARGETS and target != _TARGETS[schema_name]:
        raise ConfigError(f"{group}._target_ is set by its plugin ({_TARGETS[schema_name]!r}), got {target!r}")
    try:
        return to_domain(cls, values, f"{group}.")
    except ConfigError:
        raise
    except (ValueError, TypeError) as exc:
        msg = str(exc)
        if not msg.startswith(group):
            msg = f"{group}: {msg}"
        raise ConfigError(msg) from exc


def file_fingerprint(path: str) -> str:
    """sha256 (16 hex) of a file named by a config value (as given, or from the repository
    root), or "missing"."""
    from pathlib import Path

    candidates = [Path(path), Path(__file__).resolve().parent.parent / path]
    for c in candidates:
        if c.is_file():
            return hashlib.sha256(c.read_bytes()).hexdigest()[:16]
    return "missing"


RUN_SIZE_KEYS = ("trials", "progress", "start_trial", "save_trajectories", "sweep_name", "stop", "hydra")


def config_hash(cfg: DictConfig, ignore: tuple[str, ...] = (), fingerprint_checkpoint: bool = True) -> str:
    """Hash of everything that changes a trial's result (not trials/progress/start_trial),
    including the *contents* of a controller's checkpoint file: a retrained policy at the same
    path is a different configuration. ``ignore``: extra dotted keys (e.g. "train.iterations")
    left out; ``fingerprint_checkpoint=False`` hashes the checkpoint path only (training
    overwrites the file it exports to)."""
    container = OmegaConf.to_container(cfg, resolve=True)
    for key in RUN_SIZE_KEYS:
        container.pop(key, None)
    for dotted in ignore:
        *parents, leaf = dotted.split(".")
        node = container
        for part in parents:
            node = node.get(part, {}) if isinstance(node, dict) else {}
        if isinstance(node, dict):
            node.pop(leaf, None)
    replay = container.get("thrower", {}).get("replay_path")
    if isinstance(replay, str) and replay:  # the recording's content, not only its path
        from harness.recorded_throws import load_releases

        try:
            container["thrower"]["replay_sha256"] = load_releases(replay).fingerprint
        except ValueError:
            container["thrower"]["replay_sha256"] = "missing"
    ckpt = container.get("controller", {}).get("checkpoint")
    if fingerprint_checkpoint and isinstance(ckpt, str) and ckpt:
        container["controller"]["checkpoint_sha256"] = file_fingerprint(ckpt)
    blob = json.dumps(container, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def validate(cfg: DictConfig) -> RunConfig:
    """Validate a composed config; raises ConfigError naming the field and its allowed range."""
    if cfg.trials < 1 or cfg.trials > 1_000_000:
        raise ConfigError(f"trials must be in [1, 1000000], got {cfg.trials}")
    if cfg.seed < 0 or cfg.seed >= 2**32:
        raise ConfigError(f"seed must be in [0, 2**32), got {cfg.seed}")
    if cfg.start_trial < 0 or cfg.start_trial + cfg.trials > 2**32:
        raise ConfigError(
            f"start_trial must be >= 0 with start_trial + trials <= 2**32, got {cfg.start_trial}"
        )
    if cfg.predictor.model not in ("ballistic", "drag"):
        raise ConfigError(
            f"predictor.model must be one of ['ballistic', 'drag'], got {cfg.predictor.model!r}"
        )
    loop = _domain_of(cfg.loop, "loop")
    thrower = _domain_of(cfg.thrower, "thrower")
    recorded = thrower.recorded()
    if recorded is not None and cfg.start_trial + cfg.trials > recorded.count:
        raise ConfigError(
            f"thrower.replay_path holds {recorded.count} releases: start_trial + trials must be <= "
            f"{recorded.count}, got {cfg.start_trial} + {cfg.trials}"
        )
    for group in ("controller", "thrower", "backend"):
        name = str(cfg[group].get("name", ""))
        if not name or "/" in name or name.strip() != name:
            raise ConfigError(f"{group}.name must be a non-empty name without '/' or spaces, got {name!r}")
    return RunConfig(
        controller=_domain_of(cfg.controller, "controller"),
        thrower=thrower,
        backend=_domain_of(cfg.backend, "backend"),
        ball=_domain_of(cfg.ball, "ball"),
        predictor_model=cfg.predictor.model,
        loop=loop,
        trials=int(cfg.trials),
        seed=int(cfg.seed),
        start_trial=int(cfg.start_trial),
        save_trajectories=bool(cfg.save_trajectories),
        progress=bool(cfg.progress),
        controller_target=cfg.controller._target_,
        backend_target=cfg.backend._target_,
        config_hash=config_hash(cfg),
        stop=_domain_of(cfg.stop, "stop") if "stop" in cfg else StopConfig(),
    )


def __getattr__(name: str):
    """Schemas are created by :func:`register`; unpickling one in a fresh worker process
    (joblib launcher) looks it up here first, so register on demand."""
    if "Schema" in name:
        register()
        RootSchema()  # creates the nested LoopConfig and StopConfig schemas
        if name in globals():
            return globals()[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
