"""Benchmark/demo of a dispersion campaign on a 2-worker LocalCluster (issue #7).

    python benchmarks/bench_campaign.py [--runs 50] [--controllers zeroth,first_pulse,openloop]
                                        [--steps-per-stage N] [--out results/bench_campaign]
                                        [--runner master|synthetic]

What it does, on one embedded LocalCluster (2 worker processes, 1 thread each):

1. starts the campaign and stops it on purpose after ``--stop-after`` stored runs
   (an interruption);
2. reruns it, and while it runs SIGKILLs one worker process (the nanny restarts it);
3. checks from the store that every (run, controller) is stored exactly once, that the
   rerun submitted exactly the runs missing after step 1, and prints the throughput
   (runs per minute on 2 workers), the final-weight and terminal-error statistics per
   controller, and the paths of the summary and plots.

Exit code 0 when every check holds. Not part of the test run (it takes minutes).

``--throughput`` (issue 12) measures instead, on the built ``build/closed_loop.ssp`` (first_pulse,
``--steps-per-stage``, default 400):

1. the fixed cost of one run against its flight, in a fresh interpreter: imports, scenario read and
   unpack, FMU load and instantiation (the first in the process, then again), initialization (the
   guidance's first solve included), a reset of the three instances, the flight;
2. campaigns of ``--runs`` runs on 1 and on 2 workers alternating, ``--repeats`` times (with
   ``--with-no-reuse`` also without instance reuse), each under ``nice -n 10``: runs per minute over
   the command's wall time and in-campaign (from the first submission), the CPU time of all its
   processes, the campaign's phases (wall and CPU time of the parent, from summary.json), the median
   wall and CPU time of a run and of its flight in the worker (contention shows as wall > CPU), each
   worker's start and first run, the median fixed cost per run and its ratio to the flight, every
   worker's peak RSS, and the machine's load (``uptime``) before and after each; medians and the
   2-to-1-worker ratios at the end.

``--overhead`` measures what dask's diagnostics cost (profiler, ticks, monitors): a CPU-bound task on
clusters of 1 and 2 workers with dask's default settings and with the campaign's
(``orchestrator.campaign.executor.CLUSTER_CONFIG``): the parent's CPU share while the workers compute,
and a task's process CPU time over its own thread's.

Numbers go to stdout and, with ``--json``, to a file.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import threading
import time
from pathlib import Path

from orchestrator.campaign import (CampaignConfig, TOLERANCES, resolve_runner, run_campaign)
from orchestrator.campaign.dispersions import load_dispersions
from orchestrator.campaign.store import RunStore

REPO = Path(__file__).resolve().parent.parent


def _killer(client, after_rows: int, store_path: Path, done: threading.Event, report: dict) -> None:
    """SIGKILL one worker process once ``after_rows`` rows are stored."""
    import sqlite3

    while not done.is_set():
        try:
            con = sqlite3.connect(str(store_path))
            n = con.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
            con.close()
        except sqlite3.Error:
            n = 0
        if n >= after_rows:
            pids = client.run(os.getpid)
            addr, pid = sorted(pids.items())[0]
            os.kill(pid, signal.SIGKILL)
            report.update(killed_worker=addr, killed_pid=pid, killed_at_rows=n, killed_at=time.time())
            return
        time.sleep(0.2)


def _fixed_cost_section(scenario: str, order: str, steps: int) -> dict:
    """Run in a fresh interpreter: the phases of one run's fixed cost, then a reset and the flight, s."""
    import shutil
    import tempfile
    from dataclasses import replace

    t0 = time.perf_counter()
    from orchestrator import master  # noqa: F401
    from orchestrator.master.session import Session
    out = {"imports_s": time.perf_counter() - t0}
    work = Path(tempfile.mkdtemp(prefix="bench_fixed_"))
    try:
        for k in ("first", "again"):
            t = time.perf_counter()
            sc = master.load_scenario(Path(scenario), work / k)
            out[f"{k}/scenario_read_unpack_s"] = time.perf_counter() - t
            settings = replace(sc.settings, steps_stage1=steps, steps_stage2=steps)
            t = time.perf_counter()
            s = Session(sc.structure, sc.model_descriptions, work / k / "s", settings)
            out[f"{k}/fmu_load_instantiate_s"] = time.perf_counter() - t
            s.bind_roles()
            t = time.perf_counter()
            s.initialize(sc.structure.start_time_s or 0.0, {"guidance": {"order": order}})
            out[f"{k}/initialize_s"] = time.perf_counter() - t
            t = time.perf_counter()
            for c in s.components.values():
                c.reset()
            out[f"{k}/reset_all_s"] = time.perf_counter() - t
            s.close()
        t = time.perf_counter()
        r = master.run_gauss_seidel(sc.structure, sc.model_descriptions, work / "run", settings=settings,
                                    overrides={"guidance": {"order": order}}, plot=False)
        out["run_wall_s"] = time.perf_counter() - t
        out["flight_loop_s"] = r.loop_time_s
        out["run_setup_s"] = r.setup_time_s
        out["final_time_s"], out["final_weight_lb"] = r.final_time_s, r.final_weight_lb
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return out


def _uptime() -> str:
    try:
        return Path("/proc/loadavg").read_text().split(" ")[:3].__str__()
    except OSError:
        return "?"


def throughput(args) -> int:
    """``--throughput``: fixed cost per run against the flight; campaigns on 1/2 workers, reuse on/off."""
    import subprocess
    import tempfile

    scenario = str(REPO / "build" / "closed_loop.ssp")
    if not Path(scenario).exists():
        subprocess.run([sys.executable, "-m", "orchestrator", "build"], cwd=str(REPO), check=True,
                       capture_output=True)
    steps = args.steps_per_stage or 400
    res: dict = {"steps_per_stage": steps, "runs": args.runs, "order": "first_pulse", "cpus": os.cpu_count()}
    with tempfile.NamedTemporaryFile("r", suffix=".json", delete=False) as tmp:
        fixed_json = Path(tmp.name)
    load0 = _uptime()
    subprocess.run([sys.executable, __file__, "--section-fixed", str(fixed_json), "--steps-per-stage", str(steps)],
                   cwd=str(REPO), check=True)
    res["fixed_cost"] = fc = json.loads(fixed_json.read_text())
    fixed_json.unlink(missing_ok=True)
    res["fixed_cost"]["load_before_after"] = [load0, _uptime()]
    fresh = fc["first/scenario_read_unpack_s"] + fc["first/fmu_load_instantiate_s"] + fc["first/initialize_s"]
    again = fc["again/scenario_read_unpack_s"] + fc["again/fmu_load_instantiate_s"] + fc["again/initialize_s"]
    reused = fc["again/reset_all_s"] + fc["again/initialize_s"]
    flight = fc["flight_loop_s"]
    print(f"fixed cost of one first_pulse run at {steps} steps per stage (fresh interpreter), flight {flight:.2f} s:")
    print(f"  imports {fc['imports_s']:.3f} s (once per worker)")
    for k in ("first", "again"):
        print(f"  {k:5s}: scenario read/unpack {fc[k + '/scenario_read_unpack_s']:.3f} s, FMU load+instantiate "
              f"{fc[k + '/fmu_load_instantiate_s']:.3f} s, initialize (guidance's first solve included) "
              f"{fc[k + '/initialize_s']:.3f} s, reset of the instances {fc[k + '/reset_all_s']:.3f} s")
    print(f"  per run without reuse: first in a worker {fresh:.3f} s ({100 * fresh / flight:.1f} % of the flight), "
          f"later {again:.3f} s ({100 * again / flight:.1f} %); with reuse: {reused:.3f} s "
          f"({100 * reused / flight:.1f} %)  [goal <= 10 %]")
    res["campaigns"] = {}
    variants = [(w, True) for w in (1, 2)] + ([(w, False) for w in (1, 2)] if args.with_no_reuse else [])
    for rep in range(args.repeats):  # 1 and 2 workers alternating, side by side
        for workers, reuse in variants:
            key = f"{workers}w/{'reuse' if reuse else 'no-reuse'}"
            r = _campaign_run(scenario, args.runs, workers, steps, reuse)
            res["campaigns"].setdefault(key, []).append(r)
            print(f"campaign {key:12s} #{rep + 1}: {r['status']}, {_f(r['runs_per_min_command'])} runs/min over the "
                  f"command's wall time ({_f(r['command_wall_s'])} s; {_f(r['runs_per_min'])} in-campaign), "
                  f"CPU of all processes {_f(r['cpu_all_s'])} s; per run in its worker (reused instances): wall "
                  f"{_f(r['run_wall_median_s'], 3)} s, CPU {_f(r['run_cpu_median_s'], 3)} s, flight "
                  f"{_f(r['loop_median_s'], 3)} s (CPU {_f(r['loop_cpu_median_s'], 3)} s); fixed cost per run "
                  f"{_f(r['fixed_s_median'], 3)} s = {_f(100 * (r['fixed_over_loop'] or math.nan))} % of the flight; "
                  f"worker start to its first run {', '.join(_f(x, 2) for x in r['worker_start_to_first_run_s'])} s, "
                  f"first run's fixed part {', '.join(_f(x, 2) for x in r['first_run_fixed_s'])} s; worker peak RSS "
                  + ", ".join(f"{v:.0f}" for v in r["peak_rss_mib"].values()) + " MiB; load "
                  + f"{r['load_before_after'][0]} -> {r['load_before_after'][1]}", flush=True)
            print("    phases (wall / CPU of the parent, s): " + ", ".join(
                f"{ph['phase']} {ph['wall_s']:.2f}/{ph['cpu_s']:.2f}" for ph in r["phases"]), flush=True)
    c = {k: _medians(v) for k, v in res["campaigns"].items()}
    res["medians"] = c
    for reuse in ("reuse", "no-reuse"):
        if f"1w/{reuse}" not in c:
            continue
        for fig, label in (("runs_per_min_command", "over the command's wall time"),
                           ("runs_per_min", "in-campaign, first submission to last result")):
            a, b = c[f"1w/{reuse}"].get(fig), c[f"2w/{reuse}"].get(fig)
            if a and b:
                print(f"2 workers / 1 worker ({reuse}, {label}, medians of {args.repeats}): {b:.1f} / {a:.1f} = "
                      f"{b / a:.2f}x  [goal >= 1.8]")
                res[f"scaling_{reuse}_{fig}"] = b / a
        a, b = c[f"1w/{reuse}"].get("run_wall_median_s"), c[f"2w/{reuse}"].get("run_wall_median_s")
        ac, bc = c[f"1w/{reuse}"].get("run_cpu_median_s"), c[f"2w/{reuse}"].get("run_cpu_median_s")
        if a and b and ac and bc:
            print(f"per run in its worker ({reuse}), 2 workers / 1 worker: wall {b / a:.2f}x, CPU {bc / ac:.2f}x "
                  f"(wall / CPU: {a / ac:.2f} on 1 worker, {b / bc:.2f} on 2: contention shows as wall > CPU)")
    if args.with_no_reuse:
        a, b = c["2w/no-reuse"].get("runs_per_min"), c["2w/reuse"].get("runs_per_min")
        if a and b:
            print(f"2 workers, reuse / no reuse: {b / a:.2f}x")
    print(f"machine: {os.cpu_count()} CPUs, shared; load averages (1, 5, 15 min) are printed beside each figure")
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=2, default=str) + "\n")
        print(f"written {args.json}")
    return 0


def _children_cpu_s() -> float:
    import resource

    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def _campaign_run(scenario: str, runs: int, workers: int, steps: int, reuse: bool) -> dict:
    """One ``python -m orchestrator campaign`` (first_pulse, seed 1) under ``nice -n 10``: the command's wall
    time and the CPU time of all its processes (the workers included), its phases (summary.json), and per
    run in the workers (the store's ``campaign_timing``)."""
    import sqlite3
    import statistics
    import subprocess
    import tempfile

    def med(xs):
        xs = [x for x in xs if isinstance(x, (int, float)) and math.isfinite(x)]
        return statistics.median(xs) if xs else math.nan

    with tempfile.TemporaryDirectory(prefix="bench_campaign_") as tmp:
        load0 = _uptime()
        cpu0 = _children_cpu_s()
        t = time.perf_counter()
        p = subprocess.run(["nice", "-n", "10", sys.executable, "-m", "orchestrator", "campaign", scenario, "--runs",
                            str(runs), "--seed", "1", "--workers", str(workers), "--controllers",
                            "first_pulse", "--steps-per-stage", str(steps), "--out", tmp,
                            *([] if reuse else ["--no-reuse"])], cwd=str(REPO), capture_output=True,
                           text=True)
        wall = time.perf_counter() - t
        cpu_all = _children_cpu_s() - cpu0
        sj = Path(tmp) / "summary.json"
        s = json.loads(sj.read_text()) if sj.exists() else {}
        timing = []
        if (Path(tmp) / "campaign.sqlite").exists():
            con = sqlite3.connect(str(Path(tmp) / "campaign.sqlite"))
            timing = [json.loads(o).get("campaign_timing") or {} for o, in con.execute("SELECT outputs FROM runs")]
            con.close()
    inv = s.get("this_invocation", {})
    cost = s.get("per_controller", {}).get("first_pulse", {}).get("run_cost", {})
    mem = s.get("workers_memory", {})
    done = s.get("status") == "complete" and s.get("per_controller", {}).get("first_pulse", {}).get("ok") == runs
    reused = [r for r in timing if r.get("reused") or not reuse]
    first = [r for r in timing if not r.get("reused")]
    return {"status": s.get("status", f"failed (exit {p.returncode}: {p.stderr.strip()[-200:]})"),
            "command_wall_s": wall, "cpu_all_s": cpu_all,
            "runs_per_min_command": 60.0 * runs / wall if done else math.nan,
            "runs_per_min": inv.get("runs_per_minute") if done else math.nan,
            "phases": inv.get("phases") or [],
            "run_wall_median_s": med([r.get("run_s") for r in reused]),
            "run_cpu_median_s": med([r.get("cpu_s") for r in reused]),
            "loop_median_s": med([r.get("loop_s") for r in reused]),
            "loop_cpu_median_s": med([r.get("loop_cpu_s") for r in reused]),
            "worker_start_to_first_run_s": [r["started_at"] - r["process_started_at"] for r in first
                                            if "started_at" in r and "process_started_at" in r] if reuse else [],
            "first_run_fixed_s": [r.get("fixed_s") for r in first] if reuse else [],
            "fixed_s_median": cost.get("fixed_s", {}).get("median"),
            "fixed_over_loop": cost.get("fixed_over_loop"),
            "peak_rss_mib": mem.get("peak_rss_mib", {}), "load_before_after": [load0, _uptime()]}


def _medians(rows: list) -> dict:
    """Per figure, the median over repeated campaigns (numbers only; the phases by name)."""
    import statistics

    out: dict = {}
    for k in rows[0]:
        xs = [r[k] for r in rows if isinstance(r.get(k), (int, float)) and math.isfinite(r[k])]
        if xs:
            out[k] = statistics.median(xs)
    names = [ph["phase"] for ph in rows[0].get("phases", [])]
    out["phases"] = {n: {f: statistics.median([ph[f] for r in rows for ph in r.get("phases", []) if ph["phase"] == n])
                         for f in ("wall_s", "cpu_s")} for n in names}
    return out


def _cpu_task(n: int) -> tuple:
    """A CPU-bound task: its wall time, its process's CPU time and its thread's CPU time, s."""
    t, c, th = time.perf_counter(), time.process_time(), time.thread_time()
    x = 0
    for i in range(n):
        x += i * i % 7
    return time.perf_counter() - t, time.process_time() - c, time.thread_time() - th


def overhead(args) -> int:
    """``--overhead``: what dask's diagnostics cost, default settings against the campaign's
    (:data:`orchestrator.campaign.executor.CLUSTER_CONFIG`), on 1 and 2 workers, alternating: the parent's
    CPU share while the workers compute, and a task's process CPU time over its own thread's (the
    worker's other threads: profiler, monitors, heartbeats)."""
    import statistics

    from orchestrator.campaign.executor import make_client

    res: dict = {}
    for rep in range(args.repeats):
        for workers in (1, 2):
            for name in ("default", "campaign"):
                client, cluster = _default_client(workers) if name == "default" else make_client(None, workers)
                try:
                    client.gather(client.map(_cpu_task, [1000] * (2 * workers), pure=False))
                    c, t = time.process_time(), time.perf_counter()
                    r = client.gather(client.map(_cpu_task, [4_000_000] * (4 * workers), pure=False))
                    wall, cpu = time.perf_counter() - t, time.process_time() - c
                finally:
                    client.close()
                    cluster.close()
                row = {"parent_cpu_share": cpu / wall,
                       "task_process_over_thread_cpu": statistics.median(x[1] / x[2] for x in r),
                       "task_wall_over_thread_cpu": statistics.median(x[0] / x[2] for x in r)}
                res.setdefault(f"{workers}w/{name}", []).append(row)
                print(f"{workers} worker(s), {name:8s} settings: parent {100 * row['parent_cpu_share']:.1f} % of a "
                      f"core; a task's process CPU / its thread's {row['task_process_over_thread_cpu']:.3f}, "
                      f"wall / thread CPU {row['task_wall_over_thread_cpu']:.2f}; load {_uptime()}", flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=2) + "\n")
    return 0


def _default_client(workers: int):
    """A LocalCluster as the campaign makes it, but with dask's default diagnostics."""
    from distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0",
                           scheduler_kwargs={"dashboard": False}, silence_logs=40)
    return Client(cluster), cluster


def _f(x, digits: int = 1) -> str:
    return f"{x:.{digits}f}" if isinstance(x, (int, float)) and math.isfinite(x) else "n/a"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default=str(REPO / "ssp" / "closed_loop.ssd"))
    p.add_argument("--runs", type=int, default=50)
    p.add_argument("--seed", type=int, default=2026)
    p.add_argument("--controllers", default="zeroth,first_pulse,openloop")
    p.add_argument("--steps-per-stage", type=int, default=None)
    p.add_argument("--dispersions", type=Path, default=REPO / "ssp" / "dispersions" / "default.json")
    p.add_argument("--out", type=Path, default=REPO / "results" / "bench_campaign")
    p.add_argument("--runner", default="master", choices=("master", "synthetic"))
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--stop-after", type=int, default=None, help="stored runs before the interruption "
                   "(default: a fifth of the campaign)")
    p.add_argument("--fresh", action="store_true", help="delete an existing store first")
    p.add_argument("--throughput", action="store_true",
                   help="measure the fixed cost per run and the 1/2-worker throughput with and without reuse")
    p.add_argument("--json", default=None, help="--throughput, --overhead: also write the numbers here")
    p.add_argument("--repeats", type=int, default=2, help="--throughput, --overhead: rounds, 1 and 2 workers "
                   "alternating (medians printed)")
    p.add_argument("--with-no-reuse", action="store_true", help="--throughput: also campaigns with --no-reuse")
    p.add_argument("--overhead", action="store_true",
                   help="measure what dask's diagnostics cost (default settings against the campaign's)")
    p.add_argument("--section-fixed", default=None, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.section_fixed:
        Path(args.section_fixed).write_text(json.dumps(_fixed_cost_section(
            str(REPO / "build" / "closed_loop.ssp"), "first_pulse", args.steps_per_stage or 400)))
        return 0
    if args.throughput:
        return throughput(args)
    if args.overhead:
        return overhead(args)

    from distributed import Client, LocalCluster

    controllers = tuple(c for c in args.controllers.split(",") if c)
    extra = {}
    if args.runner == "master":
        from orchestrator import build
        fmu_dir = (args.out / "fmus").resolve()
        built = build.build_all(fmu_dir)  # rebuilt only when the sources are newer
        print("FMUs: " + ", ".join(str(f) for f in built), flush=True)
        extra["fmu_dirs"] = [str(fmu_dir)]
    config = CampaignConfig(scenario=args.scenario, runs=args.runs, seed=args.seed, controllers=controllers,
                            dispersions=load_dispersions(args.dispersions), out_dir=args.out,
                            steps_per_stage=args.steps_per_stage, extra=extra)
    store_path = args.out / "campaign.sqlite"
    if args.fresh:
        for suffix in ("", "-wal", "-shm"):
            Path(str(store_path) + suffix).unlink(missing_ok=True)
    runner = resolve_runner(args.runner)
    total = args.runs * len(controllers)
    stop_after = args.stop_after if args.stop_after is not None else max(1, total // 5)

    cluster = LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                           dashboard_address=":0", silence_logs=40)
    client = Client(cluster)
    checks: dict[str, bool] = {}
    try:
        t0 = time.perf_counter()
        first = run_campaign(config, runner, client=client, stop_after=stop_after, plots=False)
        with RunStore(store_path) as s:
            missing_after_first = set(s.missing(range(args.runs), controllers))
        print(f"phase 1 (interrupted on purpose): {first.status}, {first.stored} stored, "
              f"{len(missing_after_first)} missing, {first.wall_time_s:.1f} s", flush=True)

        done = threading.Event()
        kill: dict = {}
        already = total - len(missing_after_first)
        t = threading.Thread(target=_killer, args=(client, already + max(1, len(missing_after_first) // 3),
                                                   store_path, done, kill), daemon=True)
        t.start()
        second = run_campaign(config, runner, client=client)
        done.set()
        t.join(5)
        print(f"phase 2 (resume, one worker SIGKILLed: {kill or 'no kill happened'}): {second.status}, "
              f"{second.stored} stored, {second.duplicates} duplicates ignored, {second.wall_time_s:.1f} s",
              flush=True)
        total_wall = time.perf_counter() - t0
        import psutil
        rss = client.run(lambda: psutil.Process().memory_info().rss / 2**20)
        print("worker RSS after the campaign, MiB: " + ", ".join(f"{v:.0f}" for v in rss.values()), flush=True)
    finally:
        client.close()
        cluster.close()

    with RunStore(store_path) as s:
        rows = list(s.rows())
    keys = [(r.run_id, r.controller) for r in rows]
    checks["every run stored exactly once"] = sorted(keys) == sorted(
        (i, c) for i in range(args.runs) for c in controllers)
    checks["rerun submitted exactly the missing runs"] = second.submitted == len(missing_after_first)
    checks["a worker was killed mid-campaign"] = bool(kill) and kill["killed_at_rows"] < total
    checks["summary and plots written"] = (args.out / "summary.json").is_file() and all(
        pth.is_file() for pth in second.plot_paths)

    summary = json.loads((args.out / "summary.json").read_text())
    wall = [r.wall_time_s for r in rows if r.wall_time_s > 0]
    # Throughput of the whole campaign on the cluster: runs / (sum of the two phases' run time).
    run_time = first.run_time_s + second.run_time_s
    print(f"\ncampaign: {args.runs} draws x {len(controllers)} controllers = {total} runs on "
          f"{args.workers} workers, steps per stage {args.steps_per_stage or 'scenario default'}")
    print(f"throughput: {len(rows) / run_time * 60:.1f} runs/min (phase 1: {first.runs_per_minute:.1f}, "
          f"phase 2: {second.runs_per_minute:.1f}); mean run wall time {sum(wall) / max(len(wall), 1):.2f} s; "
          f"total wall time with cluster start {total_wall:.1f} s")
    for c, st in summary["per_controller"].items():
        w, te = st["final_weight_lb"], st["terminal_error"]
        print(f"  {c:12s} ok {st['ok']}/{st['runs']}, within |dh|<={TOLERANCES['h_ft']} ft, "
              f"|dV|<={TOLERANCES['V_ft_s']} ft/s, |dgamma|<={TOLERANCES['gamma_deg']} deg: "
              f"{st['within_tolerances']}/{st['ok']}")
        if w.get("n"):
            print(f"      final weight {w['mean']:.0f} +- {w['std']:.0f} lb [{w['min']:.0f}, {w['max']:.0f}]")
        for k in TOLERANCES:
            e = te[k]
            if e.get("n"):
                print(f"      {k:10s} max|e| {e['max_abs']:.3g}  mean {e['mean']:+.3g}  std {e['std']:.3g}")
        for f in st["failures"][:3]:
            print(f"      failed run {f['run_id']}: {f['error']}")
    print(f"summary: {args.out / 'summary.json'}; plots: {', '.join(str(x) for x in second.plot_paths)}")
    for name, ok in checks.items():
        print(f"check {'OK  ' if ok else 'FAIL'} {name}")
    return 0 if all(checks.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
