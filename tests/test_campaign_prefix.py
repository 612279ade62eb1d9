"""Campaigns that share a common prefix (orchestrator/campaign/prefix.py; issue 11).

References (two methods that must agree): ``run --branch-at T --branch ...``
(orchestrator/master/branch.py: the prefix flown and branched in one process
from in-memory FMU states) against a run from the *serialized* prefix in other
(reused) instances -- bit for bit; and the straight nominal run, which a
zero-sigma prefix campaign must reproduce. Stale, foreign and corrupt saved
states are refused, naming what differs; a resumed campaign does not fly its
prefix again.
"""
from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest

from orchestrator import master
from orchestrator.campaign.pool import WorkerPool
from orchestrator.campaign.prefix import PrefixError, fly_and_save, run_from_prefix
from orchestrator.master.branch import run_branches
from orchestrator.ssp import SSP_DIR
from tests.conftest_master import csv_rows_without_wall_times

STEPS = 40  # per stage
T_S = 200.0
ORDER = {"guidance": {"order": "first_pulse"}}




def _fmu_dir(request, version):
    return Path(request.getfixturevalue("built_fmus" if version == "2.0" else "built_fmus3")["Vehicle"]).parent


def _outcome(r):
    return (r.status, r.final_time_s, r.final_weight_lb, r.terminal_error)


@pytest.mark.parametrize("version", ["2.0", "3.0"])
@pytest.mark.parametrize("change", [{"guidance": {"h_f_ft": 490000.0}}, {"vehicle": {"isp_scale": 0.99}}],
                         ids=["retarget", "isp_scale"])
def test_a_run_from_the_saved_prefix_equals_the_branch_of_run_branch_at(request, tmp_path, version, change):
    pool = WorkerPool()
    try:
        entry = pool.get(SSP_DIR / "closed_loop.ssd", [_fmu_dir(request, version)])
        sc = entry.scenario
        settings = replace(sc.settings, steps_stage1=STEPS, steps_stage2=STEPS)
        manifest = fly_and_save(sc.structure, sc.model_descriptions, settings, ORDER, T_S, tmp_path / "prefix")
        assert manifest["at_s"] >= T_S and (tmp_path / "prefix" / "prefix.json").is_file()
        runs = []
        for i in range(2):  # the second on reset instances
            runs.append(run_from_prefix(tmp_path / "prefix", sc.structure, sc.model_descriptions, tmp_path / f"r{i}",
                                        settings=settings, init_overrides=ORDER, changes=change,
                                        components=entry.instances()))
        # a campaign's scratch run: no CSV, the same outcome, rows and peak dynamic pressure
        scratch = run_from_prefix(tmp_path / "prefix", sc.structure, sc.model_descriptions, tmp_path / "r2",
                                  settings=settings, init_overrides=ORDER, changes=change,
                                  components=entry.instances(), write_csv=False)
        assert entry.uses == 3
    finally:
        pool.clear()
    branches = run_branches(sc.structure, sc.model_descriptions, tmp_path / "br", branch_at_s=T_S,
                            branches=[change], settings=settings, overrides=ORDER)
    ref = branches[0]
    assert ref.status in ("ok", "missed_target")
    for r in runs:
        assert _outcome(r) == _outcome(ref)
        assert r.scenario["prefix"]["at_s"] == ref.scenario["branch"]["at_s"] == manifest["at_s"]
        assert r.scenario["prefix"]["changes"] == change
    for i in range(2):
        assert csv_rows_without_wall_times(tmp_path / f"r{i}" / "trajectory.csv") == csv_rows_without_wall_times(tmp_path / "br" / "branch_0" / "trajectory.csv")
    assert csv_rows_without_wall_times(tmp_path / "prefix" / "trajectory.csv") == csv_rows_without_wall_times(tmp_path / "br" / "prefix" / "trajectory.csv")
    assert _outcome(scratch) == _outcome(ref) and "csv" not in scratch.files
    assert sorted(p.name for p in (tmp_path / "r2").iterdir()) == ["summary.json"]
    assert (scratch.rows, scratch.max_q_lbf_ft2, scratch.max_q_time_s) == (runs[0].rows, runs[0].max_q_lbf_ft2,
                                                                          runs[0].max_q_time_s)
    summary = json.loads((tmp_path / "r1" / "summary.json").read_text())
    assert summary["scenario"]["prefix"]["folder"] == str(tmp_path / "prefix")


@pytest.fixture(scope="module")
def saved(built_fmus, tmp_path_factory):
    """A prefix flown once by the FMI 2.0 FMUs."""
    tmp = tmp_path_factory.mktemp("prefix")
    fmu_dir = Path(built_fmus["Vehicle"]).parent
    sc = master.load_scenario(SSP_DIR / "closed_loop.ssd", tmp / "work", [fmu_dir])
    settings = replace(sc.settings, steps_stage1=STEPS, steps_stage2=STEPS)
    fly_and_save(sc.structure, sc.model_descriptions, settings, ORDER, T_S, tmp / "prefix")
    return sc, settings, tmp / "prefix"


def _copy(folder: Path, to: Path) -> Path:
    import shutil

    shutil.copytree(folder, to)
    return to


def test_a_prefix_of_another_fmu_build_is_refused_naming_it(saved, built_fmus3, tmp_path):
    sc, settings, folder = saved
    sc3 = master.load_scenario(SSP_DIR / "closed_loop.ssd", tmp_path / "w3", [Path(built_fmus3["Vehicle"]).parent])
    with pytest.raises(PrefixError, match=r"flown by another scenario or FMU build \(fmus\.guidance: saved '[0-9a-f]+'"):
        run_from_prefix(folder, sc3.structure, sc3.model_descriptions, tmp_path / "r", settings=settings,
                        init_overrides=ORDER, changes={})
    other_steps = replace(settings, steps_stage1=STEPS + 1)
    with pytest.raises(PrefixError, match=r"master_settings\.steps_stage1: saved 40, now 41"):
        run_from_prefix(folder, sc.structure, sc.model_descriptions, tmp_path / "r", settings=other_steps,
                        init_overrides=ORDER, changes={})
    with pytest.raises(PrefixError, match=r"parameters\.guidance\.order: saved 'first_pulse', now 'zeroth'"):
        run_from_prefix(folder, sc.structure, sc.model_descriptions, tmp_path / "r", settings=settings,
                        init_overrides={"guidance": {"order": "zeroth"}}, changes={})
    assert not (tmp_path / "r").exists()  # refused before anything was written


def test_a_foreign_or_corrupt_saved_state_is_refused(saved, tmp_path):
    import hashlib

    sc, settings, folder = saved
    corrupt = _copy(folder, tmp_path / "corrupt")
    data = bytearray((corrupt / "vehicle.fmustate").read_bytes())
    data[-5] ^= 0xFF
    (corrupt / "vehicle.fmustate").write_bytes(bytes(data))
    with pytest.raises(PrefixError, match=r"vehicle\.fmustate does not match its SHA-256 in prefix\.json"):
        run_from_prefix(corrupt, sc.structure, sc.model_descriptions, tmp_path / "r1", settings=settings,
                        init_overrides=ORDER, changes={})
    # A valid state of another FMU (the vehicle's) in the guidance's place, its hash made to match:
    # the Guidance FMU itself refuses it (its own check of the state's model), and the run says which.
    foreign = _copy(folder, tmp_path / "foreign")
    blob = (foreign / "vehicle.fmustate").read_bytes()
    (foreign / "guidance.fmustate").write_bytes(blob)
    m = json.loads((foreign / "prefix.json").read_text())
    m["files"]["guidance.fmustate"] = hashlib.sha256(blob).hexdigest()
    (foreign / "prefix.json").write_text(json.dumps(m))
    with pytest.raises(PrefixError, match=r"component 'guidance' refused its saved state guidance\.fmustate: "
                                          r"setFMUstate refused: .*belongs to model"):
        run_from_prefix(foreign, sc.structure, sc.model_descriptions, tmp_path / "r2", settings=settings,
                        init_overrides=ORDER, changes={})


def test_a_change_of_a_fixed_parameter_at_T_is_refused(saved, tmp_path):
    sc, settings, folder = saved
    with pytest.raises(PrefixError, match=r"vehicle\.isp_s is a fixed parameter"):
        run_from_prefix(folder, sc.structure, sc.model_descriptions, tmp_path / "r", settings=settings,
                        init_overrides=ORDER, changes={"vehicle": {"isp_s": 425.0}})


def _dispersions(tmp_path: Path, params: dict) -> Path:
    p = tmp_path / "disp.json"
    p.write_text(json.dumps({"description": "test", "parameters": params}))
    return p


def _cli(argv):
    import argparse

    from orchestrator.campaign import add_arguments, main

    parser = argparse.ArgumentParser()
    add_arguments(parser)
    return main(parser.parse_args([str(a) for a in argv]))


def test_a_dispersion_that_is_not_tunable_is_refused_before_any_run(built_fmus, tmp_path, capsys):
    disp = _dispersions(tmp_path, {"isp_s": {"distribution": "truncnormal", "mean": 430.0, "sigma": 1.0,
                                             "low": 427.0, "high": 433.0, "unit": "s", "apply_to": ["vehicle"]}})
    out = tmp_path / "out"
    code = _cli([SSP_DIR / "closed_loop.ssd", "--runs", 2, "--controllers", "first_pulse", "--dispersions", disp,
                 "--common-prefix-to", T_S, "--fmu-dir", Path(built_fmus["Vehicle"]).parent, "--out", out])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1
    assert "dispersion 'isp_s' sets vehicle.isp_s, a fixed parameter" in err and "guidance.h_f_ft" in err
    assert not (out / "campaign.sqlite").exists() and not (out / "prefix").exists()


def test_prefix_campaign_zero_sigma_reproduces_the_nominal_run_and_resume_does_not_refly(built_fmus, tmp_path):
    """A zero-sigma retarget at T (the nominal target) must give the straight nominal run's final time and
    weight; the campaign, stopped after one run and resumed, finds its prefix and does not fly it again."""
    from distributed import Client, LocalCluster

    from orchestrator.campaign import CampaignConfig, master_run, run_campaign
    from orchestrator.campaign.dispersions import load_dispersions
    from orchestrator.campaign.store import RunStore

    fmu_dir = Path(built_fmus["Vehicle"]).parent
    disp = _dispersions(tmp_path, {"h_f_ft": {"distribution": "truncnormal", "mean": 486080.0, "sigma": 0.0,
                                              "low": 486000.0, "high": 486200.0, "unit": "ft",
                                              "apply_to": ["guidance"]}})
    cfg = CampaignConfig(scenario=str(SSP_DIR / "closed_loop.ssd"), runs=3, seed=2, controllers=("first_pulse",),
                         dispersions=load_dispersions(disp), out_dir=tmp_path / "out", steps_per_stage=STEPS,
                         extra={"fmu_dirs": [str(fmu_dir)]}, common_prefix_to_s=T_S)
    cluster = LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=":0",
                           silence_logs=50)
    client = Client(cluster)
    try:
        first = run_campaign(cfg, master_run, client=client, progress=None, plots=False, stop_after=1)
        manifest = (tmp_path / "out" / "prefix" / "first_pulse" / "prefix.json")
        stamp = manifest.stat().st_mtime_ns, manifest.read_text()
        second = run_campaign(cfg, master_run, client=client, progress=None, plots=False)
    finally:
        client.close()
        cluster.close()
    assert first.prefix_flown == {"first_pulse": True} and second.prefix_flown == {"first_pulse": False}
    assert (manifest.stat().st_mtime_ns, manifest.read_text()) == stamp  # not flown (nor rewritten) again
    assert second.status == "complete" and second.summary["common_prefix"]["first_pulse"]["at_s"] >= T_S
    assert second.summary["common_prefix"]["first_pulse"]["flown_by_this_invocation"] is False
    sc = master.load_scenario(SSP_DIR / "closed_loop.ssd", tmp_path / "w", [fmu_dir])
    nominal = master.run_gauss_seidel(sc.structure, sc.model_descriptions, tmp_path / "nominal", overrides=ORDER,
                                      settings=replace(sc.settings, steps_stage1=STEPS, steps_stage2=STEPS),
                                      plot=False)
    with RunStore(tmp_path / "out" / "campaign.sqlite") as s:
        rows = list(s.rows())
    assert len(rows) == 3
    for r in rows:
        assert r.status == "ok", r.error
        assert (r.outputs["final_time_s"], r.outputs["final_weight_lb"]) == \
            (nominal.final_time_s, nominal.final_weight_lb)
        assert r.outputs["terminal_error"] == nominal.terminal_error
        assert r.outputs["scenario"]["prefix"]["at_s"] >= T_S
        assert r.outputs["rows"] < nominal.rows  # the runs recorded the rows from T on only


def test_the_example_dispersions_at_T_pass_the_check_and_the_default_ones_do_not(saved):
    from orchestrator.campaign.dispersions import load_dispersions
    from orchestrator.campaign.prefix import check_dispersions

    sc, _, _ = saved
    for name in ("retarget_at_T.json", "engine_at_T.json"):
        check_dispersions(load_dispersions(SSP_DIR / "dispersions" / name), sc.structure, sc.model_descriptions, T_S)
    with pytest.raises(PrefixError, match=r"dispersion 'h0_ft' sets vehicle\.h0_ft, a fixed parameter"):
        check_dispersions(load_dispersions(SSP_DIR / "dispersions" / "default.json"), sc.structure,
                          sc.model_descriptions, T_S)


def test_a_prefix_time_after_the_cutoff_is_refused(saved, tmp_path):
    sc, settings, _ = saved
    with pytest.raises(PrefixError, match=r"the nominal prefix flight failed: the flight reached the cut-off"):
        fly_and_save(sc.structure, sc.model_descriptions, settings, ORDER, 500.0, tmp_path / "late")
    assert not (tmp_path / "late").exists() and not (tmp_path / "late.part").exists()


def test_a_master_state_that_names_foreign_code_is_refused_before_it_runs(tmp_path):
    """The saved master state is a pickle: one that names anything but the orchestrator's classes,
    numpy and plain builtins (here os.system) is refused naming the file, and nothing runs."""
    import os
    import pickle

    from orchestrator.campaign.prefix import PrefixError, load_master_state

    marker = tmp_path / "ran"

    class Evil:
        def __reduce__(self):
            return (os.system, (f"touch {marker}",))

    with pytest.raises(PrefixError, match=r"master_state\.pkl.*os.*system|master_state\.pkl.*posix.*system"):
        load_master_state(pickle.dumps(Evil()), tmp_path / "master_state.pkl")
    assert not marker.exists()
    with pytest.raises(PrefixError, match="cannot be read"):
        load_master_state(b"\x80\x05garbage", tmp_path / "master_state.pkl")
    assert load_master_state(pickle.dumps({"t": 1.5, "x": [1, 2]}), tmp_path / "m.pkl") == {"t": 1.5, "x": [1, 2]}
