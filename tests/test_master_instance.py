"""The master's per-step value handling without FMUs: the NaN check on the output buffers
(orchestrator/master/instance.py) and the row of a communication point (orchestrator/master/session.py)."""
from __future__ import annotations

import math
from ctypes import c_double
from types import SimpleNamespace

import pytest

from orchestrator.master.instance import FmuComponent
from orchestrator.master.session import Session


def _component(reals: list[float]) -> FmuComponent:
    """An FmuComponent holding ``reals`` as its last-read Real outputs x0, x1, ... (no FMU behind it)."""
    comp = FmuComponent.__new__(FmuComponent)
    names = [f"x{i}" for i in range(len(reals))]
    buf = (c_double * len(reals))(*reals)
    comp._by_type = {"Real": [SimpleNamespace(name=n) for n in names]}
    comp._real_buffers = [buf]
    comp._nan_fast = True
    comp.values = dict(zip(names, buf))
    return comp


@pytest.mark.parametrize("reals, expected", [
    ([1.0, 2.0, 3.0], None),
    ([1.0, math.nan, 3.0], "x1"),
    ([math.nan, math.nan], "x0"),
    ([math.inf, -math.inf, 1.0], None),  # the buffer's sum is NaN, no value is: the slow check says so
    ([math.inf, -math.inf, math.nan], "x2"),
    ([1e308, 1e308, -1e308], None),  # the sum overflows to inf, not NaN
    ([-0.0, 0.0], None),
])
def test_first_nan_names_the_first_nan_output_or_none(reals, expected):
    assert _component(reals).first_nan() == expected


def test_first_nan_without_fast_buffers_reads_the_values():
    comp = _component([1.0, 2.0])
    comp._nan_fast = False
    comp.values["x1"] = math.nan
    assert comp.first_nan() == "x1"


class _Rows:
    def __init__(self):
        self.rows = []

    def record(self, t, values):
        self.rows.append((t, list(values)))


def test_row_in_column_order_from_the_current_value_dicts():
    """The row holds every column's latest value in column order (runs of one component, a single-column
    run, a component seen twice), read from each component's ``values`` at each row: a branch replaces
    that dict (orchestrator/master/branch.py)."""
    a, b = SimpleNamespace(values={"p": 1.0, "q": 2.0}), SimpleNamespace(values={"r": True})
    s = Session.__new__(Session)
    s.components = {"a": a, "b": b}
    s.columns = [("a", "q"), ("a", "p"), ("b", "r"), ("a", "p")]
    s.recorder, s.limits, s.peak_q = _Rows(), None, None
    s.record(1.0)
    a.values = {"p": -0.0, "q": math.nan}
    b.values["r"] = False
    s.record(2.0)
    assert s.recorder.rows[0] == (1.0, [2.0, 1.0, True, 1.0])
    t, row = s.recorder.rows[1]
    assert t == 2.0 and math.isnan(row[0]) and row[1:] == [-0.0, False, -0.0]
    assert math.copysign(1.0, row[1]) == -1.0
