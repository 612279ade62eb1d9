"""Dispersion campaigns on dask (orchestrator/campaign).

The machinery is checked with the synthetic runner, which counts its own executions in
files (an account independent of the store); the real co-simulation is checked at the
end with a small zeroth-order campaign on the FMUs.

References: the runners' own execution logs (what ran, where), the dispersion set's
draw (the inputs each row must hold), the store's rows (the summary's counts).
"""
from __future__ import annotations

import json
import os
import signal
import threading
import time
from pathlib import Path

import pytest

from orchestrator.campaign import (CampaignConfig, add_arguments, execute_run, main, master_run, run_campaign,
                                   synthetic_run)
from orchestrator.campaign.dispersions import load_dispersions
from orchestrator.campaign.store import RunStore

REPO = Path(__file__).resolve().parent.parent
DEFAULT = REPO / "ssp" / "dispersions" / "default.json"


@pytest.fixture(scope="module")
def client():
    """The campaign's own embedded cluster (make_client: its dask settings), 2 workers."""
    from orchestrator.campaign.executor import make_client

    c, cluster = make_client(None, 2)
    yield c
    c.close()
    cluster.close()


def _worker_settings():
    import os

    import dask

    return ({k: dask.config.get(k) for k in ("distributed.worker.profile.enabled", "distributed.admin.tick.interval",
                                             "distributed.scheduler.work-stealing")},
            {k: os.environ.get(k) for k in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")})


def test_the_embedded_cluster_runs_without_dask_diagnostics_and_one_thread_per_worker(client):
    """make_client's settings reach the worker processes (no statistical profiler, a 2 s tick, no
    stealing, one BLAS/OpenMP thread) and stay out of this process's dask config."""
    import dask

    for settings, env in client.run(_worker_settings).values():
        assert settings == {"distributed.worker.profile.enabled": False, "distributed.admin.tick.interval": "2s",
                            "distributed.scheduler.work-stealing": False}
        assert env == {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    assert dask.config.get("distributed.worker.profile.enabled") is True


def _config(tmp_path: Path, runs: int, controllers=("zeroth",), **extra) -> CampaignConfig:
    return CampaignConfig(scenario="synthetic.ssd", runs=runs, seed=11, controllers=tuple(controllers),
                          dispersions=load_dispersions(DEFAULT), out_dir=tmp_path / "out",
                          extra={"log_dir": str(tmp_path / "log"), **extra})


def _executions(log_dir: Path) -> list[tuple[str, int]]:
    out = []
    for f in sorted(log_dir.iterdir()) if log_dir.is_dir() else []:
        controller, run_id = f.name.split("-")[:2]
        out.append((controller, int(run_id)))
    return out


def _wait_until_quiet(folder, quiet_s: float = 1.0, timeout_s: float = 30.0) -> None:
    """Return once no file has appeared in ``folder`` for ``quiet_s`` (a task lasts 0.05 s here)."""
    deadline = time.time() + timeout_s
    count, since = -1, time.time()
    while time.time() < deadline:
        n = len(os.listdir(folder))
        if n != count:
            count, since = n, time.time()
        elif time.time() - since >= quiet_s:
            return
        time.sleep(0.05)


def test_interrupted_campaign_rerun_executes_only_missing_runs(tmp_path, client):
    cfg = _config(tmp_path, runs=8, sleep_s=0.05)
    first = run_campaign(cfg, synthetic_run, client=client, stop_after=3, progress=None, plots=False)
    assert first.status == "interrupted" and first.stored == 3
    store = RunStore(cfg.out_dir / "campaign.sqlite")
    missing = set(store.missing(range(8), ["zeroth"]))
    store.close()
    assert len(missing) == 5
    # A task that was running when the first campaign stopped still finishes on its worker (dask does not
    # preempt it; its result is not stored): wait for it, so that its log entry is not taken for a rerun.
    _wait_until_quiet(tmp_path / "log")
    before = set(os.listdir(tmp_path / "log"))
    second = run_campaign(cfg, synthetic_run, client=client, progress=None, plots=False)
    rerun = [f for f in os.listdir(tmp_path / "log") if f not in before]
    executed = {(int(f.split("-")[1]), f.split("-")[0]) for f in rerun}
    assert len(rerun) == 5 and executed == missing  # only the missing ones, each once
    assert second.status == "complete" and second.submitted == 5 and second.stored == 5
    store = RunStore(cfg.out_dir / "campaign.sqlite")
    assert sorted(r.run_id for r in store.rows()) == list(range(8))  # none lost, none repeated
    third = run_campaign(cfg, synthetic_run, client=client, progress=None, plots=False)
    assert third.submitted == 0 and third.status == "complete"


def test_killed_worker_mid_campaign_loses_no_result(tmp_path, client):
    """SIGKILL one worker process while it runs a task: dask re-runs it, the store dedups."""
    cfg = _config(tmp_path, runs=8, sleep_s=0.8)
    pids = client.run(os.getpid)
    victim = sorted(pids.values())[0]
    killed = threading.Event()

    def killer():
        # Wait until the victim is running a task (its execution log names its pid).
        deadline = time.time() + 60
        while time.time() < deadline:
            if any(f.split("-")[2] == str(victim) for f in os.listdir(tmp_path / "log")
                   ) if (tmp_path / "log").is_dir() else False:
                time.sleep(0.3)  # mid-task (a task lasts 0.8 s)
                os.kill(victim, signal.SIGKILL)
                killed.set()
                return
            time.sleep(0.05)

    t = threading.Thread(target=killer, daemon=True)
    t.start()
    result = run_campaign(cfg, synthetic_run, client=client, progress=None, plots=False)
    t.join(5)
    assert killed.is_set()
    execs = _executions(tmp_path / "log")
    assert len(execs) > 8  # the killed task really ran twice
    store = RunStore(cfg.out_dir / "campaign.sqlite")
    rows = list(store.rows())
    assert sorted(r.run_id for r in rows) == list(range(8)) and all(r.status == "ok" for r in rows)
    assert result.status == "complete" and result.stored == 8
    client.wait_for_workers(2, timeout=60)  # the nanny restarted it, for the next tests


def test_failing_run_is_stored_failed_with_its_error_and_campaign_goes_on(tmp_path, client):
    cfg = _config(tmp_path, runs=4, fail_ids=[2])
    result = run_campaign(cfg, synthetic_run, client=client, progress=None, plots=False)
    store = RunStore(cfg.out_dir / "campaign.sqlite")
    rows = {r.run_id: r for r in store.rows()}
    assert rows[2].status == "failed" and "synthetic failure of run 2" in rows[2].error
    assert all(rows[i].status == "ok" for i in (0, 1, 3))
    assert result.failed == 1 and result.summary["per_controller"]["zeroth"]["failed"] == 1


def test_every_controller_gets_the_same_draws_and_rows_hold_them(tmp_path, client):
    cfg = _config(tmp_path, runs=3, controllers=("zeroth", "first_pulse", "openloop"))
    result = run_campaign(cfg, synthetic_run, client=client, progress=None)
    store = RunStore(cfg.out_dir / "campaign.sqlite")
    for c in cfg.controllers:
        rows = list(store.rows(c))
        assert [r.inputs for r in rows] == [cfg.dispersions.draw(cfg.seed, i) for i in range(3)]
    summary = json.loads((cfg.out_dir / "summary.json").read_text())
    assert {c: s["runs"] for c, s in summary["per_controller"].items()} == {c: 3 for c in cfg.controllers}
    assert summary["store"]["rows"] == 9
    for p in result.plot_paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_execute_run_reports_non_dict_and_failed_summaries():
    spec = {"run_id": 0, "controller": "zeroth"}
    r = execute_run(lambda s: 42, spec)
    assert r["status"] == "failed" and "expected a dict" in r["error"]
    r = execute_run(lambda s: {"status": "failed", "reason": "FMU Vehicle: NaN in h"}, spec)
    assert r["status"] == "failed" and r["error"] == "FMU Vehicle: NaN in h"
    r = execute_run(lambda s: {"status": "ok", "final_weight_lb": 1.0}, spec)
    assert r["status"] == "ok" and r["error"] == ""


def _args(argv):
    import argparse
    p = argparse.ArgumentParser()
    add_arguments(p)
    return p.parse_args(argv)


@pytest.mark.parametrize("argv", [["s.ssd", "--runs", "0"], ["s.ssd", "--runs", "2", "--seed", "-1"],
                                  ["s.ssd", "--runs", "2", "--controllers", "a,a"],
                                  ["s.ssd", "--runs", "2", "--dispersions", "/nonexistent.json"]])
def test_cli_bad_arguments_exit_2_with_a_message(argv, capsys, tmp_path):
    assert main(_args(argv + ["--out", str(tmp_path)])) == 2
    assert "campaign: error:" in capsys.readouterr().err


def test_cli_synthetic_campaign_on_embedded_local_cluster(tmp_path, capsys):
    """The cluster started while the scenario is checked (an existing scenario file, a new folder), the
    campaign's phases timed in its summary, in order."""
    (tmp_path / "s.ssd").write_text("<unused by the synthetic runner/>")
    out = tmp_path / "out"
    rc = main(_args([str(tmp_path / "s.ssd"), "--runs", "3", "--workers", "1", "--runner", "synthetic",
                     "--out", str(out)]))
    assert rc == 0
    assert (out / "summary.json").is_file() and (out / "final_weight.png").is_file()
    assert "campaign complete" in capsys.readouterr().out
    inv = json.loads((out / "summary.json").read_text())["this_invocation"]
    assert [p["phase"] for p in inv["phases"]] == ["startup", "checks", "preflight", "store", "prefixes", "cluster",
                                                   "runs", "summary", "plots", "close"]
    assert all(p["wall_s"] >= 0.0 and p["cpu_s"] >= 0.0 for p in inv["phases"])
    assert abs(inv["wall_time_s"] - sum(p["wall_s"] for p in inv["phases"][3:])) < 0.05  # from the store on


def _fake_pool_entry() -> tuple[str, int]:
    """In a worker: a reused-instances folder in the worker's pool, as a run on the FMUs leaves one."""
    from types import SimpleNamespace

    from orchestrator.campaign import runners
    from orchestrator.master import runtemp

    folder = runtemp.make_temp_dir("campaign_run_")
    (folder / "instances").mkdir()
    runners.WORKER_POOL.entries[("test",)] = SimpleNamespace(workdir=folder)
    return str(folder), os.getpid()


def test_a_closed_campaign_worker_removes_its_unpacked_files_and_its_process_ends():
    """QuickWorkerExit: closing the campaign's cluster removes each worker's reused-instance folders and
    ends the worker processes (at once, without the interpreter's teardown)."""
    import psutil

    from orchestrator.campaign.executor import close_client, make_client

    c, cluster = make_client(None, 1)
    try:
        folder, pid = c.submit(_fake_pool_entry, pure=False).result()
        assert Path(folder, "instances").is_dir()
    finally:
        close_client(c, cluster)
    assert not Path(folder).exists()
    assert not psutil.pid_exists(pid) or psutil.Process(pid).status() == psutil.STATUS_ZOMBIE
    assert not runners_closed_here()


def runners_closed_here() -> bool:
    """This process (no worker) never ends through end_worker_process."""
    from orchestrator.campaign import runners

    return runners.WORKER_CLOSED.is_set()


def test_cli_error_after_the_cluster_started_closes_it(tmp_path, capsys):
    """A scenario that cannot be read is refused (exit 2, one line naming it) after the cluster was
    started for it: the cluster is closed, no worker process is left."""
    import psutil

    bad = tmp_path / "bad.ssd"
    bad.write_text("this is no SSD")
    before = {p.pid for p in psutil.Process().children(recursive=True)}
    assert main(_args([str(bad), "--runs", "2", "--workers", "1", "--out", str(tmp_path / "out")])) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("campaign: error:") and "bad.ssd" in err and len(err.splitlines()) == 1
    left = [p for p in psutil.Process().children(recursive=True) if p.pid not in before]
    assert all(p.status() == psutil.STATUS_ZOMBIE for p in left if p.is_running()), left


# ----------------------------------------------------------------------
# The real master in the workers

from tests.conftest_master import command_ssd, make_scenario, test_fmus  # noqa: E402,F401


def test_master_runner_in_workers_applies_draws_and_equals_in_process_run(tmp_path, client, built_fmus,
                                                                          test_fmus):  # noqa: F811
    """4 dispersed runs of the real Vehicle FMU (Command controller) in 2 worker processes.

    References: each row's applied parameters (the master's own record) equal the draw;
    run 2 repeated in this process with the same overrides gives the same final state
    (two execution paths of one deterministic co-simulation).
    """
    from orchestrator.campaign import master_overrides, master_run
    from orchestrator import master, ssp

    fmus = {"Vehicle": built_fmus["Vehicle"], "Command": test_fmus["Command"]}
    ssd = make_scenario(tmp_path / "case", fmus, command_ssd(
        command_params={"alpha_command_deg": 6.0, "t_f_pred_command_s": 369.6},
        master_attrs='stepsStage1="10" stepsStage2="10" maxExtraSteps="100"'))
    cfg = CampaignConfig(scenario=str(ssd), runs=4, seed=5, controllers=("command",),
                         dispersions=load_dispersions(DEFAULT), out_dir=tmp_path / "out",
                         steps_per_stage=10, extra={"scenario_for": {"command": str(ssd)}})
    result = run_campaign(cfg, master_run, client=client, progress=None, plots=False)
    store = RunStore(cfg.out_dir / "campaign.sqlite")
    rows = {r.run_id: r for r in store.rows()}
    assert result.status == "complete" and sorted(rows) == [0, 1, 2, 3]
    for i, r in rows.items():
        applied = r.outputs["scenario"]["parameters_applied"]["vehicle"]
        for name, value in cfg.dispersions.draw(cfg.seed, i).items():
            assert applied[name] == pytest.approx(value, rel=1e-15), (i, name)
        assert r.worker.startswith("tcp://")
    weights = [rows[i].outputs["final_weight_lb"] for i in range(4)]
    assert len(set(weights)) == 4  # the dispersions change the flight
    # Run 2 again, in this process.
    structure, mds = ssp.read_scenario(ssd, tmp_path / "w")
    spec = cfg.spec(2, "command")
    over = ssp.check_overrides(structure, mds, master_overrides(spec, structure, mds))
    from dataclasses import replace
    again = master.run_gauss_seidel(structure, mds, tmp_path / "again", overrides=over, plot=False,
                                    settings=replace(master.settings_of(structure, mds), steps_stage1=10, steps_stage2=10))
    assert again.status == rows[2].outputs["status"]
    assert again.final_weight_lb == rows[2].outputs["final_weight_lb"]
    assert again.final_time_s == rows[2].outputs["final_time_s"]


def test_parse_controllers_labels_and_scenarios():
    from orchestrator.campaign import parse_controllers

    assert parse_controllers("zeroth, openloop,mine=ssp/x.ssd") == (("zeroth", "openloop", "mine"),
                                                                    {"mine": "ssp/x.ssd"})
    for bad in ("", "a,a", "a=", "1x", "a b"):
        with pytest.raises(ValueError):
            parse_controllers(bad)


def test_zeroth_order_closed_loop_campaign_on_the_fmus(tmp_path, client, built_fmus):
    """8 dispersed closed-loop runs (Vehicle + Guidance, zeroth order, 30 steps per stage).

    References: Table 7.1's zeroth-order row (gamma error -0.24 deg, h error +35 ft at 400
    steps: the order's own bias dominates the small dispersions; at 30 steps h is worse),
    the velocity cut-off (|dV| ~ 0), and the rocket equation's sign: a higher I_sp burns
    less propellant for the same impulse, so final weight and I_sp correlate (dW_f/dI_sp
    ~ W_burned / I_sp ~ 5,800 lb/s, larger than the other dispersions' effects).
    """
    import numpy as np

    fmu_dir = Path(built_fmus["Vehicle"]).parent
    cfg = CampaignConfig(scenario=str(REPO / "ssp" / "closed_loop.ssd"), runs=8, seed=3, controllers=("zeroth",),
                         dispersions=load_dispersions(DEFAULT), out_dir=tmp_path / "out", steps_per_stage=30,
                         extra={"fmu_dirs": [str(fmu_dir)]})
    result = run_campaign(cfg, master_run, client=client, progress=None)
    assert result.status == "complete" and result.failed == 0, result.summary["per_controller"]
    rows = list(RunStore(cfg.out_dir / "campaign.sqlite").rows("zeroth"))
    assert len(rows) == 8 and all(r.status == "ok" for r in rows)
    te = np.array([[r.outputs["terminal_error"][k] for k in ("h_ft", "V_ft_s", "gamma_deg")] for r in rows])
    assert np.all(np.abs(te[:, 1]) <= 0.1)
    assert np.all(np.abs(te[:, 2] - (-0.24)) <= 0.1), te[:, 2]
    assert np.all((te[:, 0] > 0.0) & (te[:, 0] < 300.0)), te[:, 0]
    isp = np.array([r.inputs["isp_s"] for r in rows])
    wf = np.array([r.outputs["final_weight_lb"] for r in rows])
    assert np.corrcoef(isp, wf)[0, 1] > 0.5
    s = result.summary["per_controller"]["zeroth"]
    assert s["ok"] == 8 and s["final_weight_lb"]["n"] == 8
    assert all(p.is_file() for p in result.plot_paths)


def test_cli_scheduler_option_uses_the_existing_cluster(tmp_path, client):
    """--scheduler ADDRESS: the runs execute on that cluster's workers (not a new LocalCluster)."""
    rc = main(_args(["s.ssd", "--runs", "4", "--runner", "synthetic", "--scheduler", client.scheduler.address,
                     "--out", str(tmp_path)]))
    assert rc == 0
    workers = set(client.scheduler_info()["workers"])
    rows = list(RunStore(tmp_path / "campaign.sqlite").rows())
    assert len(rows) == 4 and {r.worker for r in rows} <= workers


def test_store_lock_probe_sees_a_held_folder_and_creates_nothing(tmp_path):
    """StoreLock.in_use: the command line's check before it starts a cluster for a folder in use."""
    from orchestrator.campaign.store import LOCK_NAME, StoreLock

    assert not StoreLock.in_use(tmp_path / "none") and not (tmp_path / "none").exists()
    with StoreLock(tmp_path):
        assert StoreLock.in_use(tmp_path)
    assert not StoreLock.in_use(tmp_path) and (tmp_path / LOCK_NAME).is_file()
