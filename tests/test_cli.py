"""The command line (python -m orchestrator ...), run in subprocesses as a user would.

References: exit codes and stderr as documented in orchestrator/cli.py, the
files on disk, and, for the closed loop, Table 7.1 of the report.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from orchestrator.master import recorder
from tests.conftest_master import REPO, command_ssd, make_scenario, test_fmus  # noqa: F401 (fixture)


def cli(*args: str, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
    return subprocess.run([sys.executable, "-m", "orchestrator", *map(str, args)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture
def fmus(built_fmus, test_fmus):  # noqa: F811
    return {"Vehicle": built_fmus["Vehicle"], "Command": test_fmus["Command"]}


def test_run_good_scenario_writes_csv_summary_plot(tmp_path, fmus):
    ssd = make_scenario(tmp_path / "s", fmus, command_ssd(command_params={"alpha_command_deg": 5.0}))
    p = cli("run", ssd, "--out", tmp_path / "out", "--steps-per-stage", "100", "--set",
            "command.t_f_pred_command_s=380", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert s["status"] == "ok" and s["steps"]["stage1"] == 100
    assert s["scenario"]["parameters_applied"]["command"]["t_f_pred_command_s"] == 380.0
    header, data = recorder.read_csv(tmp_path / "out" / "trajectory.csv")
    assert data.shape[0] == s["rows"] == 1 + sum(s["steps"].values())
    assert (tmp_path / "out" / "trajectories.png").read_bytes()[:4] == b"\x89PNG"
    assert "ok: engine cut-off" in p.stdout


@pytest.mark.parametrize("case,edit,needle", [
    ("bad_xml", lambda t: t.replace("</ssd:Elements>", "</ssd:Elementz>"), "not well-formed"),
    ("unknown_component", lambda t: t.replace('endElement="vehicle" endConnector="alpha_deg"',
                                              'endElement="rocket" endConnector="alpha_deg"'), "rocket"),
    ("unknown_connector", lambda t: t.replace('<ssd:Connector name="alpha_deg" kind="output">',
                                              '<ssd:Connector name="alpha_cmd_deg" kind="output">'), "alpha"),
    ("unknown_parameter", lambda t: t.replace('name="fail_mode"', 'name="failure_mode"'), "failure_mode"),
    ("wrong_type", lambda t: t.replace('<ssv:Integer value="0"/>', '<ssv:Real value="0.5"/>'), "wrong type"),
    ("missing_fmu", lambda t: t.replace("resources/Command.fmu", "resources/Nope.fmu"), "Nope.fmu"),
    ("schema", lambda t: t.replace('kind="input"', 'kind="sideways"', 1), "SystemStructureDescription.xsd"),
])
def test_broken_scenario_one_line_error_exit_2(tmp_path, fmus, case, edit, needle):
    text = edit(command_ssd(command_params={"fail_mode": "discard", "fail_at_step": 0}))
    ssd = make_scenario(tmp_path / "s", fmus, text)
    p = cli("run", ssd, "--out", tmp_path / "out", cwd=tmp_path)
    assert p.returncode == 2, (p.stdout, p.stderr)
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1, p.stderr
    assert "Traceback" not in p.stderr and "scenario.ssd" in lines[0] and needle in lines[0]


def test_run_missing_file_and_bad_set(tmp_path):
    p = cli("run", tmp_path / "nope.ssp", cwd=tmp_path)
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1 and "nope.ssp" in p.stderr
    p = cli("run", tmp_path / "nope.ssp", "--set", "novalue", cwd=tmp_path)
    assert p.returncode == 2 and "component.variable=value" in p.stderr


def test_failing_run_exit_1_keeps_rows(tmp_path, fmus):
    ssd = make_scenario(tmp_path / "s", fmus, command_ssd(command_params={
        "alpha_command_deg": 5.0, "fail_at_step": 120, "fail_mode": "discard"}))
    p = cli("run", ssd, "--out", tmp_path / "out", "--no-plot", cwd=tmp_path)
    assert p.returncode == 1
    assert "run failed" in p.stderr and "Traceback" not in p.stderr
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert s["status"] == "failed" and s["failure"]["component"] == "command"
    header, data = recorder.read_csv(tmp_path / "out" / "trajectory.csv")
    assert data.shape[0] == 120


def test_fatal_controller_exit_1_clean(tmp_path, fmus):
    """An exception inside the FMU (fmi2Fatal): summary written, clean exit 1, no crash."""
    ssd = make_scenario(tmp_path / "s", fmus, command_ssd(command_params={
        "alpha_command_deg": 5.0, "fail_at_step": 30, "fail_mode": "exception"}))
    p = cli("run", ssd, "--out", tmp_path / "out", "--no-plot", cwd=tmp_path)
    assert p.returncode == 1, (p.returncode, p.stderr[-2000:])
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert s["failure"]["kind"] == "fmi2Fatal" and s["rows"] == 30


def test_build_packs_ssp_archives(tmp_path, built_fmus, built_fmus3):
    """``build -o DIR`` packs every scenario into DIR/*.ssp with the FMUs there. DIR starts with copies of the
    session's FMUs (newer than their sources: ``up to date``), so the command packs without building the
    seven FMUs again; the build of them all from an empty folder is tests/test_host_isolation.py's
    ``installed_build`` (a regular install, the same command)."""
    import shutil

    out = tmp_path / "b"
    (out / "fmi3").mkdir(parents=True)
    for fmus, folder in ((built_fmus, out), (built_fmus3, out / "fmi3")):
        for fmu in fmus.values():
            shutil.copy2(fmu, folder / Path(fmu).name)  # keeps the mtime: newer than every source
    p = cli("build", "-o", out, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert "up to date" in p.stdout and "built " not in p.stdout, p.stdout
    packed = sorted((tmp_path / "b").glob("*.ssp"))
    expect = {"open_loop.ssp"} if "OpenLoop" in built_fmus else set()
    if "Guidance" in built_fmus:
        expect.add("closed_loop.ssp")
    assert expect <= {p.name for p in packed}
    for arch in packed:
        with zipfile.ZipFile(arch) as z:
            names = z.namelist()
        assert "SystemStructure.ssd" in names and any(n.startswith("resources/") and n.endswith(".fmu")
                                                      for n in names)
        assert all(n.endswith((".ssv", ".ssm")) or n.startswith("resources/") or n == "SystemStructure.ssd"
                   for n in names)


#: Table 7.1, zeroth-order row: final time s, final weight lb, gamma error deg, h error ft (ERRATA 8: 35 ft).
TABLE_7_1_ZEROTH = (371.50, 322861.0, -0.24, 35.0)


def test_table_7_1_zeroth_order_row_closed_loop_cli(tmp_path, built_fmus):
    """The default closed loop (ssp/closed_loop.ssd, zeroth order) through the CLI reaches the target.

    Tolerances: the report's zeroth-order row moves by +-0.3 s with the end-game
    choice (ERRATA.md, "what the report leaves open"); the final weight by the
    stage-2 flow over that time (4,047.28 lb/s, ERRATA 7); 0.05 deg and 10 ft on
    the terminal errors. The velocity error is zero by construction (cut-off on V).
    """
    fmu_dir = Path(built_fmus["Guidance"]).parent
    assert Path(built_fmus["Vehicle"]).parent == fmu_dir
    p = cli("run", REPO / "ssp" / "closed_loop.ssd", "--fmu-dir", fmu_dir, "--out", tmp_path / "zeroth",
            cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    s = json.loads((tmp_path / "zeroth" / "summary.json").read_text())
    t_ref, w_ref, dgam_ref, dh_ref = TABLE_7_1_ZEROTH
    assert s["status"] == "ok" and s["terminal_state_source"] == "plant cut-off-state outputs"
    assert s["final_time_s"] == pytest.approx(t_ref, abs=0.3)
    assert s["final_weight_lb"] == pytest.approx(w_ref, abs=0.3 * 4047.28)
    assert s["terminal_error"]["gamma_deg"] == pytest.approx(dgam_ref, abs=0.05)
    assert s["terminal_error"]["h_ft"] == pytest.approx(dh_ref, abs=10.0)
    assert s["terminal_error"]["V_ft_s"] == pytest.approx(0.0, abs=1e-6)
    assert s["scenario"]["parameters_applied"]["guidance"]["order"] == "zeroth"
    assert set(s["controller_status_counts"]) == {"0"}  # converged at every step
    assert s["steps"]["stage1"] == 400 and s["steps"]["stage2"] + s["steps"]["extra"] >= 399
    print(f"\nzeroth order via CLI: {s['final_time_s']:.3f} s, {s['final_weight_lb']:.0f} lb, "
          f"dgamma {s['terminal_error']['gamma_deg']:.4f} deg, dh {s['terminal_error']['h_ft']:.2f} ft, "
          f"wall {s['wall_time_s']:.2f} s (Table 7.1: {TABLE_7_1_ZEROTH})")


def test_run_branch_engine_what_if_and_retarget_cli(tmp_path, built_fmus):
    """README's what-if command (report chapter 9): ``--branch-at 200 --branch 'vehicle.isp_scale=0.99'
    --branch 'guidance.h_f_ft=496080'`` (plus isp_scale = 1.0) at 60 steps per stage (zeroth order: its
    verdict tolerances, 100 ft and 0.5 deg, hold at that step count). References: a straight run of the same
    command without branches (the 1.0 branch must equal it to the last bit) and the physics of the what-if
    (a later cut-off, a lighter vehicle)."""
    fmu_dir = Path(built_fmus["Guidance"]).parent
    common = ("--fmu-dir", fmu_dir, "--steps-per-stage", "60")
    ssd = REPO / "ssp" / "closed_loop.ssd"
    p = cli("run", ssd, *common, "--out", tmp_path / "br", "--branch-at", "200",
            "--branch", "vehicle.isp_scale=0.99", "--branch", "guidance.h_f_ft=496080",
            "--branch", "vehicle.isp_scale=1.0", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    straight = cli("run", ssd, *common, "--out", tmp_path / "straight", cwd=tmp_path)
    assert straight.returncode == 0, straight.stderr
    ref = json.loads((tmp_path / "straight" / "summary.json").read_text())
    summaries = [json.loads((tmp_path / "br" / f"branch_{i}" / "summary.json").read_text()) for i in range(3)]
    listed = json.loads((tmp_path / "br" / "branches.json").read_text())
    assert [b["branch"]["changes"] for b in listed] == [{"vehicle": {"isp_scale": 0.99}},
                                                        {"guidance": {"h_f_ft": 496080.0}},
                                                        {"vehicle": {"isp_scale": 1.0}}]
    assert all(s["status"] == "ok" and s["verdict"]["met"] for s in summaries), [s["verdict"] for s in summaries]
    engine, retarget, nominal = summaries
    assert (nominal["final_time_s"], nominal["final_weight_lb"]) == (ref["final_time_s"], ref["final_weight_lb"])
    assert nominal["terminal_error"] == ref["terminal_error"]
    assert engine["final_time_s"] > ref["final_time_s"] + 0.3  # 1 % less thrust: later, lighter
    assert engine["final_weight_lb"] < ref["final_weight_lb"] - 1000.0
    assert retarget["final_time_s"] != ref["final_time_s"]
    assert "branch 0 (vehicle.isp_scale=0.99): ok" in p.stdout


def test_every_documented_command_is_registered():
    """README and the module docstring name these commands; compare3d was once lost in a merge."""
    from orchestrator import cli

    parser = cli.build_parser(None)
    sub = next(a for a in parser._actions if a.dest == "command")
    assert {"build", "run", "jacobi", "compare", "campaign", "compare3d"} <= set(sub.choices)
    assert sub.choices["compare3d"].get_default("func") is not None


def test_branches_exit_with_the_worst_branch_code():
    """``run --branch``: 0 only if every branch is ok; a failure beats a timeout beats a missed target
    (the exit codes of a single run, EXIT_CODES_HELP)."""
    from orchestrator.cli import branches_exit_code, exit_code

    ok, missed, timeout = exit_code("ok"), exit_code("missed_target"), exit_code("timeout")
    failed, io = exit_code("failed"), exit_code("failed", "io")
    assert (ok, missed, timeout, failed, io) == (0, 3, 4, 1, 5)
    assert branches_exit_code([ok, ok]) == 0
    assert branches_exit_code([ok, missed]) == 3
    assert branches_exit_code([missed, timeout, ok]) == 4
    assert branches_exit_code([missed, io, failed]) == 5
    assert branches_exit_code([]) == 0
