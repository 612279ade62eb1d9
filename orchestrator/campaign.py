"""Dispersion campaigns on dask (``python -m orchestrator campaign``).

A campaign runs the same ``N`` dispersion draws (see :mod:`orchestrator.dispersions`)
under each requested controller (guidance orders such as ``zeroth``/``first_pulse``,
and ``openloop``, the shooting optimum played back). Each run is one full
co-simulation, executed by a *runner* ``run_one(spec: dict) -> dict`` in a dask worker
**process**: an embedded :class:`distributed.LocalCluster` (``processes=True``, ``K``
workers of one thread each) by default, or an existing cluster (``--scheduler``).

Durability: the client (never a worker) stores each finished run in the SQLite store
(:mod:`orchestrator.store`) the moment its future completes (``as_completed``), one
committed row per run. Rerunning the same campaign submits only the runs that are not
stored yet; a worker that dies mid-run makes dask re-run its task elsewhere and the
store's primary key (run_id, controller) rejects any duplicate.

A run's spec (the dict handed to the runner)::

    {"run_id": 7, "controller": "zeroth", "seed": 1, "scenario": "ssp/nominal.ssd",
     "overrides": {"isp_s": 431.2, ...}, "apply_to": {"isp_s": ["vehicle"]},
     "steps_per_stage": 100, "out_dir": "<campaign out>/runs/zeroth/0007" or None}

and the runner returns the run's summary (``status``, ``final_time_s``, ``final_weight_lb``,
``terminal_error`` {``h_ft``, ``V_ft_s``, ``gamma_deg``}, ...). A runner exception is
caught in the worker and stored as a ``failed`` run with its error text: nothing fails
silently, and a failing run does not stop the campaign.

Outputs in ``--out``: ``campaign.sqlite`` (the store), ``summary.json``, and the plots
``final_weight.png`` and ``terminal_errors.png``.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Optional, Sequence, TextIO

import numpy as np

from orchestrator.dispersions import DispersionSet, load_dispersions
from orchestrator.store import RunStore, StoreLock

#: The store's file name in the campaign folder.
STORE_NAME = "campaign.sqlite"
#: Run statuses stored as failed (the others -- ok, missed_target -- are finished runs with a verdict).
FAILED_STATUSES = ("failed", "error", "fatal", "discard", "timeout", "running")

#: Default dispersion file (relative to the repository root).
DEFAULT_DISPERSIONS = Path(__file__).resolve().parent.parent / "ssp" / "dispersions" / "default.json"

#: Terminal tolerances of the acceptance criterion (issue #7).
TOLERANCES = {"h_ft": 1.0, "V_ft_s": 0.1, "gamma_deg": 0.001}

Runner = Callable[[dict], dict]


@dataclass(frozen=True)
class CampaignConfig:
    """What a campaign runs.

    Attributes
    ----------
    scenario : str
        The scenario file handed to the runner (``.ssp`` or ``.ssd``).
    runs : int
        Number of dispersion draws (run ids ``0 .. runs-1``).
    seed : int
        Campaign seed.
    controllers : tuple of str
        Controllers to run every draw under (e.g. ``("zeroth", "openloop")``).
    dispersions : DispersionSet
        The dispersions.
    out_dir : Path
        Output folder (store, summary, plots, per-run folders).
    steps_per_stage : int or None
        Master steps per stage (None: the scenario's default).
    keep_run_files : bool
        Give each run its own ``runs/<controller>/<id>`` folder for its CSV and summary
        (False: the runner gets ``out_dir=None`` and writes nothing).
    extra : dict
        Extra fields merged into every spec (runner options, e.g. the open-loop scenario).
    """

    scenario: str
    runs: int
    seed: int
    controllers: tuple[str, ...]
    dispersions: DispersionSet
    out_dir: Path
    steps_per_stage: Optional[int] = None
    keep_run_files: bool = False
    extra: dict = field(default_factory=dict)

    def identity(self) -> dict:
        """What must not change between an interrupted campaign and its rerun."""
        return {"scenario": str(self.scenario), "seed": int(self.seed),
                "dispersions_digest": self.dispersions.digest,
                "steps_per_stage": self.steps_per_stage,
                "extra": {k: str(v) for k, v in sorted(self.extra.items())}}

    def spec(self, run_id: int, controller: str) -> dict:
        """The runner's spec of one run (the draw depends on (seed, run_id) only)."""
        draw = self.dispersions.draw(self.seed, run_id)
        out = None
        if self.keep_run_files:
            out = str(Path(self.out_dir) / "runs" / controller / f"{run_id:05d}")
        return {"run_id": int(run_id), "controller": controller, "seed": int(self.seed),
                "scenario": str(self.scenario), "overrides": draw,
                "apply_to": {d.name: list(d.apply_to) for d in self.dispersions.dispersions},
                "units": {d.name: d.unit for d in self.dispersions.dispersions},
                "steps_per_stage": self.steps_per_stage, "out_dir": out, **self.extra}


@dataclass
class CampaignResult:
    """Outcome of one invocation of :func:`run_campaign`.

    Attributes
    ----------
    status : str
        ``complete`` (every run stored), ``interrupted`` (stopped early; rerun to resume).
    message : str
    requested : int
        Runs in the campaign (draws x controllers).
    submitted : int
        Runs submitted by this invocation (the missing ones).
    stored : int
        New rows stored by this invocation.
    duplicates : int
        Results rejected by the store as already stored.
    failed : int
        Runs of this invocation stored with status ``failed``.
    wall_time_s : float
        Wall time of this invocation (cluster start included), s.
    run_time_s : float
        Wall time from the first submission to the last stored result, s.
    runs_per_minute : float
        ``stored / run_time_s * 60``.
    workers : int
        Workers of the cluster at the start.
    summary_path, plot_paths : Path, list of Path
    summary : dict
    """

    status: str
    message: str
    requested: int
    submitted: int
    stored: int
    duplicates: int
    failed: int
    wall_time_s: float
    run_time_s: float
    runs_per_minute: float
    workers: int
    summary_path: Optional[Path] = None
    plot_paths: list = field(default_factory=list)
    summary: dict = field(default_factory=dict)


# ----------------------------------------------------------------------
# Worker side

def execute_run(runner: Runner, spec: dict) -> dict:
    """Run one spec with ``runner`` (in a worker); never raises.

    Returns
    -------
    dict
        ``run_id``, ``controller``, ``outputs`` (the runner's summary, {} on an exception),
        ``status`` (``ok``/``failed``), ``error`` (text), ``wall_time_s``, ``worker``.
    """
    t0 = time.perf_counter()
    try:
        worker = _worker_address()
        outputs = runner(spec)
        if not isinstance(outputs, Mapping):
            raise TypeError(f"runner returned {type(outputs).__name__}, expected a dict")
        outputs = dict(outputs)
        run_status = str(outputs.get("status", "ok"))
        ok = run_status not in FAILED_STATUSES
        error = "" if ok else str(outputs.get("reason") or outputs.get("message") or outputs.get("error")
                                  or f"run status {run_status!r}")
    except Exception as exc:  # noqa: BLE001 -- recorded as a failed run, with its traceback
        outputs, ok = {}, False
        error = f"{type(exc).__name__}: {exc}\n" + "".join(traceback.format_exc(limit=8))
        worker = _worker_address()
    return {"run_id": spec["run_id"], "controller": spec["controller"], "outputs": outputs,
            "status": "ok" if ok else "failed", "error": error,
            "wall_time_s": time.perf_counter() - t0, "worker": worker}


def _worker_address() -> str:
    try:
        from distributed import get_worker
        return get_worker().address
    except (ImportError, ValueError):
        return f"pid:{os.getpid()}"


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


# ----------------------------------------------------------------------
# Client side

def _progress_line(done: int, total: int, failed: int, t0: float, width: int = 30) -> str:
    frac = done / total if total else 1.0
    elapsed = time.perf_counter() - t0
    rate = done / elapsed * 60.0 if elapsed > 0 and done else 0.0
    eta = (total - done) / (rate / 60.0) if rate > 0 else math.inf
    bar = "#" * int(round(frac * width))
    eta_s = f"{eta:5.0f} s" if math.isfinite(eta) else "    ? s"
    return (f"[{bar:<{width}}] {done}/{total} runs, {failed} failed, "
            f"{rate:.1f} runs/min, eta {eta_s}")


def make_client(scheduler: Optional[str] = None, workers: int = 2):
    """A dask Client: on ``scheduler`` (an address), or on a new LocalCluster.

    The LocalCluster has ``workers`` worker processes of one thread each, no dashboard.
    Returns ``(client, cluster_or_None)``; close both when done.
    """
    from distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler, timeout="30s"), None
    if workers < 1:
        raise ValueError(f"workers = {workers!r}: expected >= 1")
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                           dashboard_address=":0", silence_logs=40)
    return Client(cluster), cluster


def run_campaign(config: CampaignConfig, runner: Runner = synthetic_run, *, client=None,
                 scheduler: Optional[str] = None, workers: int = 2,
                 stop_after: Optional[int] = None, progress: Optional[TextIO] = sys.stderr,
                 plots: bool = True) -> CampaignResult:
    """Run (or resume) a campaign: submit the missing runs, store each as it completes.

    Parameters
    ----------
    config : CampaignConfig
    runner : callable
        ``run_one(spec) -> summary``, importable by the workers (module-level function).
    client : distributed.Client, optional
        Use this client (left open). Else one is made by :func:`make_client`.
    scheduler : str, optional
        Address of an existing scheduler (ignored when ``client`` is given).
    workers : int, optional
        Worker processes of the embedded LocalCluster.
    stop_after : int, optional
        Stop after storing this many new runs (cancel the rest): an interruption on purpose.
    progress : text stream, optional
        Where the progress bar goes (None: silent).
    plots : bool, optional
        Write the PNG plots.

    Returns
    -------
    CampaignResult
    """
    t_start = time.perf_counter()
    out = Path(config.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    lock = StoreLock(out).acquire()  # a second campaign on this folder: StoreError, one line
    try:
        store = RunStore(out / STORE_NAME, identity=config.identity())
    except BaseException:
        lock.release()
        raise
    try:
        return _run_campaign(config, runner, store, out, t_start, client, scheduler, workers, stop_after,
                             progress, plots)
    finally:
        store.close()
        lock.release()


def _run_campaign(config, runner, store, out, t_start, client, scheduler, workers, stop_after, progress,
                  plots) -> CampaignResult:
    from distributed import as_completed

    own_client = client is None
    cluster = None
    run_ids = range(config.runs)
    todo = store.missing(run_ids, config.controllers)
    requested = config.runs * len(config.controllers)
    stored = failed = 0
    n_workers = 0
    status, message = "complete", ""
    t_run0 = time.perf_counter()
    t_last = t_run0
    try:
        if todo:
            if own_client:
                client, cluster = make_client(scheduler, workers)
            n_workers = len(client.scheduler_info().get("workers", {}))
            token = config.dispersions.digest[:12]
            specs = {(r, c): config.spec(r, c) for r, c in todo}
            t_run0 = time.perf_counter()
            futures = [client.submit(execute_run, runner, spec, pure=False,
                                     key=f"campaign-{token}-s{config.seed}-{c}-{r:05d}-{time.time_ns()}")
                       for (r, c), spec in specs.items()]
            keys = {f.key: rc for f, rc in zip(futures, specs)}
            seq = as_completed(futures)
            try:
                for fut in seq:
                    key = keys[fut.key]
                    try:
                        res = fut.result()
                    except Exception as exc:  # noqa: BLE001 -- e.g. KilledWorker: the run killed its workers
                        res = {"run_id": key[0], "controller": key[1], "outputs": {}, "status": "failed",
                               "error": f"{type(exc).__name__}: {exc}", "wall_time_s": math.nan,
                               "worker": ""}
                    spec = specs[(res["run_id"], res["controller"])]
                    new = store.insert(res["run_id"], res["controller"], config.seed, spec["overrides"],
                                       res["outputs"], res["status"], res["error"], res["wall_time_s"],
                                       res["worker"])
                    fut.release()
                    if new:
                        stored += 1
                        failed += res["status"] == "failed"
                        t_last = time.perf_counter()
                    if progress is not None:
                        line = _progress_line(stored, len(todo), failed, t_run0)
                        if getattr(progress, "isatty", lambda: False)():
                            progress.write("\r" + line)
                        else:
                            progress.write(line + "\n")
                        progress.flush()
                    if stop_after is not None and stored >= stop_after and stored < len(todo):
                        status, message = "interrupted", f"stopped after {stored} runs (stop_after)"
                        break
            except KeyboardInterrupt:
                status, message = "interrupted", f"interrupted by the user after {stored} new runs"
            finally:
                if status == "interrupted":
                    client.cancel([f for f in futures if not f.done()])
                if progress is not None and getattr(progress, "isatty", lambda: False)():
                    progress.write("\n")
        else:
            message = "every run is already stored"
    finally:
        if own_client and client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    run_time = max(t_last - t_run0, 0.0)
    if status == "complete":
        left = store.missing(run_ids, config.controllers)
        if left:
            status, message = "interrupted", f"{len(left)} runs missing"
        elif not message:
            message = f"{stored} runs stored ({failed} failed)"
    result = CampaignResult(status=status, message=message, requested=requested, submitted=len(todo),
                            stored=stored, duplicates=store.duplicates_ignored, failed=failed,
                            wall_time_s=time.perf_counter() - t_start, run_time_s=run_time,
                            runs_per_minute=stored / run_time * 60.0 if run_time > 0 else math.nan,
                            workers=n_workers)
    summary = summarize(store, config, result)
    result.summary = summary
    result.summary_path = out / "summary.json"
    _write_json_atomic(result.summary_path, summary)
    if plots:
        result.plot_paths = plot_campaign(store, config.controllers, out)
    return result


# ----------------------------------------------------------------------
# Summary and plots (pure on the store's rows)

def _stats(values: Sequence[float]) -> dict:
    a = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if a.size == 0:
        return {"n": 0}
    return {"n": int(a.size), "mean": float(a.mean()), "std": float(a.std(ddof=1)) if a.size > 1 else 0.0,
            "min": float(a.min()), "p05": float(np.percentile(a, 5)), "median": float(np.median(a)),
            "p95": float(np.percentile(a, 95)), "max": float(a.max()),
            "max_abs": float(np.abs(a).max())}


def _terminal(outputs: Mapping, key: str) -> Optional[float]:
    te = outputs.get("terminal_error") or {}
    v = te.get(key)
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None


def summarize(store: RunStore, config: CampaignConfig, result: CampaignResult) -> dict:
    """The campaign summary (JSON-ready) from every stored run (all invocations)."""
    per: dict[str, Any] = {}
    for c in config.controllers:
        rows = list(store.rows(c))
        ok = [r for r in rows if r.status == "ok"]
        errs = {k: [_terminal(r.outputs, k) for r in ok] for k in TOLERANCES}
        verdicts = {"met": 0, "missed": 0, "not_judged": 0}
        for r in ok:
            met = (r.outputs.get("verdict") or {}).get("met")
            verdicts["met" if met is True else "missed" if met is False else "not_judged"] += 1
        within = [all(v is not None and abs(v) <= TOLERANCES[k] for k, v in
                      ((k, _terminal(r.outputs, k)) for k in TOLERANCES)) for r in ok]
        per[c] = {
            "runs": len(rows), "ok": len(ok), "failed": len(rows) - len(ok),
            "failures": [{"run_id": r.run_id, "error": r.error.splitlines()[0] if r.error else ""}
                         for r in rows if r.status != "ok"][:20],
            "final_weight_lb": _stats([r.outputs.get("final_weight_lb") for r in ok]),
            "final_time_s": _stats([r.outputs.get("final_time_s") for r in ok]),
            "terminal_error": {k: _stats(v) for k, v in errs.items()},
            "within_tolerances": int(sum(within)),
            "verdicts": verdicts,
            "wall_time_s": _stats([r.wall_time_s for r in rows]),
        }
    return {
        "scenario": str(config.scenario), "seed": config.seed, "runs": config.runs,
        "controllers": list(config.controllers), "steps_per_stage": config.steps_per_stage,
        "dispersions": {"source": config.dispersions.source, "digest": config.dispersions.digest,
                        "parameters": [d.__dict__ | {"apply_to": list(d.apply_to), "low": repr(d.low),
                                                     "high": repr(d.high)}
                                       for d in config.dispersions.dispersions]},
        "tolerances": TOLERANCES,
        "status": result.status, "message": result.message,
        "this_invocation": {"submitted": result.submitted, "stored": result.stored,
                            "duplicates_ignored": result.duplicates, "failed": result.failed,
                            "workers": result.workers, "wall_time_s": result.wall_time_s,
                            "run_time_s": result.run_time_s,
                            "runs_per_minute": result.runs_per_minute
                            if math.isfinite(result.runs_per_minute) else None},
        "store": {"path": str(store.path), "rows": store.count()},
        "per_controller": per,
    }


def _write_json_atomic(path: Path, obj: Any) -> None:
    tmp = path.with_suffix(path.suffix + ".part")
    tmp.write_text(json.dumps(obj, indent=2, allow_nan=False, default=str) + "\n")
    os.replace(tmp, path)


def plot_campaign(store: RunStore, controllers: Sequence[str], out_dir: Path) -> list[Path]:
    """Write ``final_weight.png`` and ``terminal_errors.png``; return their paths."""
    import matplotlib
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    data = {c: [r for r in store.rows(c) if r.status == "ok"] for c in controllers}
    paths = []
    fig, ax = plt.subplots(figsize=(7, 4))
    for c in controllers:
        w = [r.outputs.get("final_weight_lb") for r in data[c]]
        w = [v for v in w if isinstance(v, (int, float)) and math.isfinite(v)]
        if w:
            ax.hist(w, bins=min(20, max(5, len(w) // 3)), alpha=0.5, label=f"{c} (n={len(w)})")
    ax.set_xlabel("final weight, lb")
    ax.set_ylabel("runs")
    ax.set_title("Final weight at engine cut-off, dispersed runs")
    ax.legend()
    fig.tight_layout()
    p = Path(out_dir) / "final_weight.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    paths.append(p)

    labels = {"h_ft": "h error, ft", "V_ft_s": "V error, ft/s", "gamma_deg": "gamma error, deg"}
    fig, axes = plt.subplots(1, 3, figsize=(12, 4))
    for ax, (k, label) in zip(axes, labels.items()):
        series = [[v for v in (_terminal(r.outputs, k) for r in data[c]) if v is not None]
                  for c in controllers]
        for i, s in enumerate(series):
            x = np.full(len(s), i) + np.linspace(-0.15, 0.15, len(s)) if s else []
            ax.plot(x, s, "o", ms=3, alpha=0.6)
        ax.axhspan(-TOLERANCES[k], TOLERANCES[k], color="g", alpha=0.15, label="tolerance")
        ax.set_xticks(range(len(controllers)))
        ax.set_xticklabels(controllers, rotation=20)
        ax.set_yscale("symlog", linthresh=TOLERANCES[k])
        ax.set_title(label)
    axes[0].legend()
    fig.suptitle("Terminal errors at cut-off, per controller (same draws)")
    fig.tight_layout()
    p = Path(out_dir) / "terminal_errors.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    paths.append(p)
    return paths


# ----------------------------------------------------------------------
# CLI: ``python -m orchestrator campaign``

RUNNERS = {"synthetic": "orchestrator.campaign:synthetic_run"}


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
    from orchestrator.dispersions import to_parameter_unit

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
            x = to_parameter_unit(float(value), units.get(name, v.unit or "1"), v.unit or "1", name=name) \
                if v.unit and units.get(name) else float(value)
            out.setdefault(c, {})[name] = x
    controller = spec.get("controller")
    if controller and controller != OPENLOOP and controller not in (spec.get("scenario_for") or {}):
        ctrl = structure.master.controller
        if ctrl is None or "order" not in variables.get(ctrl, {}):
            raise ValueError(f"controller {controller!r}: the scenario's controller component "
                             f"{ctrl!r} has no parameter 'order'")
        out.setdefault(ctrl, {})["order"] = controller
    return out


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
    (optional) keeps the run's CSV and summary (else a scratch folder, removed).

    Returns
    -------
    dict
        The master's summary (``status`` ``ok``/``failed``, ``final_time_s``,
        ``final_weight_lb``, ``terminal_error``, ...). Raises only if the run cannot start
        (bad scenario or overrides), which :func:`execute_run` records as a failed run.
    """
    import shutil
    from dataclasses import replace

    from orchestrator import master, ssp

    scenario = spec["scenario"]
    label = spec.get("controller")
    if label in (spec.get("scenario_for") or {}):
        scenario = spec["scenario_for"][label]
    elif label == OPENLOOP:
        scenario = spec.get("openloop_scenario") or default_openloop_scenario(scenario)
    from orchestrator import runtemp
    from orchestrator.stopping import RunLimits

    work = runtemp.make_temp_dir("campaign_run_")
    try:
        fmu_dirs = [Path(d) for d in spec["fmu_dirs"]] if spec.get("fmu_dirs") else None
        structure, mds = ssp.read_scenario(Path(scenario), Path(work), fmu_dirs)
        overrides = ssp.check_overrides(structure, mds, master_overrides(spec, structure, mds))
        settings = structure.master
        n = spec.get("steps_per_stage")
        if n:
            settings = replace(settings, steps_stage1=int(n), steps_stage2=int(n))
        out = Path(spec["out_dir"]) if spec.get("out_dir") else Path(work) / "run"
        limits = RunLimits(max_step_wall_time_s=spec.get("max_step_wall_time_s"))
        result = master.run_gauss_seidel(structure, mds, out, settings=settings, overrides=overrides,
                                         plot=False, limits=limits)
        summary = result.summary()
    finally:
        shutil.rmtree(work, ignore_errors=True)
    summary.setdefault("reason", summary.get("message", ""))
    return summary


def parse_controllers(text: str) -> tuple[tuple[str, ...], dict[str, str]]:
    """``"zeroth,openloop,mine=x.ssd"`` -> (("zeroth", "openloop", "mine"), {"mine": "x.ssd"}).

    Raises
    ------
    ValueError
        Empty or repeated labels, or labels that are not identifiers.
    """
    labels, scenario_for = [], {}
    for item in (c.strip() for c in text.split(",")):
        if not item:
            continue
        label, eq, path = item.partition("=")
        label = label.strip()
        if not label.isidentifier():
            raise ValueError(f"--controllers: {label!r} is not a valid label")
        if eq:
            if not path.strip():
                raise ValueError(f"--controllers: {item!r}: expected label=scenario")
            scenario_for[label] = path.strip()
        labels.append(label)
    if not labels or len(set(labels)) != len(labels):
        raise ValueError(f"--controllers = {text!r}: expected distinct labels")
    return tuple(labels), scenario_for


def check_controller_labels(controllers: Sequence[str], scenario_for: Mapping[str, str]) -> None:
    """Refuse, before anything is dispatched, a label that is no guidance order, ``openloop`` or LABEL=SCENARIO."""
    from fmus.guidance.law import ORDERS

    for label in controllers:
        if label != OPENLOOP and label not in scenario_for and label not in ORDERS:
            raise ValueError(f"--controllers: {label!r} is not a guidance order ({', '.join(ORDERS)}), "
                             f"{OPENLOOP!r} or LABEL=SCENARIO")


def preflight(config: CampaignConfig) -> None:
    """Read each controller's scenario and check the first draw's overrides, before any dispatch.

    Raises
    ------
    ValueError
        One line: the scenario cannot be read, or a dispersed parameter or a controller
        does not fit it.
    """
    import shutil

    from orchestrator import runtemp, ssp

    for c in config.controllers:
        spec = config.spec(0, c)
        scenario = spec["scenario"]
        if c in (spec.get("scenario_for") or {}):
            scenario = spec["scenario_for"][c]
        elif c == OPENLOOP:
            scenario = spec.get("openloop_scenario") or default_openloop_scenario(scenario)
        work = runtemp.make_temp_dir("orchestrator_preflight_")
        try:
            fmu_dirs = [Path(d) for d in spec["fmu_dirs"]] if spec.get("fmu_dirs") else None
            structure, mds = ssp.read_scenario(Path(scenario), work, fmu_dirs)
            ssp.check_overrides(structure, mds, master_overrides(spec, structure, mds))
        except ssp.SSPError as exc:
            raise ValueError(f"controller {c!r}: {exc}") from None
        finally:
            shutil.rmtree(work, ignore_errors=True)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``campaign`` subcommand's options to ``parser``."""
    parser.add_argument("scenario", help="scenario file (.ssp or .ssd)")
    parser.add_argument("--runs", type=int, required=True, help="number of dispersion draws")
    parser.add_argument("--seed", type=int, default=0, help="campaign seed (default 0)")
    parser.add_argument("--scheduler", default=None,
                        help="address of an existing dask scheduler (default: an embedded LocalCluster)")
    parser.add_argument("--workers", type=int, default=2,
                        help="worker processes of the embedded LocalCluster (default 2)")
    parser.add_argument("--out", type=Path, default=Path("results/campaign"), help="output folder")
    parser.add_argument("--dispersions", type=Path, default=DEFAULT_DISPERSIONS,
                        help=f"dispersion file, JSON or TOML (default {DEFAULT_DISPERSIONS.name})")
    parser.add_argument("--controllers", default="zeroth",
                        help="comma-separated controllers, each run on the same draws: guidance orders "
                             "(zeroth, first, first_pulse, ...: the scenario's controller 'order'), "
                             "'openloop' (the open-loop scenario), or LABEL=SCENARIO to run another "
                             "scenario as it is (default zeroth)")
    parser.add_argument("--openloop-scenario", type=Path, default=None,
                        help="scenario of the 'openloop' controller (default: open_loop.ssp/.ssd beside "
                             "the scenario)")
    parser.add_argument("--steps-per-stage", type=int, default=None, help="master steps per stage")
    parser.add_argument("--fmu-dir", type=Path, action="append", default=None,
                        help="where the FMUs of an .ssd are (repeatable; default ./build, then <repo>/build)")
    parser.add_argument("--keep-run-files", action="store_true",
                        help="keep each run's CSV and summary under OUT/runs/")
    parser.add_argument("--max-step-wall-time", type=float, default=None, metavar="S",
                        help="abandon a run whose doStep does not return within S s (stored as failed, timeout)")
    parser.add_argument("--runner", default="master", choices=("master", "synthetic"),
                        help="'master' (the FMUs) or 'synthetic' (a stand-in, to check a cluster)")


def main(args: argparse.Namespace) -> int:
    """Run the ``campaign`` subcommand; return 0 if every run is stored and ok."""
    try:
        if args.runs < 1:
            raise ValueError(f"--runs = {args.runs}: expected >= 1")
        if args.seed < 0:
            raise ValueError(f"--seed = {args.seed}: expected >= 0")
        from orchestrator.ssp import MAX_STEPS_PER_STAGE

        if args.steps_per_stage is not None and not 1 <= args.steps_per_stage <= MAX_STEPS_PER_STAGE:
            raise ValueError(f"--steps-per-stage = {args.steps_per_stage}: expected 1 to {MAX_STEPS_PER_STAGE}")
        if args.max_step_wall_time is not None and not (math.isfinite(args.max_step_wall_time)
                                                        and args.max_step_wall_time > 0):
            raise ValueError(f"--max-step-wall-time = {args.max_step_wall_time}: expected a number of seconds > 0")
        controllers, scenario_for = parse_controllers(args.controllers)
        if args.runner == "master":
            check_controller_labels(controllers, scenario_for)
        extra: dict[str, Any] = {}
        if scenario_for:
            extra["scenario_for"] = scenario_for
        if args.openloop_scenario:
            extra["openloop_scenario"] = str(args.openloop_scenario)
        if args.fmu_dir:
            extra["fmu_dirs"] = [str(Path(d).resolve()) for d in args.fmu_dir]
        if args.max_step_wall_time is not None:
            extra["max_step_wall_time_s"] = float(args.max_step_wall_time)
        dispersions = load_dispersions(args.dispersions)
        runner = resolve_runner(args.runner)
        config = CampaignConfig(scenario=str(args.scenario), runs=args.runs, seed=args.seed,
                                controllers=controllers, dispersions=dispersions, out_dir=args.out,
                                steps_per_stage=args.steps_per_stage, keep_run_files=args.keep_run_files,
                                extra=extra)
        from orchestrator import runtemp

        runtemp.sweep_dead()
        if args.runner == "master":
            preflight(config)
        result = run_campaign(config, runner, scheduler=args.scheduler, workers=args.workers)
    except (ValueError, OSError, RuntimeError) as exc:
        print(f"campaign: error: {exc}", file=sys.stderr)
        return 2
    print(f"campaign {result.status}: {result.message}; {result.stored} new runs in "
          f"{result.wall_time_s:.1f} s ({result.runs_per_minute:.1f} runs/min on {result.workers} workers); "
          f"summary {result.summary_path}")
    for c, s in result.summary["per_controller"].items():
        w = s["final_weight_lb"]
        v = s["verdicts"]
        print(f"  {c:12s} ok {s['ok']}/{s['runs']}, target met {v['met']}, missed {v['missed']}, "
              f"final weight {w.get('mean', math.nan):.0f} +- {w.get('std', math.nan):.0f} lb")
    total_failed = sum(s["failed"] for s in result.summary["per_controller"].values())
    return 0 if result.status == "complete" and total_failed == 0 else 1


def _cli(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m orchestrator.campaign", description=__doc__.splitlines()[0])
    add_arguments(parser)
    return main(parser.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(_cli())
