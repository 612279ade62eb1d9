"""Dispersion campaigns on dask (``python -m orchestrator campaign``).

A campaign runs the same ``N`` dispersion draws (see :mod:`orchestrator.campaign.dispersions`)
under each requested controller (guidance orders such as ``zeroth``/``first_pulse``,
and ``openloop``, the shooting optimum played back). Each run is one full
co-simulation, executed by a *runner* ``run_one(spec: dict) -> dict`` in a dask worker
**process**: an embedded :class:`distributed.LocalCluster` (``processes=True``, ``K``
workers of one thread each) by default, or an existing cluster (``--scheduler``).

Durability: the client (never a worker) stores each finished run in the SQLite store
(:mod:`orchestrator.campaign.store`) the moment its future completes (``as_completed``), one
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

import math
import os
import sys
import threading
import time
import traceback
from pathlib import Path
from typing import Mapping, Optional, TextIO

from orchestrator.campaign.config import FAILED_STATUSES, STORE_NAME, CampaignConfig, CampaignResult, Runner
from orchestrator.campaign.runners import ensure_prefixes, synthetic_run
from orchestrator.campaign.store import RunStore, StoreLock
from orchestrator.campaign.summary import _write_json_atomic, import_pyplot, plot_campaign, summarize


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


def _progress_line(done: int, total: int, failed: int, t0: float, width: int = 30) -> str:
    frac = done / total if total else 1.0
    elapsed = time.perf_counter() - t0
    rate = done / elapsed * 60.0 if elapsed > 0 and done else 0.0
    eta = (total - done) / (rate / 60.0) if rate > 0 else math.inf
    bar = "#" * int(round(frac * width))
    eta_s = f"{eta:5.0f} s" if math.isfinite(eta) else "    ? s"
    return (f"[{bar:<{width}}] {done}/{total} runs, {failed} failed, "
            f"{rate:.1f} runs/min, eta {eta_s}")


#: dask settings of the embedded LocalCluster: its diagnostics for a dashboard it does not serve, off or
#: rarer. By default every worker samples its task's stack every 10 ms (the statistical profiler), and
#: the scheduler, the nannies and the workers wake every 20 ms (event-loop tick), 100 ms (memory) and
#: 500 ms (system monitor): about 5 % of a core in the parent and 3-12 % of a run's CPU time in its
#: worker (benchmarks/bench_campaign.py --overhead), taken from the runs on a machine with as many
#: cores as workers. Work stealing is off: the runs are queued on the scheduler (worker-saturation)
#: and handed to a worker when it is free, so there is nothing to steal; a dead worker's runs are
#: still given to the others.
CLUSTER_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.system-monitor.gil.enabled": False,
    "distributed.admin.tick.interval": "2s",
    "distributed.admin.system-monitor.interval": "2s",
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.scheduler.work-stealing": False,
}


def make_client(scheduler: Optional[str] = None, workers: int = 2):
    """A dask Client: on ``scheduler`` (an address), or on a new LocalCluster.

    The LocalCluster has ``workers`` worker processes of one thread each, no dashboard, and the
    settings :data:`CLUSTER_CONFIG`; dask gives its workers ``OMP_NUM_THREADS``, ``MKL_NUM_THREADS``
    and ``OPENBLAS_NUM_THREADS`` = 1 (``distributed.nanny.pre-spawn-environ``: one core per worker).
    Returns ``(client, cluster_or_None)``; close both when done.
    """
    import dask
    from distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler, timeout="30s"), None
    if workers < 1:
        raise ValueError(f"workers = {workers!r}: expected >= 1")
    with dask.config.set(CLUSTER_CONFIG):  # read by the scheduler, the nannies and (passed on) the workers
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=":0", scheduler_kwargs={"dashboard": False},
                               silence_logs=40)  # HTTP on a free port, no dashboard (bokeh would serve one)
    from orchestrator.campaign.worker_exit import QuickWorkerExit

    client = Client(cluster)
    try:
        client.register_plugin(QuickWorkerExit())
    except BaseException:
        close_client(client, cluster)
        raise
    return client, cluster


def close_client(client, cluster) -> None:
    """Close a client from :func:`make_client` and its LocalCluster (either may be None)."""
    try:
        if client is not None:
            client.close()
    finally:
        if cluster is not None:
            cluster.close()


class ClusterStart:
    """:func:`make_client` on a helper thread, started at once.

    The command line starts the embedded cluster this way before it checks the scenarios, so that
    the worker processes spawn and import while the parent reads the scenarios, opens the store and
    flies the prefixes: the campaign's start-up costs the longer of the two, not their sum.

    :meth:`get` waits for the start and returns ``(client, cluster)`` (raising what the start raised);
    the caller then owns them. :meth:`close` (idempotent) waits for the start and closes what it made,
    unless :meth:`get` handed it over.
    """

    def __init__(self, scheduler: Optional[str] = None, workers: int = 2) -> None:
        self._job = _Background("campaign-cluster-start", make_client, scheduler, workers)
        self._taken = False

    def get(self) -> tuple:
        made = self._job.result()
        self._taken = True
        return made

    def close(self) -> None:
        self._job.wait()
        if self._job.value is not None and not self._taken:
            self._taken = True
            close_client(*self._job.value)


class _Background:
    """``fn(*args)`` on a daemon thread, started at once: :meth:`result` waits for it and returns its value
    or raises what it raised; :meth:`wait` only waits (then ``value``, ``error``)."""

    def __init__(self, name: str, fn, *args) -> None:
        self.value = None
        self.error: Optional[BaseException] = None
        self._thread = threading.Thread(target=self._run, args=(fn, args), name=name, daemon=True)
        self._thread.start()

    def _run(self, fn, args) -> None:
        try:
            self.value = fn(*args)
        except BaseException as exc:  # noqa: BLE001 -- raised again by result()
            self.error = exc

    def wait(self) -> None:
        self._thread.join()

    def result(self):
        self.wait()
        if self.error is not None:
            raise self.error
        return self.value


def run_campaign(config: CampaignConfig, runner: Runner = synthetic_run, *, client=None,
                 scheduler: Optional[str] = None, workers: int = 2,
                 stop_after: Optional[int] = None, progress: Optional[TextIO] = sys.stderr,
                 plots: bool = True, clock=None, cluster_start: Optional[ClusterStart] = None) -> CampaignResult:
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
    clock : orchestrator.campaign.timing.PhaseClock, optional
        Where the phases of this invocation are timed (the command line's, with its start-up and
        checks); else a new one. Its phases go to the summary (``this_invocation.phases``).
    cluster_start : ClusterStart, optional
        The cluster already being started (used instead of :func:`make_client` when ``client`` is
        None; closed here in any case).

    Returns
    -------
    CampaignResult
    """
    from orchestrator.campaign.timing import PhaseClock

    t_start = time.perf_counter()
    clock = clock if clock is not None else PhaseClock()
    out = Path(config.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    lock = StoreLock(out).acquire()  # a second campaign on this folder: StoreError, one line
    closer = None
    try:
        try:
            store = RunStore(out / STORE_NAME, identity=config.identity())
        except BaseException:
            lock.release()
            raise
        try:
            clock.mark("store")
            result, closer = _run_campaign(config, runner, store, out, t_start, client, scheduler, workers,
                                           stop_after, progress, cluster_start, clock, plots)
            _finish(result, store, config, out, clock, plots)
        finally:
            store.close()
            lock.release()
            if closer is not None:
                closer.result()
                clock.mark("close")
        result.wall_time_s = time.perf_counter() - t_start  # the close included
        result.summary["this_invocation"]["wall_time_s"] = result.wall_time_s
        _write_json_atomic(result.summary_path, result.summary)  # with the last phases' times
        return result
    finally:
        if cluster_start is not None:
            cluster_start.close()  # not handed over (nothing to run, or an error before): closed now


def _run_campaign(config, runner, store, out, t_start, client, scheduler, workers, stop_after, progress,
                  cluster_start, clock, plots) -> tuple[CampaignResult, Optional[_Background]]:
    """Dispatch and store the runs; return the result (its summary not made yet) and the closer of
    the client and cluster made here (None: nothing to close, or closed already)."""
    from distributed import as_completed

    own_client = client is None
    cluster = None
    closer = None
    run_ids = range(config.runs)
    todo = store.missing(run_ids, config.controllers)
    requested = config.runs * len(config.controllers)
    stored = failed = 0
    n_workers = 0
    status, message = "complete", ""
    t_run0 = time.perf_counter()
    t_last = t_run0
    try:
        if todo and config.common_prefix_to_s is not None:  # checked and flown before anything is dispatched
            flown = {c: m.get("flown_now", False) for c, m in ensure_prefixes(config, progress).items()}
        else:
            flown = {}
        clock.mark("prefixes")
        if todo:
            if own_client:
                client, cluster = cluster_start.get() if cluster_start is not None else make_client(scheduler, workers)
            clock.mark("cluster")
            n_workers = len(client.scheduler_info().get("workers", {}))
            token = config.dispersions.digest[:12]
            specs = {(r, c): config.spec(r, c) for r, c in todo}
            t_run0 = time.perf_counter()
            futures = [client.submit(execute_run, runner, spec, pure=False,
                                     key=f"campaign-{token}-s{config.seed}-{c}-{r:05d}-{time.time_ns()}")
                       for (r, c), spec in specs.items()]
            keys = {f.key: rc for f, rc in zip(futures, specs)}
            if plots:  # imported while the runs fly (this process waits), not when the user waits for the plots
                threading.Thread(target=import_pyplot, name="campaign-import-pyplot", daemon=True).start()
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
        clock.mark("runs")
        if own_client and client is not None:  # closed meanwhile the summary and plots are made
            closer, client, cluster = _Background("campaign-close", close_client, client, cluster), None, None
    finally:
        if own_client:
            close_client(client, cluster)  # an error or an interruption: closed now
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
                            workers=n_workers, prefix_flown=flown)
    return result, closer


def _finish(result: CampaignResult, store: RunStore, config: CampaignConfig, out: Path, clock, plots: bool) -> None:
    """The summary (written at once) and the plots, while the cluster closes."""
    summary = summarize(store, config, result)
    result.summary = summary
    result.summary_path = out / "summary.json"
    summary["this_invocation"]["phases"] = clock.phases
    _write_json_atomic(result.summary_path, summary)
    clock.mark("summary")
    if plots:
        result.plot_paths = plot_campaign(store, config.controllers, out)
        clock.mark("plots")
