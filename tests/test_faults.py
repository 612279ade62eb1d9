"""Every fault leaves a consistent, marked result (issue #15).

One test (or a few) per numbered case of the issue; each fails without its fix (how is
said in its docstring). Most run the CLI in a subprocess on the real Vehicle FMU and
the Command test controller (tests/fmus/command_fmu.py), whose injectable faults are:
discard, exception (pythonfmu: fmi2Fatal), NaN, inf, a hang at doStep k, and a slow
step (``step_sleep_s``) for kills, signals and wall-time limits.

Exit codes under test (orchestrator/cli.py, README): 0 ok, 1 failed, 2 scenario or
usage error, 3 missed target, 4 timeout, 5 file I/O error, 130 SIGINT, 143 SIGTERM.
"""
from __future__ import annotations

import json
import os
import resource
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.conftest_master import REPO, command_ssd, make_scenario, test_fmus  # noqa: F401 (fixture)



def _env(tmpdir: Path | None = None) -> dict:
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
    if tmpdir is not None:
        tmpdir.mkdir(parents=True, exist_ok=True)
        env["TMPDIR"] = str(tmpdir)
    return env


def cli(*args, cwd: Path, timeout: float = 60, tmpdir: Path | None = None, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "orchestrator", *map(str, args)], cwd=cwd, env=_env(tmpdir),
                          capture_output=True, text=True, timeout=timeout, **kw)


def popen(*args, cwd: Path, tmpdir: Path | None = None) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "orchestrator", *map(str, args)], cwd=cwd, env=_env(tmpdir),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_rows(csv: Path, n: int, proc: subprocess.Popen, timeout: float = 30.0, below: int = 10**9) -> None:
    """Wait until ``csv`` has ``n`` to ``below - 1`` data rows (the run is under way)."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if proc.poll() is not None:
            raise AssertionError(f"the run ended early (rc {proc.returncode}): {proc.stderr.read()[-2000:]}")
        if csv.exists() and n < len(csv.read_text().splitlines()) <= below:
            return
        time.sleep(0.05)
    raise AssertionError(f"{csv} did not reach {n} rows in {timeout} s")


def _rows_whole(csv: Path) -> int:
    """Data rows of a CSV, asserting that each has the header's number of cells and ends with a newline."""
    text = csv.read_text()
    assert text.endswith("\n"), f"last line cut: {text[-200:]!r}"
    lines = text.splitlines()
    width = len(lines[0].split(","))
    for ln in lines[1:]:
        assert len(ln.split(",")) == width, ln
    return len(lines) - 1


@pytest.fixture
def fmus(built_fmus, test_fmus):  # noqa: F811
    return {"Vehicle": built_fmus["Vehicle"], "Command": test_fmus["Command"]}


def _scenario(tmp_path: Path, fmus, attrs: str = 'stepsStage1="20" stepsStage2="20"', tolerances: str | None = None,
              **params) -> Path:
    """Vehicle + Command (alpha 5 deg, t_f_pred 380 s): reaches its cut-off; Command's wide default
    tolerances (tests/conftest_master.py) make it "ok" unless ``tolerances`` are given."""
    params = {"alpha_command_deg": 5.0, "t_f_pred_command_s": 380.0, **params}
    kw = {} if tolerances is None else {"tolerances": tolerances}
    return make_scenario(tmp_path / "s", fmus, command_ssd(command_params=params, master_attrs=attrs, **kw))


# ----------------------------------------------------------------------
# Case 1: a killed rerun must not leave the previous run's summary

def test_killed_rerun_leaves_a_running_summary_not_the_previous_one_and_next_start_sweeps_temp(tmp_path, fmus):
    """Before: R/summary.json still said "ok" (the previous run) beside the new run's CSV;
    the kill -9 leaked the run's temp folders and nothing swept them."""
    ssd = _scenario(tmp_path, fmus, 'stepsStage1="20" stepsStage2="20"')
    out, tmpdir = tmp_path / "R", tmp_path / "tmp"
    p = cli("run", ssd, "--out", out, "--no-plot", cwd=tmp_path, tmpdir=tmpdir)
    assert p.returncode == 0, p.stderr
    first = json.loads((out / "summary.json").read_text())
    assert first["status"] == "ok"
    proc = popen("run", ssd, "--out", out, "--no-plot", "--set", "command.step_sleep_s=0.3", cwd=tmp_path,
                 tmpdir=tmpdir)
    try:
        _wait_rows(out / "trajectory.csv", 3, proc, below=first["rows"] - 10)  # the new run's CSV
        s = json.loads((out / "summary.json").read_text())
        assert s["status"] == "running", s["status"]
        assert s["pid"] == proc.pid
        proc.kill()
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.communicate()
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "running"  # a reader can tell: interrupted, not finished
    assert s["scenario"]["parameters_applied"]["command"]["step_sleep_s"] == 0.3
    _rows_whole(out / "trajectory.csv")
    leaked = sorted(tmpdir.iterdir())
    assert leaked, "the killed run had temp folders"
    # The next start sweeps the dead run's temp folders (and leaves its own none).
    p = cli("run", ssd, "--out", tmp_path / "R2", "--no-plot", cwd=tmp_path, tmpdir=tmpdir)
    assert p.returncode == 0, p.stderr
    assert sorted(tmpdir.iterdir()) == [], sorted(tmpdir.iterdir())


# ----------------------------------------------------------------------
# Case 2: limits on work, with a one-line refusal

@pytest.mark.parametrize("args, needle", [
    (("--steps-per-stage", "1000000000"), "--steps-per-stage"),
    (("--steps-stage2", "1000000000"), "--steps-stage2"),
    (("--max-extra-steps", "1000000000"), "--max-extra-steps"),
    (("--set", "vehicle.substeps=1000000000"), "substeps"),
    (("--set", "vehicle.alpha_deg=1e300"), "vehicle.alpha_deg"),
])
def test_unbounded_work_and_inputs_are_refused_in_one_line(tmp_path, fmus, args, needle):
    """Before: the first four ran until killed (one data row, no summary, no message);
    --set on an input was accepted and put inf (lift, drag of alpha = 1e300 rad) in the CSV."""
    ssd = _scenario(tmp_path, fmus, 'stepsStage1="20" stepsStage2="20"')
    t0 = time.monotonic()
    p = cli("run", ssd, "--out", tmp_path / "out", "--no-plot", *args, cwd=tmp_path, timeout=40)
    assert time.monotonic() - t0 < 30
    lines = p.stderr.strip().splitlines()
    assert p.returncode in (1, 2), (p.returncode, p.stderr)
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in p.stderr, p.stderr
    assert "expected" in lines[0] or "not a parameter" in lines[0], lines[0]
    if (tmp_path / "out" / "trajectory.csv").exists():
        assert "inf" not in (tmp_path / "out" / "trajectory.csv").read_text()


def test_ssd_steps_over_the_limit_is_a_scenario_error(tmp_path, fmus):
    ssd = _scenario(tmp_path, fmus, 'stepsStage1="20" stepsStage2="2000000000"')
    p = cli("run", ssd, "--out", tmp_path / "out", "--no-plot", cwd=tmp_path, timeout=40)
    assert p.returncode == 2 and "stepsStage2" in p.stderr and len(p.stderr.strip().splitlines()) == 1, p.stderr


def test_max_wall_time_stops_with_status_timeout_and_keeps_the_rows(tmp_path, fmus):
    """Before: no such option (usage error); a slow run ran to its end."""
    ssd = _scenario(tmp_path, fmus, 'stepsStage1="20" stepsStage2="20"', step_sleep_s=0.25)  # >= 10 s of steps
    out = tmp_path / "out"
    p = cli("run", ssd, "--out", out, "--no-plot", "--max-wall-time", "4", cwd=tmp_path)
    assert p.returncode == 4, (p.returncode, p.stderr)
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "timeout" and "--max-wall-time" in s["message"]
    rows = _rows_whole(out / "trajectory.csv")
    assert rows == s["rows"] and 1 <= rows < 41  # the wall time counts from the start (setup included)


def test_hung_fmu_is_stopped_by_the_per_step_wall_clock_limit(tmp_path, fmus):
    """A controller that does not return from doStep 5: before, the run hung for ever."""
    ssd = _scenario(tmp_path, fmus, 'stepsStage1="20" stepsStage2="20"', fail_at_step=5,
                    fail_mode="hang", hang_s=120.0)
    out, tmpdir = tmp_path / "out", tmp_path / "tmp"
    t0 = time.monotonic()
    p = cli("run", ssd, "--out", out, "--no-plot", "--max-step-wall-time", "1", cwd=tmp_path, tmpdir=tmpdir)
    assert time.monotonic() - t0 < 30
    assert p.returncode == 4, (p.returncode, p.stderr)
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "timeout" and s["failure"]["component"] == "command"
    assert "doStep" in s["message"] and "--max-step-wall-time" in s["message"]
    assert _rows_whole(out / "trajectory.csv") == 5
    assert sorted(tmpdir.iterdir()) == []


# ----------------------------------------------------------------------
# Case 3: a full disk

def _limit_file_size(nbytes: int):
    def pre() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # write() then fails with EFBIG, as on a full disk
        resource.setrlimit(resource.RLIMIT_FSIZE, (nbytes, nbytes))
    return pre


def test_full_disk_leaves_whole_rows_names_the_file_and_exits_5(tmp_path, fmus):
    """Files limited to 400 kB (RLIMIT_FSIZE: writes past it fail as on a full disk; the largest
    file unpacked from the FMUs is 346 kB), a CSV of 2,401 rows of a few hundred bytes.

    Before: the last CSV row was cut in half and the error ('[Errno 27] File too large',
    as '[Errno 28] No space left on device') named no file and exited 2."""
    ssd = _scenario(tmp_path, fmus, 'stepsStage1="1200" stepsStage2="1200"')
    out = tmp_path / "out"
    p = cli("run", ssd, "--out", out, "--no-plot", cwd=tmp_path, preexec_fn=_limit_file_size(400_000))
    assert p.returncode == 5, (p.returncode, p.stderr)
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "trajectory.csv" in lines[0] and "Traceback" not in p.stderr, p.stderr
    rows = _rows_whole(out / "trajectory.csv")
    data = (out / "trajectory.csv").read_bytes()
    row_bytes = max(len(ln) for ln in data.splitlines(keepends=True))
    assert 5 < rows < 2401 and 400_000 - 2 * row_bytes < len(data) <= 400_000  # cut back to the last whole row
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "failed" and s["failure"]["kind"] == "io" and s["rows"] == rows


def test_unwritable_output_folder_names_it_and_exits_5(tmp_path, fmus):
    ssd = _scenario(tmp_path, fmus)
    (tmp_path / "file").write_text("x")
    p = cli("run", ssd, "--out", tmp_path / "file" / "out", "--no-plot", cwd=tmp_path)
    assert p.returncode == 5, (p.returncode, p.stderr)
    assert len(p.stderr.strip().splitlines()) == 1 and str(tmp_path / "file") in p.stderr


def test_csv_recorder_never_leaves_a_partial_row(tmp_path, monkeypatch):
    """In-process: a write that fails halfway is cut back to the last whole row."""
    from orchestrator.master import recorder as rec_mod

    rec = rec_mod.CsvRecorder(tmp_path / "t.csv", ["a [1]", "b [1]"])
    rec.record(0.0, [1.0, 2.0])
    real = rec_mod._write

    def half(fd, data):
        real(fd, bytes(data[: len(data) // 2]))
        raise OSError(28, "No space left on device")
    monkeypatch.setattr(rec_mod, "_write", half)
    with pytest.raises(rec_mod.OutputError, match=r"t\.csv.*No space left"):
        rec.record(1.0, [3.0, 4.0])
    monkeypatch.setattr(rec_mod, "_write", real)
    rec.close()
    assert _rows_whole(tmp_path / "t.csv") == 1


# ----------------------------------------------------------------------
# Case 4: a damaged campaign store

def test_damaged_campaign_store_is_refused_in_one_line(tmp_path):
    """Before: a traceback (sqlite3.DatabaseError: file is not a database)."""
    out = tmp_path / "camp"
    out.mkdir()
    (out / "campaign.sqlite").write_bytes(b"this is not a database, " * 200)
    p = cli("campaign", REPO / "ssp" / "closed_loop.ssd", "--runs", "2", "--runner", "synthetic",
            "--out", out, cwd=tmp_path)
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 2 and len(lines) == 1 and "campaign.sqlite" in lines[0], p.stderr
    assert "Traceback" not in p.stderr


def test_store_open_refuses_a_damaged_file(tmp_path):
    from orchestrator.campaign.store import RunStore, StoreError

    (tmp_path / "x.sqlite").write_bytes(b"\x00garbage" * 100)
    with pytest.raises(StoreError, match="x.sqlite"):
        RunStore(tmp_path / "x.sqlite")


# ----------------------------------------------------------------------
# Case 5: an unreachable target is not a success

@pytest.fixture(scope="module")
def closed_loop(built_fmus, tmp_path_factory):
    from orchestrator import ssp

    folder = tmp_path_factory.mktemp("verdict")
    text = (REPO / "ssp" / "closed_loop.ssd").read_text()
    text = text.replace('stepsStage1="400" stepsStage2="400"', 'stepsStage1="40" stepsStage2="40"')
    ssd = make_scenario(folder / "case", {"Vehicle": built_fmus["Vehicle"], "Guidance": built_fmus["Guidance"]},
                        text, name="closed_loop.ssd")
    return ssd


def test_unreachable_target_is_missed_target_with_exit_3(closed_loop, tmp_path):
    """--set guidance.h_f_ft=3e6: before, rc 0 and "ok" with a 41,426 ft altitude error."""
    out = tmp_path / "out"
    p = cli("run", closed_loop, "--out", out, "--no-plot", "--set", "guidance.h_f_ft=3e6", cwd=tmp_path, timeout=120)
    assert p.returncode == 3, (p.returncode, p.stderr)
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "missed_target"
    v = s["verdict"]
    assert v["met"] is False and v["checks"]["h_ft"]["met"] is False
    assert abs(s["terminal_error"]["h_ft"]) > v["checks"]["h_ft"]["tolerance"]
    assert "missed" in p.stderr


def test_run_tolerances_option_replaces_the_verdict_tolerances(closed_loop, tmp_path):
    """run --tolerances (a coarse grid's tolerances): the verdict judges with them; a bad item exits 2."""
    out = tmp_path / "out"
    p = cli("run", closed_loop, "--out", out, "--no-plot", "--set", "guidance.h_f_ft=3e6",
            "--tolerances", "h_ft=1e7 V_ft_s=0.1 gamma_deg=90", cwd=tmp_path, timeout=120)
    assert p.returncode == 0, (p.returncode, p.stderr)
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "ok" and s["verdict"]["met"] is True
    assert s["verdict"]["tolerances"] == {"h_ft": 1e7, "V_ft_s": 0.1, "gamma_deg": 90.0}
    p = cli("run", closed_loop, "--out", tmp_path / "bad", "--no-plot", "--tolerances", "h_ft=x", cwd=tmp_path)
    assert p.returncode == 2 and "h_ft=x" in p.stderr, (p.returncode, p.stderr)


def test_command_missing_its_targets_is_missed_target(tmp_path, fmus):
    ssd = _scenario(tmp_path, fmus, 'stepsStage1="20" stepsStage2="20"',
                    tolerances="h_ft=1 V_ft_s=0.1 gamma_deg=0.001")
    p = cli("run", ssd, "--out", tmp_path / "out", "--no-plot", cwd=tmp_path)
    assert p.returncode == 3, (p.returncode, p.stderr)
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert s["status"] == "missed_target" and s["verdict"]["tolerances"]["h_ft"] == 1.0


# ----------------------------------------------------------------------
# Case 6: signals, campaigns, options, README, messages

@pytest.mark.parametrize("sig, rc", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_sigterm_and_sigint_leave_a_failed_summary_and_no_temp_folders(tmp_path, fmus, sig, rc):
    """Before (SIGTERM): no summary and two temp folders leaked."""
    ssd = _scenario(tmp_path, fmus, 'stepsStage1="20" stepsStage2="20"', step_sleep_s=0.2)
    out, tmpdir = tmp_path / "out", tmp_path / "tmp"
    proc = popen("run", ssd, "--out", out, "--no-plot", cwd=tmp_path, tmpdir=tmpdir)
    try:
        _wait_rows(out / "trajectory.csv", 3, proc)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == rc, (proc.returncode, err)
    assert "Traceback" not in err
    s = json.loads((out / "summary.json").read_text())
    name = {signal.SIGTERM: "terminated", signal.SIGINT: "interrupted"}[sig]
    assert s["status"] == "failed" and s["failure"]["kind"] == name, s["failure"]
    assert _rows_whole(out / "trajectory.csv") == s["rows"] >= 3
    assert sorted(tmpdir.iterdir()) == []


def test_second_campaign_on_the_same_folder_is_refused(tmp_path):
    """Before: both ran every run ("nan runs/min")."""
    from orchestrator.campaign.store import StoreLock

    out = tmp_path / "camp"
    with StoreLock(out):
        p = cli("campaign", REPO / "ssp" / "closed_loop.ssd", "--runs", "2", "--runner", "synthetic",
                "--out", out, cwd=tmp_path)
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 2 and len(lines) == 1 and "another campaign" in lines[0], p.stderr
    assert str(os.getpid()) in lines[0]


def test_campaign_options_are_checked_before_dispatch(tmp_path):
    """Before: --controllers bogus was dispatched and stored as failed rows."""
    out = tmp_path / "camp"
    p = cli("campaign", REPO / "ssp" / "closed_loop.ssd", "--runs", "2", "--controllers", "zeroth,bogus",
            "--out", out, cwd=tmp_path)
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 2 and len(lines) == 1 and "bogus" in lines[0] and "first_pulse" in lines[0], p.stderr
    assert not (out / "campaign.sqlite").exists()


def test_readme_names_the_store_the_campaign_writes():
    from orchestrator.campaign import STORE_NAME

    readme = (REPO / "README.md").read_text()
    assert STORE_NAME == "campaign.sqlite" and STORE_NAME in readme and "runs.sqlite" not in readme


def _archive(ssd: Path, arc: Path, edit=lambda t: t, extra: dict | None = None) -> Path:
    import zipfile

    with zipfile.ZipFile(arc, "w") as z:
        for f in ssd.parent.rglob("*"):
            if f.is_file():
                if f == ssd:
                    z.writestr("SystemStructure.ssd", edit(f.read_text()))
                else:
                    z.write(f, f.relative_to(ssd.parent).as_posix())
        for name, data in (extra or {}).items():
            z.writestr(name, data)
    return arc


@pytest.mark.parametrize("case", ["broken_fmu", "fault"])
def test_messages_do_not_name_removed_temp_folders(tmp_path, fmus, case):
    """Before: 'error: /tmp/orchestrator_run_zeux55dl/ssp/resources/Broken.fmu: not a valid FMU (zip)
    archive' named the unpack folder, removed by then; now the archive member is named."""
    ssd = _scenario(tmp_path, fmus, 'stepsStage1="20" stepsStage2="20"', fail_at_step=3,
                    fail_mode="discard")
    if case == "broken_fmu":
        arc = _archive(ssd, tmp_path / "case.ssp", lambda t: t.replace("resources/Command.fmu", "resources/Broken.fmu"),
                       {"resources/Broken.fmu": b"not a zip"})
    else:
        arc = _archive(ssd, tmp_path / "case.ssp")
    tmpdir = tmp_path / "tmp"
    p = cli("run", arc, "--out", tmp_path / "out", "--no-plot", cwd=tmp_path, tmpdir=tmpdir)
    assert p.returncode == (2 if case == "broken_fmu" else 1), p.stderr
    text = p.stdout + p.stderr
    if (tmp_path / "out" / "summary.json").exists():
        text += (tmp_path / "out" / "summary.json").read_text()
    assert str(tmpdir) not in text, [ln for ln in text.splitlines() if str(tmpdir) in ln][:3]
    if case == "broken_fmu":
        assert "case.ssp!resources/Broken.fmu" in p.stderr, p.stderr


# ----------------------------------------------------------------------
# The master's answer to each injected fault (fault-injection FMU; hang above)

@pytest.mark.parametrize("mode, blamed, words", [("discard", "command", ["injected failure"]),
                                                  ("nan", "command", ["alpha_deg is NaN"]),
                                                  ("inf", "vehicle", ["input alpha_deg = inf", "expected a finite"])])
def test_injected_faults_fail_cleanly_naming_the_component(tmp_path, fmus, mode, blamed, words):
    """discard and NaN: the controller is named; inf: the vehicle refuses its out-of-range input
    at doStep (a discard naming the variable and the value)."""
    ssd = _scenario(tmp_path, fmus, 'stepsStage1="20" stepsStage2="20"', fail_at_step=4,
                    fail_mode=mode)
    p = cli("run", ssd, "--out", tmp_path / "out", "--no-plot", cwd=tmp_path)
    assert p.returncode == 1, (p.returncode, p.stderr)
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert s["status"] == "failed" and s["failure"]["component"] == blamed
    assert all(w in s["message"] for w in words), s["message"]
    assert s["verdict"]["met"] is None
    assert _rows_whole(tmp_path / "out" / "trajectory.csv") == 4


@pytest.mark.parametrize("status, kind, fatal", [(3, "fmi2Error", False), (4, "fmi2Fatal", True)])
def test_fmi2_error_and_fatal_status_fail_the_step_naming_the_component(status, kind, fatal):
    """fmi2Error is unreachable from a pythonfmu FMU: a fake slave returns it (and fmi2Fatal)."""
    from fmpy.fmi1 import FMICallException

    from orchestrator.master.errors import StepFailure
    from orchestrator.master.instance import FmuComponent
    from orchestrator.master.session import Session
    from orchestrator.master.stopping import StepCaller

    class Fake:
        def doStep(self, **kw):
            raise FMICallException("fmi2DoStep", status)

    comp = FmuComponent.__new__(FmuComponent)
    comp.name, comp.slave, comp.step_time_s, comp.steps, comp._sink = "ctl", Fake(), 0.0, 0, {"ctl": []}
    session = Session.__new__(Session)
    session.caller, session.limits, session.recorder, session.fatal, session.abandoned = StepCaller(), None, None, \
        False, False
    with pytest.raises(StepFailure) as e:
        session.step_component(comp, 1.0, 0.5)
    assert e.value.kind == kind and e.value.component == "ctl" and "doStep(t = 1.0 s" in str(e.value)
    assert session.fatal is fatal  # after fmi2Fatal no further FMI call is made


def test_a_run_that_cannot_start_leaves_a_failed_summary_not_a_running_one(tmp_path, fmus):
    """The master refuses the roles (no such output): exit 2, and the summary says failed."""
    ssd = _scenario(tmp_path, fmus, 'stepsStage1="20" stepsStage2="20" tfPredOutput="no_such_output"')
    out = tmp_path / "out"
    p = cli("run", ssd, "--out", out, "--no-plot", cwd=tmp_path)
    assert p.returncode == 2 and "no_such_output" in p.stderr, p.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "failed" and s["failure"]["kind"] == "configuration"


def test_campaign_summary_counts_verdicts_per_controller(tmp_path):
    """A missed target is a finished run (stored ok, with its verdict), counted per controller;
    a run that stopped on a timeout is a failed row."""
    from orchestrator.campaign import CampaignConfig, CampaignResult, summarize
    from orchestrator.campaign.config import DEFAULT_DISPERSIONS
    from orchestrator.campaign.dispersions import load_dispersions
    from orchestrator.campaign.executor import execute_run
    from orchestrator.campaign.store import RunStore

    outs = {0: {"status": "ok", "verdict": {"met": True}}, 1: {"status": "missed_target", "verdict": {"met": False}},
            2: {"status": "timeout", "message": "stopped by --max-wall-time", "verdict": {"met": None}}}
    store = RunStore(tmp_path / "campaign.sqlite")
    for run_id, o in outs.items():
        res = execute_run(lambda spec, o=o: dict(o), {"run_id": run_id, "controller": "zeroth"})
        store.insert(run_id, "zeroth", 1, {}, res["outputs"], res["status"], res["error"])
    cfg = CampaignConfig(scenario="x.ssd", runs=3, seed=1, controllers=("zeroth",),
                         dispersions=load_dispersions(DEFAULT_DISPERSIONS), out_dir=tmp_path)
    res = CampaignResult(status="complete", message="", requested=3, submitted=3, stored=3, duplicates=0,
                         failed=1, wall_time_s=1.0, run_time_s=1.0, runs_per_minute=180.0, workers=1)
    per = summarize(store, cfg, res)["per_controller"]["zeroth"]
    assert per["ok"] == 2 and per["failed"] == 1
    assert per["verdicts"] == {"met": 1, "missed": 1, "not_judged": 0}
    assert "max-wall-time" in per["failures"][0]["error"]


def test_cli_help_documents_every_exit_code(tmp_path):
    p = cli("run", "--help", cwd=tmp_path)
    assert p.returncode == 0
    for code, word in (("0", "tolerances"), ("1", "failed"), ("2", "broken"), ("3", "missed"), ("4", "timeout"),
                       ("5", "written"), ("130", "SIGINT"), ("143", "SIGTERM")):
        assert any(ln.strip().startswith(code) and word in ln for ln in p.stdout.splitlines()) or \
            f"{code} SIGTERM" in p.stdout, (code, p.stdout)
