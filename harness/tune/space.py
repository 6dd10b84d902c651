"""Parameter spaces: what a tunable declares, and the map between search and natural values.

A strategy searches in *search coordinates* z; a tunable builds its controller from *natural*
values x (the config's units: weights, seconds, gains). Two kinds of space:

* **bounded** (every parameter has finite bounds, e.g. SQP weights): z lives in the unit cube
  [0, 1]^d; ``x = low + z (high - low)``, or log-uniformly ``x = low (high / low)^z`` for a
  ``log`` parameter (weights spanning decades). z outside the cube is clipped, so any strategy
  step gives a valid controller;
* **unbounded** (policy weights): z = x.

Every candidate a strategy proposes goes through :meth:`ParamSpace.to_natural`; the initial
point through :meth:`ParamSpace.to_search`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from harness.config import ConfigError


class SpaceError(ConfigError):
    """A parameter declaration outside what a space allows (names the parameter)."""


@dataclass(frozen=True)
class Param:
    """One tunable scalar: ``name`` (a config field), bounds, initial value, log scale."""

    name: str
    low: float
    high: float
    init: float
    log: bool = False

    def validate(self, prefix: str = "tune.params") -> None:
        where = f"{prefix}.{self.name}"
        if not (math.isfinite(self.low) and math.isfinite(self.high) and self.low < self.high):
            raise SpaceError(f"{where}: bounds must be finite with low < high, got [{self.low}, {self.high}]")
        if self.log and self.low <= 0:
            raise SpaceError(f"{where}: a log-scaled parameter needs low > 0, got {self.low}")
        if not (self.low <= self.init <= self.high):
            raise SpaceError(f"{where}: init must be in [{self.low}, {self.high}], got {self.init}")


@dataclass(frozen=True)
class ParamSpace:
    """``names`` (d,), arrays ``low``, ``high``, ``init`` (d,) float and ``log`` (d,) bool."""

    names: tuple[str, ...]
    low: np.ndarray
    high: np.ndarray
    init: np.ndarray
    log: np.ndarray
    bounded: bool

    @staticmethod
    def of(params: Sequence[Param], prefix: str = "tune.params") -> "ParamSpace":
        """A bounded space from its parameters (validated; names unique)."""
        if not params:
            raise SpaceError(f"{prefix}: at least one parameter is needed")
        names = tuple(p.name for p in params)
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise SpaceError(f"{prefix}: parameter {dup[0]!r} given twice")
        for p in params:
            p.validate(prefix)
        arr = lambda attr: np.array([float(getattr(p, attr)) for p in params])  # noqa: E731
        return ParamSpace(names, arr("low"), arr("high"), arr("init"), np.array([p.log for p in params]), True)

    @staticmethod
    def unbounded(init: np.ndarray, name: str = "theta") -> "ParamSpace":
        """The identity space of a flat vector (policy weights), d = ``init.size``."""
        init = np.asarray(init, dtype=np.float64).ravel()
        d = init.size
        return ParamSpace(tuple(f"{name}[{i}]" for i in range(d)), np.full(d, -np.inf), np.full(d, np.inf),
                          init, np.zeros(d, bool), False)

    @property
    def dim(self) -> int:
        return len(self.names)

    def _log_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lo = np.where(self.log, np.log(np.where(self.log, self.low, 1.0)), self.low)
        hi = np.where(self.log, np.log(np.where(self.log, self.high, 1.0)), self.high)
        return lo, hi

    def to_natural(self, z: np.ndarray) -> np.ndarray:
        """Search point (d,) -> natural values (d,), clipped into the bounds."""
        z = np.asarray(z).ravel()
        if z.size != self.dim:
            raise SpaceError(f"a point of this space has {self.dim} coordinates, got {z.size}")
        if not self.bounded:
            return z.copy()  # dtype kept (a float32 policy stays float32)
        z = z.astype(np.float64)
        lo, hi = self._log_bounds()
        u = lo + np.clip(z, 0.0, 1.0) * (hi - lo)
        return np.clip(np.where(self.log, np.exp(u), u), self.low, self.high)

    def to_search(self, x: np.ndarray) -> np.ndarray:
        """Natural values (d,) -> search point (d,) (the inverse of :meth:`to_natural` inside the bounds)."""
        x = np.asarray(x).ravel()
        if not self.bounded:
            return x.copy()
        x = x.astype(np.float64)
        lo, hi = self._log_bounds()
        xc = np.clip(x, self.low, self.high)
        u = np.where(self.log, np.log(np.where(self.log, xc, 1.0)), xc)
        return (u - lo) / (hi - lo)

    def search_bounds(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(lower, upper) of the search coordinates: the unit cube, or None when unbounded."""
        return (np.zeros(self.dim), np.ones(self.dim)) if self.bounded else None

    def as_dict(self, x: np.ndarray) -> dict[str, float]:
        """Natural values by parameter name (bounded spaces; for tuned-parameter files)."""
        return {n: float(v) for n, v in zip(self.names, np.asarray(x, dtype=float).ravel())}


def field_space(base: object, params: Sequence[str], table: dict[str, tuple[float, float, bool]],
                bounds: dict | None, prefix: str) -> ParamSpace:
    """The box of config fields ``params`` of the frozen config ``base``: (low, high, log) from
    ``table`` (the tunable fields), ``bounds`` ({name: [low, high]}) narrowing or widening them,
    starting at ``base``'s values. Errors name ``<prefix>.params`` / ``<prefix>.bounds.<name>``."""
    bounds = dict(bounds or {})
    unknown = sorted((set(params) | set(bounds)) - set(table))
    if unknown:
        raise SpaceError(f"{prefix}.params: {unknown[0]!r} is not tunable (tunable: {sorted(table)})")
    out = []
    for name in params:
        lo, hi, log = table[name]
        if name in bounds:
            b = list(bounds[name])
            if len(b) != 2:
                raise SpaceError(f"{prefix}.bounds.{name} must be [low, high], got {b}")
            lo, hi = float(b[0]), float(b[1])
        out.append(Param(name, lo, hi, float(getattr(base, name)), log))
    return ParamSpace.of(out, f"{prefix}.params")
