"""The one validation style of the project: checks that raise a ``ValueError`` naming the field
(``<group>.<field>``, e.g. ``controller.eps_p_m``) and its allowed range or options.

Schemas (frozen dataclasses) call these from ``validate()`` / ``__post_init__``, so bad input
fails when the config is built, before any trial runs; ``harness.config`` turns the error into a
``ConfigError`` for the command line. Messages::

    controller.eps_p_m must be in (0, 0.2], got 0.5
    backend.egm.port must be an integer in [1, 65535], got 0
    cradle.t_s must be > 0, got -1.0
    controller.solver must be one of ['sqp', 'ipopt', 'fatrop'], got 'snopt'
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable, Mapping
from typing import Any


def _shown(value: Any) -> str:
    if isinstance(value, numbers.Real) and not isinstance(value, bool):
        return str(value.item() if hasattr(value, "item") else value)
    return repr(value)


def _bound(x: float) -> str:
    """A bound as written by hand: 0 not 0.0, 1000000 not 1e6, 0.2 as 0.2."""
    x = float(x)
    return str(int(x)) if x.is_integer() and abs(x) < 1e15 else str(x)


def range_text(lo: float | None, hi: float | None, lo_open: bool = False, hi_open: bool = False) -> str:
    """``in [lo, hi]`` (brackets by openness), ``> lo``, ``<= hi``, ...; None = unbounded."""
    if lo is not None and hi is not None:
        return f"in {'(' if lo_open else '['}{_bound(lo)}, {_bound(hi)}{')' if hi_open else ']'}"
    if lo is not None:
        return f"{'>' if lo_open else '>='} {_bound(lo)}"
    if hi is not None:
        return f"{'<' if hi_open else '<='} {_bound(hi)}"
    return "finite"


def require_range(
    name: str,
    value: Any,
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
    integral: bool = False,
) -> None:
    """``value`` must be a finite real (an int when ``integral``; never a bool) within the
    bounds (None = unbounded on that side; ``*_open`` excludes the bound)."""
    is_number = isinstance(value, numbers.Integral if integral else numbers.Real) and not isinstance(value, bool)
    ok = is_number and math.isfinite(value)
    if ok and lo is not None:
        ok = value > lo if lo_open else value >= lo
    if ok and hi is not None:
        ok = value < hi if hi_open else value <= hi
    if not ok:
        kind = "an integer " if integral else ""
        raise ValueError(f"{name} must be {kind}{range_text(lo, hi, lo_open, hi_open)}, got {_shown(value)}")


def require_choice(name: str, value: Any, options: Iterable[Any]) -> None:
    """``value`` must be one of ``options``."""
    options = list(options)
    if value not in options:
        raise ValueError(f"{name} must be one of {options}, got {value!r}")


def require_ranges(prefix: str, obj: Any, ranges: Mapping[str, tuple[float | None, float | None]]) -> None:
    """:func:`require_range` on ``obj.<field>`` for each ``field: (lo, hi)`` (closed bounds),
    named ``<prefix>.<field>``."""
    for field, (lo, hi) in ranges.items():
        require_range(f"{prefix}.{field}", getattr(obj, field), lo, hi)
