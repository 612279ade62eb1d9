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
"""
from __future__ import annotations

import argparse
import json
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
    args = p.parse_args(argv)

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
