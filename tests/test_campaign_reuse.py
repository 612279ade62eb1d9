"""Reused FMU instances in campaign workers (orchestrator/campaign/pool.py, FmuComponent.reset; issue 12).

References: a just-instantiated instance (a reset instance must hold exactly its
values, every variable), a flight on fresh instances (a flight on reset
instances must equal it to the last bit, rows and terminal values), for the
three FMUs (Vehicle, Guidance, OpenLoop) in FMI 2.0 and FMI 3.0; and a
campaign without reuse (the same summaries, bit for bit).
"""
from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import pytest

from orchestrator import master
from orchestrator.campaign.pool import WorkerPool
from orchestrator.ssp import SSP_DIR
from tests.conftest_master import csv_rows_without_wall_times

STEPS = 40  # per stage: short flights; reset does not depend on the schedule


def _fmus(request, version):
    return request.getfixturevalue("built_fmus" if version == "2.0" else "built_fmus3")


def _openloop_cache(request) -> str:
    """The session's open-loop cache folder (tests/test_shooting.py, test_direct.py, conftest ``unconstrained``:
    the OpenLoop FMU finds the default case's optimum there instead of solving it again; a case it solves
    is stored for the next test)."""
    return str(request.getfixturevalue("tmp_path_factory").getbasetemp() / "openloop_cache")


def _all_values(comp):
    """Every variable of the instance by name (the whole FMI-visible state), but the guidance's
    ``update_time_s`` (the wall time of its latest solve: it differs between any two solves)."""
    return {v.name: comp.get(v.name) for v in comp.md.modelVariables
            if v.type in ("Real", "Float64", "Integer", "Int32", "Boolean", "String")
            and v.name != "update_time_s"}


def _same(a, b):
    return all((isinstance(x, float) and math.isnan(x) and isinstance(y, float) and math.isnan(y)) or x == y
               for x, y in zip(a.values(), b.values())) and list(a) == list(b)


@pytest.mark.parametrize("version", ["2.0", "3.0"])
@pytest.mark.parametrize("model, params", [
    ("Vehicle", {"h0_ft": 9500.0, "isp_s": 425.0}),
    ("Guidance", {"order": "zeroth", "h_f_ft": 480000.0}),
    ("OpenLoop", {"h0_ft": 9500.0}),
])
def test_a_reset_instance_holds_exactly_the_values_of_a_just_instantiated_one(request, tmp_path, version, model,
                                                                             params):
    from fmpy import read_model_description

    from orchestrator.master.instance import FmuComponent

    if model == "OpenLoop":  # the session's open-loop cache: the FMI 3.0 case loads the FMI 2.0 case's solve
        params = dict(params, cache_dir=_openloop_cache(request))
    fmu = _fmus(request, version)[model]
    md = read_model_description(str(fmu))
    sink: dict = {}
    fresh = FmuComponent("fresh", fmu, md, tmp_path / "a", sink)
    used = FmuComponent("used", fmu, md, tmp_path / "b", sink)
    try:
        before = _all_values(fresh)
        used.setup_experiment(35.0)
        for name, value in params.items():
            if name in used.variables:
                used.set(name, value)
        used.enter_initialization()
        used.exit_initialization()
        t = 35.0
        for _ in range(3):
            used.do_step(t, 0.5)
            t += 0.5
        assert not _same(_all_values(used), before)  # the run changed the instance
        used.reset()
        after = _all_values(used)
        assert _same(after, before), {k: (before[k], after[k]) for k in before if before[k] != after[k]}
        assert used.values == {} and used.steps == 0 and used.messages == []
    finally:
        fresh.free()
        used.free()




@pytest.mark.parametrize("version", ["2.0", "3.0"])
@pytest.mark.parametrize("ssd, first_overrides, overrides", [
    ("closed_loop.ssd", {"guidance": {"order": "zeroth"}, "vehicle": {"h0_ft": 9500.0}},
     {"guidance": {"order": "first_pulse"}}),
    ("open_loop.ssd", {"vehicle": {"h0_ft": 9450.0}}, {}),
])
def test_a_flight_on_reset_instances_equals_one_on_fresh_instances(request, tmp_path, version, ssd,
                                                                   first_overrides, overrides):
    fmu_dir = Path(_fmus(request, version)["Vehicle"]).parent
    if ssd == "open_loop.ssd":  # the optimum through the session's cache (solved once, not in each flight)
        cache = {"openloop": {"cache_dir": _openloop_cache(request)}}
        first_overrides = {**first_overrides, **cache}
        overrides = {**overrides, **cache}
    pool = WorkerPool()
    try:
        entry = pool.get(SSP_DIR / ssd, [fmu_dir])
        sc = entry.scenario
        settings = replace(sc.settings, steps_stage1=STEPS, steps_stage2=STEPS)
        kw = dict(settings=settings, plot=False)
        first = master.run_gauss_seidel(sc.structure, sc.model_descriptions, tmp_path / "first",
                                        overrides=first_overrides, components=entry.instances(), **kw)
        again = master.run_gauss_seidel(sc.structure, sc.model_descriptions, tmp_path / "reset",
                                        overrides=overrides, components=entry.instances(), **kw)
        assert entry.uses == 2 and pool.loads == 1
    finally:
        pool.clear()
    fresh = master.run_gauss_seidel(sc.structure, sc.model_descriptions, tmp_path / "fresh", overrides=overrides,
                                    **kw)
    assert first.status in ("ok", "missed_target") and fresh.status in ("ok", "missed_target")
    assert first.final_weight_lb != fresh.final_weight_lb  # the first flight differed: reset had work to do
    assert (again.status, again.final_time_s, again.final_weight_lb, again.terminal_error) == \
        (fresh.status, fresh.final_time_s, fresh.final_weight_lb, fresh.terminal_error)
    assert again.scenario["parameters_applied"] == fresh.scenario["parameters_applied"]
    assert csv_rows_without_wall_times(tmp_path / "reset" / "trajectory.csv") == csv_rows_without_wall_times(tmp_path / "fresh" / "trajectory.csv")


def test_the_pool_reloads_a_changed_scenario_and_drops_an_entry(built_fmus, tmp_path):
    import shutil

    fmu_dir = Path(built_fmus["Vehicle"]).parent
    ssd = tmp_path / "closed_loop.ssd"
    shutil.copy(SSP_DIR / "closed_loop.ssd", ssd)
    for extra in ("targets.ssv", "initial_state.ssv", "vehicle_data.ssv", "vehicle_case.ssv"):
        if (SSP_DIR / extra).exists():
            shutil.copy(SSP_DIR / extra, tmp_path / extra)
    pool = WorkerPool()
    try:
        a = pool.get(ssd, [fmu_dir])
        assert pool.get(ssd, [fmu_dir]) is a and pool.loads == 1
        ssd.write_text(ssd.read_text() + "\n")  # same path, other content: another key
        b = pool.get(ssd, [fmu_dir])
        assert b is not a and pool.loads == 2
        pool.drop(b)
        assert b.key not in pool.entries and not b.workdir.exists()
        assert pool.get(ssd, [fmu_dir]) is not b and pool.loads == 3
    finally:
        pool.clear()


def _campaign(tmp_path, name, fmu_dir, reuse, client):
    from orchestrator.campaign import CampaignConfig, master_run, run_campaign
    from orchestrator.campaign.dispersions import load_dispersions

    cfg = CampaignConfig(scenario=str(SSP_DIR / "closed_loop.ssd"), runs=3, seed=4,
                         controllers=("first_pulse",),
                         dispersions=load_dispersions(SSP_DIR / "dispersions" / "default.json"),
                         out_dir=tmp_path / name, steps_per_stage=STEPS, extra={"fmu_dirs": [str(fmu_dir)]},
                         reuse=reuse)
    return run_campaign(cfg, master_run, client=client, progress=None, plots=False)


def test_a_campaign_with_reuse_gives_the_summaries_of_one_without(built_fmus, tmp_path):
    from distributed import Client, LocalCluster

    from orchestrator.campaign.store import RunStore

    fmu_dir = Path(built_fmus["Vehicle"]).parent
    cluster = LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=":0",
                           silence_logs=50)
    client = Client(cluster)
    try:
        with_reuse = _campaign(tmp_path, "reuse", fmu_dir, True, client)
        without = _campaign(tmp_path, "fresh", fmu_dir, False, client)
    finally:
        client.close()
        cluster.close()
    assert with_reuse.status == without.status == "complete" and with_reuse.failed == 0
    rows = {}
    for name in ("reuse", "fresh"):
        with RunStore(tmp_path / name / "campaign.sqlite") as s:
            rows[name] = {(r.run_id, r.controller): r.outputs for r in s.rows()}
    assert sorted(rows["reuse"]) == sorted(rows["fresh"])
    keys = ("status", "final_time_s", "final_weight_lb", "terminal_error", "verdict", "steps")
    for k, out in rows["reuse"].items():
        assert {x: out[x] for x in keys} == {x: rows["fresh"][k][x] for x in keys}, k
        assert out["scenario"]["parameters_applied"] == rows["fresh"][k]["scenario"]["parameters_applied"]
    timing = [out["campaign_timing"] for out in rows["reuse"].values()]
    assert sum(t["reused"] for t in timing) == len(timing) - 1  # one load in the one worker
    assert not any(out["campaign_timing"]["reused"] for out in rows["fresh"].values())
    per = {k: v for k, v in with_reuse.summary["per_controller"].items()}
    per_fresh = without.summary["per_controller"]
    for c in per:
        for x in ("final_weight_lb", "final_time_s", "terminal_error", "verdicts", "within_tolerances"):
            assert per[c][x] == per_fresh[c][x], (c, x)
    assert json.dumps(with_reuse.summary["workers_memory"]) and with_reuse.summary["workers_memory"]


def test_the_runner_drops_a_workers_entry_after_a_failed_run_and_reloads(built_fmus, tmp_path):
    """master_run with reuse: a run that fails (a plant that refuses its initialization) drops the
    scenario's entry; the next run loads it again and equals a run without reuse."""
    from orchestrator.campaign import CampaignConfig
    from orchestrator.campaign.dispersions import load_dispersions
    from orchestrator.campaign.runners import WORKER_POOL, clear_worker_pool, master_run

    fmu_dir = Path(built_fmus["Vehicle"]).parent
    cfg = CampaignConfig(scenario=str(SSP_DIR / "closed_loop.ssd"), runs=2, seed=4, controllers=("zeroth",),
                         dispersions=load_dispersions(SSP_DIR / "dispersions" / "default.json"),
                         out_dir=tmp_path, steps_per_stage=STEPS, extra={"fmu_dirs": [str(fmu_dir)]})
    clear_worker_pool()
    loads0 = WORKER_POOL.loads
    try:
        ok = master_run(cfg.spec(0, "zeroth"))
        assert ok["status"] in ("ok", "missed_target") and len(WORKER_POOL.entries) == 1 and WORKER_POOL.loads == loads0 + 1
        bad = cfg.spec(1, "zeroth")
        bad["overrides"] = {**bad["overrides"], "weight0_lb": -1.0}  # the vehicle refuses to initialize
        failed = master_run(bad)
        assert failed["status"] == "failed" and not WORKER_POOL.entries  # dropped
        again = master_run(cfg.spec(1, "zeroth"))
        assert again["campaign_timing"]["reused"] is False and WORKER_POOL.loads == loads0 + 2
        fresh = master_run({**cfg.spec(1, "zeroth"), "reuse": False})
        assert (again["final_time_s"], again["final_weight_lb"]) == (fresh["final_time_s"], fresh["final_weight_lb"])
    finally:
        clear_worker_pool()


def test_a_scratch_run_writes_no_csv_and_reports_what_a_kept_run_does(built_fmus, tmp_path):
    """master_run without out_dir (a campaign without --keep-runs) records no CSV (recorder.RowCounter):
    its outputs equal those of the same draw run with out_dir, whose folder keeps the CSV; the peak
    dynamic pressure of both is the kept CSV's column maximum."""
    import numpy as np

    from orchestrator.campaign import CampaignConfig
    from orchestrator.campaign.dispersions import load_dispersions
    from orchestrator.campaign.runners import clear_worker_pool, master_run
    from orchestrator.master.recorder import read_csv

    fmu_dir = Path(built_fmus["Vehicle"]).parent
    cfg = CampaignConfig(scenario=str(SSP_DIR / "closed_loop.ssd"), runs=1, seed=4, controllers=("zeroth",),
                         dispersions=load_dispersions(SSP_DIR / "dispersions" / "default.json"),
                         out_dir=tmp_path, steps_per_stage=STEPS, extra={"fmu_dirs": [str(fmu_dir)]})
    clear_worker_pool()
    try:
        scratch = master_run({**cfg.spec(0, "zeroth"), "out_dir": None})
        kept = master_run({**cfg.spec(0, "zeroth"), "out_dir": str(tmp_path / "kept")})
    finally:
        clear_worker_pool()
    assert scratch["status"] in ("ok", "missed_target")
    assert "csv" not in scratch["files"] and Path(kept["files"]["csv"]).is_file()
    for key in ("status", "final_time_s", "final_weight_lb", "terminal_error", "verdict", "steps", "rows",
                "max_q_lbf_ft2", "max_q_time_s"):
        assert scratch[key] == kept[key], key
    header, data = read_csv(Path(kept["files"]["csv"]))
    assert kept["max_q_lbf_ft2"] == float(np.max(data[:, header.index("vehicle.q_lbf_ft2 [lbf/ft2]")]))
    assert kept["rows"] == data.shape[0]
