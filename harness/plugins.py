"""Plugin discovery: controllers, backends and other pieces register themselves.

A plugin is a package that declares an entry point in the ``agile_catching.plugins`` group of
its ``pyproject.toml`` (as pytest and Hydra plugins do)::

    [project.entry-points."agile_catching.plugins"]
    sqp = "controllers.sqp:register"

and exposes ``register(registry: Registry) -> None``, which adds what it provides::

    def register(registry):
        registry.add(CONTROLLER, "sqp", target="controllers.sqp.controller.SQPController", schema=SQPConfig)

The framework never names a plugin: :func:`discover` loads every entry point of the group and
the config layer (:mod:`harness.config`) builds Hydra's ConfigStore from the registry. Adding a
plugin is one entry-point line plus its ``register`` function (then ``pip install -e .`` so the
entry point reaches the package metadata).

Construction contract of a target (what the composition root, ``harness.run``, calls):

* ``CONTROLLER``: ``target(config, robot=RobotModel, predictor=Predictor)`` -> a
  :class:`harness.protocols.Controller`; ``config`` is the validated frozen ``schema`` instance.
* ``BACKEND``: ``target(cfg=config, ball=BallParams, robot=RobotModel)`` -> a
  :class:`harness.protocols.Backend`.
* ``TRACE_RENDERER``: a function ``(trace: EpisodeTrace, path: Path, *, title: str = "") -> Path``
  that writes an animation of a recorded trial (no schema).

A ``schema`` is a frozen dataclass whose ``validate()`` names the offending field as
``<kind>.<field>`` with its allowed range; its fields are the Hydra config group's keys.
"""

from __future__ import annotations

import functools
import importlib
from dataclasses import dataclass
from importlib.metadata import entry_points

ENTRY_POINT_GROUP = "agile_catching.plugins"
CONTROLLER = "controller"
BACKEND = "backend"
TRACE_RENDERER = "trace_renderer"
KINDS = (CONTROLLER, BACKEND, TRACE_RENDERER)
CONFIGURABLE = (CONTROLLER, BACKEND)  # kinds that are Hydra config groups (need a schema)


class PluginError(RuntimeError):
    """A plugin registered something inconsistent, or a requested piece is not registered."""


@dataclass(frozen=True)
class Entry:
    """One registered piece."""

    kind: str  # one of KINDS
    name: str  # its name within the kind (a config group's schema name, e.g. "sqp")
    target: str  # "package.module.Name": the constructor / function, imported on first use
    schema: type | None  # frozen config dataclass (CONFIGURABLE kinds), else None
    plugin: str  # the entry point that registered it

    def load(self):
        """The target object (its module is imported now)."""
        module, _, attr = self.target.rpartition(".")
        try:
            return getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError) as exc:
            raise PluginError(f"{self.kind} {self.name!r} (plugin {self.plugin!r}): cannot load "
                              f"{self.target!r}: {exc}") from exc


class Registry:
    """What the discovered plugins registered, by (kind, name)."""

    def __init__(self) -> None:
        self._entries: dict[tuple[str, str], Entry] = {}
        self._current_plugin = "<direct>"

    def add(self, kind: str, name: str, target: str, schema: type | None = None) -> None:
        """Register ``target`` as ``name`` of ``kind`` (with its config ``schema``)."""
        if kind not in KINDS:
            raise PluginError(f"plugin {self._current_plugin!r}: unknown kind {kind!r} (known: {list(KINDS)})")
        if kind in CONFIGURABLE and schema is None:
            raise PluginError(f"plugin {self._current_plugin!r}: {kind} {name!r} needs a config schema")
        if not name or "/" in name or name != name.strip():
            raise PluginError(f"plugin {self._current_plugin!r}: bad {kind} name {name!r}")
        if "." not in target:
            raise PluginError(f"plugin {self._current_plugin!r}: {kind} {name!r}: target must be "
                              f"'package.module.Name', got {target!r}")
        key = (kind, name)
        if key in self._entries:
            other = self._entries[key].plugin
            raise PluginError(f"{kind} {name!r} registered twice (plugins {other!r} and {self._current_plugin!r})")
        self._entries[key] = Entry(kind, name, target, schema, self._current_plugin)

    def load_plugin(self, name: str, register) -> None:
        """Run one plugin's ``register`` function, attributing its entries to ``name``."""
        self._current_plugin = name
        try:
            register(self)
        finally:
            self._current_plugin = "<direct>"

    def entries(self, kind: str | None = None) -> list[Entry]:
        """Registered entries (of one kind), sorted by (kind, name)."""
        return sorted((e for e in self._entries.values() if kind is None or e.kind == kind),
                      key=lambda e: (e.kind, e.name))

    def get(self, kind: str, name: str) -> Entry:
        try:
            return self._entries[(kind, name)]
        except KeyError:
            known = [e.name for e in self.entries(kind)]
            raise PluginError(f"no {kind} {name!r} registered (registered: {known}); is its plugin "
                              f"installed (pip install -e .) with an {ENTRY_POINT_GROUP!r} entry point?") from None


@functools.lru_cache(maxsize=1)
def discover() -> Registry:
    """The registry filled by every installed plugin's ``register`` (loaded once per process)."""
    from harness.quiet import silence_third_party_output

    silence_third_party_output()  # plugins import PyBullet / JAX (also in a joblib worker unpickling a config)
    registry = Registry()
    for ep in sorted(entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name):
        try:
            register = ep.load()
        except Exception as exc:  # a broken plugin is named, not silently skipped
            raise PluginError(f"plugin {ep.name!r} ({ep.value}) failed to import: {type(exc).__name__}: {exc}") from exc
        registry.load_plugin(ep.name, register)
    return registry
