"""harness/validation.py: the one validation style (field name + allowed range in the error)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from controllers.sqp import SQPConfig
from controllers.sqp.parameters import CostWeights
from harness.ball import BallParams, Predictor
from harness.cradle import CradleParams
from harness.validation import range_text, require_choice, require_range, require_ranges


@pytest.mark.parametrize(
    "kwargs, value, message",
    [
        (dict(lo=0.0, hi=0.2, lo_open=True), 0.5, "x.f must be in (0, 0.2], got 0.5"),
        (dict(lo=0.0, hi=0.2, lo_open=True), 0.0, "x.f must be in (0, 0.2], got 0.0"),
        (dict(lo=1, hi=65535, integral=True), 2.5, "x.f must be an integer in [1, 65535], got 2.5"),
        (dict(lo=1, hi=65535, integral=True), True, "x.f must be an integer in [1, 65535], got True"),
        (dict(lo=0.0, lo_open=True), -1.0, "x.f must be > 0, got -1.0"),
        (dict(hi=10_000), 20_000.0, "x.f must be <= 10000, got 20000.0"),
        (dict(lo=0.0, hi=1.0), math.nan, "x.f must be in [0, 1], got nan"),
        (dict(), math.inf, "x.f must be finite, got inf"),
        (dict(lo=0.0, hi=1.0), "0.5", "x.f must be in [0, 1], got '0.5'"),
        (dict(lo=0.0, hi=1.0), np.float64(1.5), "x.f must be in [0, 1], got 1.5"),
    ],
)
def test_require_range_rejects_with_field_and_range(kwargs, value, message):
    with pytest.raises(ValueError) as err:
        require_range("x.f", value, **kwargs)
    assert str(err.value) == message


def test_require_range_accepts_the_closed_bounds_and_numpy_numbers():
    require_range("x.f", 0.0, 0.0, 1.0)
    require_range("x.f", 1, 0.0, 1.0)
    require_range("x.f", np.float64(0.5), 0.0, 1.0)
    require_range("x.f", np.int64(3), 1, 5, integral=True)
    assert range_text(0.0, 0.5, hi_open=True) == "in [0, 0.5)"


def test_choice_and_ranges_helpers():
    with pytest.raises(ValueError, match=r"^x\.solver must be one of \['a', 'b'\], got 'c'$"):
        require_choice("x.solver", "c", ("a", "b"))

    @dataclass
    class Obj:
        a: float = 0.5
        b: float = 3.0

    require_ranges("grp", Obj(), {"a": (0.0, 1.0)})
    with pytest.raises(ValueError, match=r"^grp\.b must be in \[0, 1\], got 3\.0$"):
        require_ranges("grp", Obj(), {"a": (0.0, 1.0), "b": (0.0, 1.0)})


@pytest.mark.parametrize(
    "build, message",
    [
        (lambda: SQPConfig(eps_p_m=0.5), r"controller\.eps_p_m must be in \(0, 0\.2\], got 0\.5"),
        (lambda: SQPConfig(n_stages=2.5), r"controller\.n_stages must be an integer in \[1, 10\]"),
        (lambda: SQPConfig(solver="snopt"), r"controller\.solver must be one of \['sqp', 'ipopt', 'fatrop'\]"),
        (lambda: CostWeights(1.0, 1.0, 0.0, 0.5).validate(), r"cost_weights\.lam must be > 0, got 0\.0"),
        (lambda: CostWeights(math.nan, 1.0, 1.0, 0.5).validate(), r"cost_weights\.w_p must be >= 0, got nan"),
        (lambda: CradleParams(t_s=-1.0, k_v=1.0, k_w=1.0, v_c=0.5, damping=0.0), r"cradle\.t_s must be > 0, got -1\.0"),
        (lambda: BallParams(mass_kg=20.0), r"ball\.mass_kg must be in \[0\.001, 10\], got 20\.0"),
        (lambda: Predictor("magic"), r"predictor\.model must be one of \['ballistic', 'drag'\]"),
    ],
)
def test_schemas_speak_the_one_style(build, message):
    with pytest.raises(ValueError, match=message):
        build()
