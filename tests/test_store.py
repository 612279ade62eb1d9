"""The campaign store (orchestrator/campaign/store.py): WAL, one row per run, dedup, identity, durability.

References: SQLite itself (a second connection / another process reads what was
committed), and the primary-key definition (first result wins).
"""
from __future__ import annotations

import json
import math
import sqlite3
import subprocess
import sys

import pytest

from orchestrator.campaign.store import RunStore, StoreMismatchError

IDENT = {"scenario": "s.ssd", "seed": 3, "dispersions_digest": "abc", "steps_per_stage": 50}


def test_store_is_wal_and_row_visible_to_another_connection_immediately(tmp_path):
    db = tmp_path / "c.sqlite"
    s = RunStore(db, IDENT)
    assert s.journal_mode() == "wal"
    s.insert(0, "zeroth", 3, {"isp_s": 430.1}, {"final_weight_lb": 322861.0}, "ok", wall_time_s=1.5, worker="w1")
    # A separate connection (no close, no checkpoint of ours) sees the committed row.
    con = sqlite3.connect(str(db))
    rows = con.execute("SELECT run_id, controller, seed, inputs, outputs, status, wall_time_s FROM runs").fetchall()
    assert rows == [(0, "zeroth", 3, json.dumps({"isp_s": 430.1}), json.dumps({"final_weight_lb": 322861.0}),
                     "ok", 1.5)]
    con.close()
    s.close()


def test_duplicate_run_is_ignored_first_result_wins(tmp_path):
    s = RunStore(tmp_path / "c.sqlite", IDENT)
    assert s.insert(4, "zeroth", 3, {}, {"final_weight_lb": 1.0}, "ok") is True
    assert s.insert(4, "zeroth", 3, {}, {"final_weight_lb": 2.0}, "ok") is False
    assert s.insert(4, "openloop", 3, {}, {"final_weight_lb": 3.0}, "ok") is True  # other controller
    assert s.count() == 2 and s.duplicates_ignored == 1
    assert [r.outputs["final_weight_lb"] for r in s.rows("zeroth")] == [1.0]


def test_missing_lists_only_unstored_pairs(tmp_path):
    s = RunStore(tmp_path / "c.sqlite", IDENT)
    for r in (0, 2, 5):
        s.insert(r, "zeroth", 3, {}, {}, "ok")
    s.insert(1, "openloop", 3, {}, {}, "failed", error="boom")
    assert s.missing(range(6), ["zeroth"]) == [(1, "zeroth"), (3, "zeroth"), (4, "zeroth")]
    assert s.missing(range(3), ["openloop"]) == [(0, "openloop"), (2, "openloop")]
    assert [r.error for r in s.rows("openloop")] == ["boom"]


def test_identity_mismatch_is_refused(tmp_path):
    RunStore(tmp_path / "c.sqlite", IDENT).close()
    RunStore(tmp_path / "c.sqlite", IDENT).close()  # same campaign: fine
    with pytest.raises(StoreMismatchError, match="seed"):
        RunStore(tmp_path / "c.sqlite", IDENT | {"seed": 4})


def test_nonfinite_outputs_are_stored_as_null_json(tmp_path):
    s = RunStore(tmp_path / "c.sqlite", IDENT)
    s.insert(0, "zeroth", 3, {"x": math.nan}, {"terminal_error": {"h_ft": math.inf}}, "failed", "nan output")
    row = next(s.rows())
    assert row.inputs == {"x": None} and row.outputs == {"terminal_error": {"h_ft": None}}


def test_invalid_status_is_refused(tmp_path):
    s = RunStore(tmp_path / "c.sqlite", IDENT)
    with pytest.raises(ValueError, match="status"):
        s.insert(0, "zeroth", 3, {}, {}, "maybe")


def test_committed_row_survives_a_killed_writer_process(tmp_path):
    """A process that stores a row and is then killed (no close) leaves the row on disk."""
    db = tmp_path / "c.sqlite"
    code = (
        "import os, signal\n"
        "from orchestrator.campaign.store import RunStore\n"
        f"s = RunStore({str(db)!r}, {IDENT!r})\n"
        "s.insert(9, 'zeroth', 3, {'a': 1}, {'b': 2}, 'ok')\n"
        "os.kill(os.getpid(), signal.SIGKILL)\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=60)
    assert proc.returncode == -9, proc.stderr
    s = RunStore(db, IDENT)
    assert [(r.run_id, r.inputs, r.outputs) for r in s.rows()] == [(9, {"a": 1}, {"b": 2})]
