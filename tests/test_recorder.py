"""Recording (orchestrator/master/recorder.py): rows on disk as they happen, strict JSON, hashes, plot.

References: the file as another reader (or a killed process) sees it, Python's
json parser in strict mode, hashlib, the PNG signature.
"""
from __future__ import annotations

import hashlib
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from orchestrator.master import recorder as rec
from tests.conftest_master import REPO


def test_column_name_carries_unit():
    assert rec.column_name("vehicle", "h_ft", "ft") == "vehicle.h_ft [ft]"
    assert rec.column_name("vehicle", "burning", None) == "vehicle.burning [1]"


def test_rows_are_on_disk_before_close(tmp_path):
    r = rec.CsvRecorder(tmp_path / "a.csv", ["x.a [ft]", "x.b [1]"])
    r.record(1.0, [0.1, True])
    r.record(2.0, [1 / 3, False])
    lines = (tmp_path / "a.csv").read_text().splitlines()  # another reader, file still open
    assert lines == ["time [s],x.a [ft],x.b [1]", "1.0,0.1,1", f"2.0,{1 / 3!r},0"]
    r.close()
    header, data = rec.read_csv(tmp_path / "a.csv")
    assert data[1, 1] == 1 / 3  # round-trip precision



def test_rows_are_what_csv_writer_writes(tmp_path):
    """Every row as Python's csv.writer writes the cells (floats by repr, Booleans 1/0, ints, strings
    quoted where needed), whichever path formats it: numbers only (-0.0, nan, inf, huge and tiny
    floats, ints, bools) and rows with a string or numpy scalars among them (numpy 2's repr of a
    float64 is 'np.float64(x)': it must not reach the file)."""
    import csv
    import io

    rows = [[-0.0, 0.0, math.nan, math.inf, -math.inf, 1e300, 5e-324, 1 / 3, 7, -2, True, False],
            [0.1, "a,b", 3, False, 2.5, 1.0, 1.0, 1.0, 1.0, 1.0, True, 1],
            [np.float64(0.25), 1.5, np.int64(3), np.bool_(False), 2.5, 1.0, 1.0, 1.0, 1.0, 1.0, True, 1]]
    cols = [f"c.v{k} [1]" for k in range(len(rows[0]))]
    with rec.CsvRecorder(tmp_path / "a.csv", cols) as r:
        for k, row in enumerate(rows):
            r.record(float(k), row)
    expected = io.StringIO()
    w = csv.writer(expected)
    w.writerow(["time [s]"] + cols)
    for k, row in enumerate(rows):
        w.writerow([repr(float(k))] + [("1" if v else "0") if isinstance(v, (bool, np.bool_)) else
                                       repr(float(v)) if isinstance(v, float) else str(v) for v in row])
    assert (tmp_path / "a.csv").read_bytes() == expected.getvalue().encode()
    header, data = rec.read_csv(tmp_path / "a.csv")
    assert math.copysign(1.0, data[0, 1]) == -1.0 and data[0, 7] == 5e-324  # round trip, sign of zero kept

def test_killed_writer_leaves_its_rows(tmp_path):
    """A process killed at row 700 (os._exit: no clean-up) leaves rows 1-699 in the file."""
    code = (f"import os, sys; sys.path.insert(0, {str(REPO)!r})\n"
            "from orchestrator.master.recorder import CsvRecorder\n"
            f"r = CsvRecorder({str(tmp_path / 'k.csv')!r}, ['c.v [s]'])\n"
            "for k in range(1, 700): r.record(float(k), [k * 0.5])\n"
            "os._exit(3)\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=60)
    assert proc.returncode == 3
    header, data = rec.read_csv(tmp_path / "k.csv")
    assert data.shape == (699, 2) and data[-1, 0] == 699.0


def test_record_checks_row_length(tmp_path):
    with rec.CsvRecorder(tmp_path / "a.csv", ["a", "b"]) as r:
        with pytest.raises(ValueError):
            r.record(0.0, [1.0])


def test_summary_is_strict_json_with_nan_as_null(tmp_path):
    p = rec.write_summary(tmp_path / "s.json", {"a": math.nan, "b": [1.0, math.inf], "c": np.float64(2.5),
                                                "d": {"e": np.int64(3)}, "f": Path("/x")})
    text = p.read_text()
    data = json.loads(text, parse_constant=lambda c: pytest.fail(f"non-strict JSON constant {c}"))
    assert data == {"a": None, "b": [1.0, None], "c": 2.5, "d": {"e": 3}, "f": "/x"}


def test_sha256_file_matches_hashlib(tmp_path):
    p = tmp_path / "f.bin"
    p.write_bytes(b"abc" * 1000000)
    assert rec.sha256_file(p) == hashlib.sha256(p.read_bytes()).hexdigest()


def test_environment_versions_has_the_packages():
    v = rec.environment_versions()
    assert v["python"] == sys.version.split()[0]
    import fmpy, numpy, scipy  # noqa: E401

    assert (v["numpy"], v["scipy"]) == (numpy.__version__, scipy.__version__)
    assert v["fmpy"] == fmpy.__version__ and v["pythonfmu"] == "0.7.0"


def test_environment_versions_is_a_new_dict_each_call():
    """Looked up once per process (a memo), but each summary gets its own dict: editing one changes no other."""
    a = rec.environment_versions()
    a["numpy"] = "edited"
    b = rec.environment_versions()
    import numpy

    assert b["numpy"] == numpy.__version__ and b is not a


def test_plot_writes_a_png(tmp_path):
    t = np.linspace(35.0, 370.0, 50)
    p = rec.plot_trajectories(t, [("alpha [deg]", np.sin(t), True), ("h [ft]", t ** 2, False)],
                              tmp_path / "p.png", title="x")
    assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# -- RowCounter and ColumnPeak: a run whose rows nobody keeps, and its peak without reading the CSV back

def test_row_counter_counts_checks_and_writes_nothing(tmp_path):
    c = rec.RowCounter(["a [ft]", "b [1]"])
    assert c.path is None and c.columns == ["time [s]", "a [ft]", "b [1]"]
    c.record(0.0, [1.0, 2])
    c.record(1.0, [math.nan, True])
    assert c.rows == 2
    with pytest.raises(ValueError, match="1 values for 2 columns"):
        c.record(2.0, [1.0])
    c.close()
    c.close()  # idempotent
    with pytest.raises(rec.OutputError, match="closed"):
        c.record(3.0, [1.0, 2])
    assert c.rows == 2 and not any(tmp_path.iterdir())


def _peak_of_csv(tmp_path, times, column, name="peak.csv"):
    """What result.dynamic_pressure computed before ColumnPeak: the CSV read back, numpy.nanargmax."""
    with rec.CsvRecorder(tmp_path / name, ["x [1]", "q [lbf/ft2]"]) as r:
        for t, q in zip(times, column):
            r.record(t, [0.5, q])
    header, data = rec.read_csv(tmp_path / name)
    q = data[:, header.index("q [lbf/ft2]")]
    if not np.any(np.isfinite(q)):
        return None
    k = int(np.nanargmax(q))
    return float(q[k]), float(data[k, 0])


@pytest.mark.parametrize("column", [
    [1.0, 3.0, 2.0, 3.0, 0.5],  # the first of two equal maxima
    [math.nan, 2.0, math.nan, 7.25, 7.0],  # NaN skipped
    [-math.inf, -math.inf, -1.0],
    [1.0, math.inf, 2.0],  # an infinite maximum, after a finite value
    [3, True, 2.5, 4],  # Integer and Boolean cells
    ["text", 1.5, "more", 0.25],  # strings read back as NaN
    [-0.0, 0.0, -0.0],
])
def test_column_peak_is_nanargmax_of_the_csv_read_back(tmp_path, column):
    times = [35.0 + 0.3 * k for k in range(len(column))]
    peak = rec.ColumnPeak(1)
    for t, q in zip(times, column):
        peak.add(t, [0.5, q])
    want = _peak_of_csv(tmp_path, times, column)
    assert peak.found and want is not None
    assert (peak.value, peak.time_s) == want
    assert math.copysign(1.0, peak.value) == math.copysign(1.0, want[0])


@pytest.mark.parametrize("column", [[], [math.nan, math.nan], [math.inf, math.nan], ["a", "b"]])
def test_column_peak_without_a_finite_value_gives_none(tmp_path, column):
    peak = rec.ColumnPeak(1)
    for k, q in enumerate(column):
        peak.add(float(k), [0.5, q])
    assert not peak.found
    if column:
        assert _peak_of_csv(tmp_path, [float(k) for k in range(len(column))], column) is None


def test_column_peak_on_random_rows_matches_nanargmax(tmp_path):
    rng = np.random.default_rng(12)
    column = [float(round(x, int(d))) for x, d in zip(rng.normal(600.0, 150.0, 400), rng.integers(0, 2, 400))]
    column[5] = column[200] = max(column)  # ties: the first is the peak
    column[17] = math.nan
    times = list(np.cumsum(rng.uniform(0.1, 0.4, 400)))
    peak = rec.ColumnPeak(1)
    for t, q in zip(times, column):
        peak.add(t, [0.5, q])
    assert (peak.value, peak.time_s) == _peak_of_csv(tmp_path, times, column)


def test_remove_stale_removes_a_file_and_names_one_it_cannot_remove(tmp_path):
    stale = tmp_path / "trajectory.csv"
    stale.write_text("old\n")
    rec.remove_stale(stale)
    rec.remove_stale(stale)  # absent: nothing to do
    assert not stale.exists()
    (tmp_path / "dir.csv").mkdir()  # unlink of a directory fails
    with pytest.raises(rec.OutputError, match="dir.csv"):
        rec.remove_stale(tmp_path / "dir.csv")
