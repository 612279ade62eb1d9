"""Runners: ``run_one(spec) -> summary`` executed in a worker (a synthetic one for tests, the master)."""
from __future__ import annotations

import math
import os
import threading
import time
from pathlib import Path
from typing import Any, Mapping, Optional, TextIO

from orchestrator.campaign.config import Runner
from orchestrator.campaign.pool import WorkerPool


def synthetic_run(spec: dict) -> dict:
    """A stand-in runner (no FMUs): a smooth function of the draw, for machinery checks.

    ``spec`` may carry ``sleep_s`` (run duration, s), ``fail_ids`` (run ids that raise),
    ``log_dir`` (a file per execution is created there: counts executions independently
    of the store) and ``overrides``. The summary mimics the master's.
    """
    log_dir = spec.get("log_dir")
    if log_dir:
        Path(log_dir).mkdir(parents=True, exist_ok=True)
        tag = f"{spec['controller']}-{spec['run_id']:05d}-{os.getpid()}-{time.time_ns()}"
        (Path(log_dir) / tag).write_text("started\n")
    time.sleep(float(spec.get("sleep_s", 0.0)))
    if spec["run_id"] in spec.get("fail_ids", ()):
        raise RuntimeError(f"synthetic failure of run {spec['run_id']}")
    x = sum(float(v) for v in spec.get("overrides", {}).values())
    return {"status": "ok", "final_time_s": 369.6 + 1e-3 * math.sin(x),
            "final_weight_lb": 330000.0 + 100.0 * math.cos(x),
            "terminal_error": {"h_ft": 0.1 * math.sin(x), "V_ft_s": 0.0, "gamma_deg": 1e-4 * math.cos(x)}}


RUNNERS = {"synthetic": "orchestrator.campaign.runners:synthetic_run"}


def resolve_runner(name: str) -> Runner:
    """The runner function for a ``--runner`` name (``master`` or ``synthetic``)."""
    if name == "master":
        return master_run
    if name == "synthetic":
        return synthetic_run
    raise ValueError(f"runner {name!r}: expected 'master' or 'synthetic'")


#: Controller name that selects the open-loop scenario instead of a guidance order.
OPENLOOP = "openloop"


def default_openloop_scenario(scenario: str) -> str:
    """The open-loop scenario beside ``scenario``: ``open_loop.ssp``/``.ssd`` in its folder."""
    p = Path(scenario)
    return str(p.with_name("open_loop" + p.suffix))


def scenario_of(spec: Mapping[str, Any]) -> str:
    """The scenario file of a run: its controller's ``scenario_for`` entry, the open-loop scenario for
    ``openloop``, else ``spec["scenario"]``."""
    scenario = spec["scenario"]
    label = spec.get("controller")
    if label in (spec.get("scenario_for") or {}):
        return spec["scenario_for"][label]
    if label == OPENLOOP:
        return spec.get("openloop_scenario") or default_openloop_scenario(scenario)
    return scenario


def master_overrides(spec: Mapping[str, Any], structure, model_descriptions) -> dict[str, dict[str, Any]]:
    """``component -> {variable: value}`` for one run: the draw and the controller choice.

    A dispersed parameter goes to the components of its ``apply_to`` list, or, when the
    list is empty, to every component that has a parameter of that name. Values are
    converted from the dispersion's unit to the FMU variable's declared unit. A
    controller other than ``openloop`` sets the ``order`` parameter of the scenario's
    controller component (MasterSettings ``controller``).

    Raises
    ------
    ValueError
        An ``apply_to`` component that is not in the scenario or lacks the parameter,
        or a parameter that no component has.
    """
    comps = {c.name.lower(): c.name for c in structure.components}
    variables = {c.name: {v.name: v for v in model_descriptions[c.name].modelVariables}
                 for c in structure.components}
    out: dict[str, dict[str, Any]] = {}
    units = spec.get("units", {})
    for name, value in spec.get("overrides", {}).items():
        targets = spec.get("apply_to", {}).get(name) or []
        if targets:
            names = []
            for t in targets:
                if t.lower() not in comps:
                    raise ValueError(f"dispersion {name!r}: apply_to component {t!r} is not in the scenario "
                                     f"(components: {', '.join(comps.values())})")
                names.append(comps[t.lower()])
        else:
            names = [c for c, vs in variables.items() if name in vs and vs[name].causality == "parameter"]
        if not names:
            raise ValueError(f"dispersion {name!r}: no component of {structure.display} has this parameter")
        for c in names:
            v = variables[c].get(name)
            if v is None or v.causality != "parameter":
                raise ValueError(f"dispersion {name!r}: component {c!r} has no parameter of that name")
            x = _to_variable_unit(float(value), units.get(name), v.unit, name, c, model_descriptions[c]) \
                if v.unit and units.get(name) else float(value)
            out.setdefault(c, {})[name] = x
    controller = spec.get("controller")
    if controller and controller != OPENLOOP and controller not in (spec.get("scenario_for") or {}):
        from orchestrator.master import settings_of

        ctrl = settings_of(structure, model_descriptions).controller
        if ctrl is None or "order" not in variables.get(ctrl, {}):
            raise ValueError(f"controller {controller!r}: the scenario's controller component "
                             f"{ctrl!r} has no parameter 'order'")
        out.setdefault(ctrl, {})["order"] = controller
    return out


def _to_variable_unit(value: float, unit: str, to_unit: str, name: str, component: str,
                      model_description: Any) -> float:
    """A dispersed value in ``unit`` converted to the FMU variable's ``to_unit``, by the SSP path.

    The same resolution as every SSV value (:func:`orchestrator.ssp.resolve.convert_parameter`):
    the target unit from the FMU's UnitDefinitions, the dispersion's unit from them too, else from
    the table the FMUs' UnitDefinitions are made from (``fmus.common.fmi.UNITS``).

    Raises
    ------
    ValueError
        Units of different dimensions, or a unit known to neither table (naming the dispersion).
    """
    from fmus.common.fmi import UNITS
    from orchestrator.ssp import SSPError
    from orchestrator.ssp.model import ParameterValue, Unit
    from orchestrator.ssp.resolve import convert_parameter
    from orchestrator.ssp.units import fmu_units

    table = fmu_units(model_description)
    own = table.get(unit)
    if own is None and unit in UNITS:
        exps, factor = UNITS[unit]
        own = Unit(unit, tuple(sorted((k, int(e)) for k, e in exps.items() if e)), factor, 0.0)
    pv = ParameterValue(name, "Real", value, unit, file=f"dispersion {name!r}", unit_definition=own)
    try:
        return float(convert_parameter(pv, to_unit, f"parameter {name!r} of component {component!r}", table))
    except SSPError as exc:
        raise ValueError(str(exc)) from None


#: This worker process's loaded scenarios and FMU instances (orchestrator/campaign/pool.py): state of
#: the orchestrator in a campaign worker, never of the FMUs. Used by runs whose spec has ``reuse``.
WORKER_POOL = WorkerPool()


def _process_age_now() -> tuple[float, float]:
    from orchestrator.campaign.timing import process_age_s

    return time.perf_counter(), process_age_s()


#: (perf_counter, process age) when this module was imported: a worker's start time, for its runs' timing.
_PROCESS_AGE_AT_IMPORT = _process_age_now()

#: Failure kinds after which no FMI function may be called on the run's instances (FMI 2.0).
_NO_FMI_KINDS = ("fmi2Fatal",)


#: Set by the campaign cluster's worker plugin (executor.QuickWorkerExit) when its worker is closed.
WORKER_CLOSED = threading.Event()


def end_worker_process() -> None:
    """At the exit of a closed campaign worker: remove its reused instances' unpacked files and end the
    process at once (``os._exit(0)``, no interpreter teardown; executor.QuickWorkerExit). A no-op in
    a process whose worker was not closed by its nanny."""
    import shutil
    import sys

    if not WORKER_CLOSED.is_set():
        return
    for entry in list(WORKER_POOL.entries.values()):
        shutil.rmtree(entry.workdir, ignore_errors=True)  # no FMI call: a run may still be in its thread
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError, AttributeError):
            pass
    os._exit(0)


def clear_worker_pool() -> None:
    """Free this process's reused instances (tests; a worker frees them at exit)."""
    WORKER_POOL.clear()


def _peak_rss_mib() -> float:
    """This process's peak resident set size, MiB (Linux: ru_maxrss in KiB)."""
    import resource
    import sys

    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return rss / 2**20 if sys.platform == "darwin" else rss / 1024.0


def master_run(spec: dict) -> dict:
    """Run one scenario with the draw's parameter overrides on the real master.

    The thin wrapper around :func:`orchestrator.ssp.read_scenario`,
    :func:`orchestrator.ssp.check_overrides` and
    :func:`orchestrator.master.run_gauss_seidel` that a campaign worker calls.
    Which scenario and controller: a label in ``spec["scenario_for"]`` (``label -> scenario``)
    runs that scenario as it is; ``"openloop"`` runs ``spec["openloop_scenario"]`` (default:
    :func:`default_openloop_scenario`); any other label is a guidance order, set on the
    scenario's controller component.
    ``spec["steps_per_stage"]`` (optional) sets both stages' step counts; ``spec["out_dir"]``
    (optional) keeps the run's CSV and summary (else a scratch folder, removed, and no CSV is written).
    ``spec["reuse"]`` (optional, campaigns: default on): take the loaded scenario and the FMU
    instances from this worker's :data:`WORKER_POOL` (reset, then this run's parameters and
    initialization) instead of loading and instantiating anew; the entry is dropped after a run
    that did not finish. ``spec["prefix"]`` (optional): the folder of a saved common prefix
    (:mod:`orchestrator.campaign.prefix`): the run starts from its saved state and applies its
    draw there.

    Returns
    -------
    dict
        The master's summary (``status`` ``ok``/``missed_target``/``timeout``/``failed``, ``final_time_s``,
        ``final_weight_lb``, ``terminal_error``, ...) and ``campaign_timing`` (``run_s``, the flight
        ``loop_s``, ``fixed_s`` = the rest, the run's CPU time ``cpu_s`` and its flight's ``loop_cpu_s``,
        ``started_at`` and its worker's ``process_started_at`` (UNIX time, s), ``reused`` instances,
        this worker's ``peak_rss_mib``).
        Raises only if the run cannot start (bad scenario or overrides), which
        :func:`execute_run` records as a failed run.
    """
    import shutil
    from dataclasses import replace

    from orchestrator import master, ssp
    from orchestrator.master import runtemp
    from orchestrator.master.stopping import RunLimits

    t_begin, c_begin, u_begin = time.perf_counter(), time.process_time(), time.time()
    scenario = scenario_of(spec)
    reuse = bool(spec.get("reuse"))
    work = runtemp.make_temp_dir("campaign_run_")  # swept by a later start if this worker is killed
    entry = None
    try:
        fmu_dirs = [Path(d) for d in spec["fmu_dirs"]] if spec.get("fmu_dirs") else None
        components = None
        if reuse:
            entry = WORKER_POOL.get(Path(scenario), fmu_dirs)
            sc = entry.scenario
        else:
            sc = master.load_scenario(Path(scenario), Path(work), fmu_dirs)
        structure, mds, settings = sc.structure, sc.model_descriptions, sc.settings
        if spec.get("prefix"):  # the controller's choice at initialization (as the prefix), the draw at T
            init = ssp.check_overrides(structure, mds, master_overrides({**spec, "overrides": {}}, structure, mds))
            overrides = ssp.check_overrides(structure, mds,
                                            master_overrides({**spec, "controller": None}, structure, mds))
        else:
            overrides = ssp.check_overrides(structure, mds, master_overrides(spec, structure, mds))
        n = spec.get("steps_per_stage")
        if n:
            settings = replace(settings, steps_stage1=int(n), steps_stage2=int(n))
        out = Path(spec["out_dir"]) if spec.get("out_dir") else Path(work) / "run"
        limits = RunLimits(max_step_wall_time_s=spec.get("max_step_wall_time_s"))
        if entry is not None and settings.schedule != "fixed":  # a fixed-schedule run makes its own session
            try:
                components = entry.instances()
            except BaseException:
                WORKER_POOL.drop(entry, call_fmi=False)
                raise
        reused = entry is not None and entry.uses > 1
        try:  # a scratch run (no out_dir: its folder is removed below) writes no CSV (recorder.RowCounter)
            if spec.get("prefix"):
                from orchestrator.campaign.prefix import run_from_prefix

                result = run_from_prefix(Path(spec["prefix"]), structure, mds, out, settings=settings,
                                         init_overrides=init, changes=overrides, limits=limits,
                                         components=components, write_csv=bool(spec.get("out_dir")))
            else:
                result = master.run_gauss_seidel(structure, mds, out, settings=settings, overrides=overrides,
                                                 plot=False, limits=limits, components=components,
                                                 write_csv=bool(spec.get("out_dir")))
        except BaseException as exc:  # the run could not start (or was interrupted): its instances not reused
            if entry is not None:
                WORKER_POOL.drop(entry, call_fmi=isinstance(exc, Exception))
            raise
        summary = result.summary()
        if entry is not None and result.status not in ("ok", "missed_target"):
            kind = (result.failure or {}).get("kind")
            WORKER_POOL.drop(entry, call_fmi=not (result.abandoned or kind in _NO_FMI_KINDS))
    finally:
        shutil.rmtree(work, ignore_errors=True)
    summary.setdefault("reason", summary.get("message", ""))
    run_s = time.perf_counter() - t_begin
    loop_s = float(summary.get("loop_time_s") or 0.0)
    loop_cpu_s = summary.get("loop_cpu_time_s")
    summary["campaign_timing"] = {"run_s": run_s, "loop_s": loop_s, "fixed_s": run_s - loop_s,
                                  "cpu_s": time.process_time() - c_begin,
                                  "loop_cpu_s": float(loop_cpu_s) if isinstance(loop_cpu_s, (int, float)) else None,
                                  "started_at": u_begin, "process_started_at": u_begin - _PROCESS_AGE_AT_IMPORT[1]
                                  - (t_begin - _PROCESS_AGE_AT_IMPORT[0]),
                                  "reused": reused, "pid": os.getpid(), "peak_rss_mib": _peak_rss_mib()}
    return summary


def ensure_prefixes(config, progress: Optional[TextIO] = None) -> dict[str, dict]:
    """Check the dispersions and make sure every controller's prefix is saved (flown now if missing).

    Runs in the campaign's client before any run is dispatched (orchestrator/campaign/prefix.py). A
    prefix whose manifest matches is used as it is (a resumed campaign does not fly it again).

    Returns
    -------
    dict
        ``controller -> manifest`` (with ``"flown_now"``: True if flown by this call).

    Raises
    ------
    PrefixError
        A dispersion that cannot be applied at T, a failed prefix, or a saved prefix of another
        scenario or FMU build.
    """
    import shutil

    from orchestrator import master, ssp
    from orchestrator.campaign.prefix import (check_dispersions, check_identity, fly_and_save, prefix_folder,
                                              prefix_identity, read_manifest, run_settings)
    from orchestrator.master import runtemp
    from orchestrator.master.result import provenance

    at_s = float(config.common_prefix_to_s)
    out: dict[str, dict] = {}
    for c in config.controllers:
        spec = config.spec(0, c)
        work = runtemp.make_temp_dir("orchestrator_prefix_")
        try:
            fmu_dirs = [Path(d) for d in spec["fmu_dirs"]] if spec.get("fmu_dirs") else None
            sc = master.load_scenario(Path(scenario_of(spec)), Path(work), fmu_dirs)
            structure, mds = sc.structure, sc.model_descriptions
            settings = run_settings(sc.settings, spec)
            check_dispersions(config.dispersions, structure, mds, at_s)
            init = ssp.check_overrides(structure, mds, master_overrides({**spec, "overrides": {}}, structure, mds))
            folder = prefix_folder(config.out_dir, c)
            want = prefix_identity(structure, provenance(structure, settings)[1], settings, init, at_s)
            manifest = read_manifest(folder)
            if manifest is not None:
                check_identity(folder, manifest, want)
                manifest["flown_now"] = False
                msg = (f"common prefix of {c!r} to t = {manifest['at_s']!r} s: saved in {folder} "
                       f"({manifest['created_at']}), not flown again")
            else:
                t0 = time.perf_counter()
                manifest = fly_and_save(structure, mds, settings, init, at_s, folder)
                manifest["flown_now"] = True
                msg = (f"common prefix of {c!r} flown to t = {manifest['at_s']!r} s in "
                       f"{time.perf_counter() - t0:.1f} s, saved in {folder}")
            if progress is not None:
                progress.write(msg + "\n")
                progress.flush()
            out[c] = manifest
        finally:
            shutil.rmtree(work, ignore_errors=True)
    return out
