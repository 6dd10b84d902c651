"""benchmarks/paired_agreement.py: paired agreement of two runs, with made-up records whose every
count is known, and the trace divergence of a flipped trial."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from harness.stats import clopper_pearson
from tests.benchmark_module import load_benchmark
from tests.test_reports import make_record, make_trace, write_job



def _module():
    return load_benchmark("paired_agreement")


def _run(path: Path, caught: list[bool]) -> Path:
    recs = [make_record("sqp", "mechanical", "sim", 0, i, caught=c, reachable=True,
                        outcome="caught" if c else "bounce_out", catch_side="left" if c else "")
            for i, c in enumerate(caught)]  # fmt: skip
    return write_job(path, recs)


def test_counts_intervals_and_flips(tmp_path):
    a = [True] * 16 + [False] * 4  # 16/20
    b = list(a)
    b[0], b[19] = False, True  # one flip each way: 18 of 20 pairs agree, 16/20 vs 16/20
    b[1] = False  # and one more: 15/20
    out = tmp_path / "agree.json"
    result = _module().main([str(_run(tmp_path / "a", a)), str(_run(tmp_path / "b", b)), "--out", str(out)])
    c = result["comparisons"][0]
    assert (c["a"]["caught"], c["b"]["caught"], c["pairs"]) == (16, 15, 20)
    assert c["agree_caught"] == 17 and c["agree_caught_share"] == pytest.approx(0.85)
    assert (c["a_only"], c["b_only"]) == (2, 1) and not c["meets_target"]
    assert (c["b"]["ci_low"], c["b"]["ci_high"]) == pytest.approx(clopper_pearson(15, 20))
    assert c["a_inside_b_ci"] and c["b_inside_a_ci"]
    assert sorted(f["trial"] for f in c["flips"]) == [0, 1, 19]
    assert json.loads(out.read_text())["comparisons"][0]["agree_caught"] == 17


def test_divergence_of_two_traces():
    mod = _module()
    rec = make_record("sqp", "mechanical", "sim", 0, 0, caught=True, outcome="caught")
    a = make_trace(rec, ticks=40)
    b = make_trace(rec, ticks=40)
    q_cmd = b.q_cmd.copy()
    q_cmd[20:, 0] += 0.01  # commands part at tick 20, before the first touch (tick 30)
    ball = b.ball_pos + np.where(np.arange(40)[:, None] >= 10, [0.0, 0.0, -0.003], 0.0)  # 3 mm from tick 10
    b = dataclasses.replace(b, q_cmd=q_cmd, ball_pos=ball)
    d = mod.divergence(a, b)
    assert d["first_touch_s"] == pytest.approx(a.t[30])
    assert d["balls_differ_from_s"] == pytest.approx(a.t[10])
    assert d["commands_differ_from_s"] == pytest.approx(a.t[20]) and d["commands_differ_before_touch"]
    assert d["max_ball_diff_before_touch_m"] == pytest.approx(0.003)


def test_bad_arguments_are_refused(tmp_path):
    mod = _module()
    with pytest.raises(SystemExit):
        mod.main([str(tmp_path)])  # an odd number of directories
    with pytest.raises(SystemExit):
        mod.main([str(tmp_path / "nope"), str(tmp_path)])
