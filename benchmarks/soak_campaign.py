"""Soak benchmark of a dispersion campaign under faults (issue #15; not part of the test run).

    python benchmarks/soak_campaign.py [--runs 1000] [--kill-every 100] [--campaign-kills 2]
                                       [--workers 2] [--controllers first_pulse] [--seed 1]
                                       [--steps-per-stage N] [--out results/soak] [--no-reference]

What it does, each campaign through the command line (``python -m orchestrator campaign``) as
a user would run it, with ``TMPDIR`` pointed at ``OUT/tmp``:

1. the *disturbed* campaign in ``OUT/disturbed``: every ``--kill-every`` stored runs one dask
   worker process is SIGKILLed (its nanny restarts it; the run it had is re-executed), and at
   ``--campaign-kills`` evenly spaced points the whole campaign (client, scheduler, workers:
   its process group) is SIGKILLed and started again with the same command, which resumes;
2. the *reference* campaign in ``OUT/reference``: the same command, undisturbed;
3. the checks, from the two stores: no run lost (every ``(run_id, controller)`` stored), none
   repeated (one row each), the same status and the same results (final time and weight,
   terminal state and errors, verdict, steps) run by run, bit for bit; temp folders left in
   ``OUT/tmp`` after the last start (dead runs' folders are swept at the next start).

Prints the figures and writes them to ``OUT/soak.json``. Exit code 0 when every check holds.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path
from typing import Optional

REPO = Path(__file__).resolve().parent.parent
#: Outputs compared run by run between the disturbed and the reference campaign.
COMPARED = ("status", "final_time_s", "final_weight_lb", "terminal_error", "terminal_state", "verdict", "steps")


def _count(store: Path) -> int:
    """Rows stored so far (read-only; 0 while the store does not exist)."""
    if not store.exists():
        return 0
    try:
        con = sqlite3.connect(f"file:{store}?mode=ro", uri=True, timeout=5.0)
        try:
            return con.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
        finally:
            con.close()
    except sqlite3.Error:
        return 0


def _rows(store: Path) -> dict:
    con = sqlite3.connect(f"file:{store}?mode=ro", uri=True)
    try:
        out: dict = {}
        for run_id, ctrl, status, outputs in con.execute("SELECT run_id, controller, status, outputs FROM runs"):
            key = (run_id, ctrl)
            out.setdefault(key, []).append((status, json.loads(outputs)))
        return out
    finally:
        con.close()


def _worker_pids(pid: int) -> list[int]:
    """The dask worker processes under the campaign process ``pid`` (multiprocessing spawn children)."""
    import psutil

    try:
        kids = psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []
    pids = []
    for k in kids:
        try:
            if "spawn_main" in " ".join(k.cmdline()):
                pids.append(k.pid)
        except psutil.Error:
            continue
    return sorted(pids)


def _command(args: argparse.Namespace, out: Path) -> list[str]:
    cmd = [sys.executable, "-m", "orchestrator", "campaign", str(args.scenario), "--runs", str(args.runs),
           "--seed", str(args.seed), "--workers", str(args.workers), "--controllers", args.controllers,
           "--out", str(out)]
    if args.steps_per_stage:
        cmd += ["--steps-per-stage", str(args.steps_per_stage)]
    return cmd


def run_campaign(args: argparse.Namespace, out: Path, tmp: Path, disturb: bool) -> dict:
    """Run (and, if ``disturb``, kill and resume) one campaign to its end; return its figures."""
    store = out / "campaign.sqlite"
    n_ctrl = len([c for c in args.controllers.split(",") if c.strip()])
    total = args.runs * n_ctrl
    campaign_kill_at = [total * (i + 1) // (args.campaign_kills + 1) for i in range(args.campaign_kills)] \
        if disturb else []
    next_worker_kill = args.kill_every if disturb else None
    env = dict(os.environ, TMPDIR=str(tmp), PYTHONDONTWRITEBYTECODE="1")
    starts = worker_kills = campaign_kills = 0
    t0 = time.perf_counter()
    log = out.parent / f"{out.name}.log"
    rc: Optional[int] = None
    with open(log, "a", encoding="utf-8") as fh:
        while True:
            starts += 1
            proc = subprocess.Popen(_command(args, out), cwd=REPO, env=env, stdout=fh, stderr=subprocess.STDOUT,
                                    start_new_session=True)
            killed = False
            while proc.poll() is None:
                time.sleep(0.5)
                n = _count(store)
                if next_worker_kill is not None and n >= next_worker_kill and n < total:
                    pids = _worker_pids(proc.pid)
                    if pids:
                        victim = pids[worker_kills % len(pids)]
                        os.kill(victim, signal.SIGKILL)
                        worker_kills += 1
                        print(f"  {n} runs stored: SIGKILL worker process {victim}", flush=True)
                        next_worker_kill += args.kill_every
                if campaign_kill_at and n >= campaign_kill_at[0] and n < total:
                    campaign_kill_at.pop(0)
                    os.killpg(proc.pid, signal.SIGKILL)
                    proc.wait()
                    campaign_kills += 1
                    killed = True
                    print(f"  {n} runs stored: SIGKILL the campaign (process group {proc.pid}); resuming",
                          flush=True)
                    break
            if not killed:
                rc = proc.returncode
                break
    wall = time.perf_counter() - t0
    summary = json.loads((out / "summary.json").read_text()) if (out / "summary.json").exists() else {}
    return {"folder": str(out), "exit_code": rc, "starts": starts, "worker_kills": worker_kills,
            "campaign_kills": campaign_kills, "wall_time_s": wall, "stored": _count(store),
            "runs_per_minute": _count(store) / wall * 60.0 if wall > 0 else None,
            "per_controller": {c: {k: v for k, v in s.items() if k in ("runs", "ok", "failed", "verdicts",
                                                                         "within_tolerances")}
                               for c, s in summary.get("per_controller", {}).items()}}


def compare_stores(disturbed: Path, reference: Optional[Path], runs: int, controllers: list[str]) -> dict:
    """Lost, repeated and differing runs of the disturbed store (against the reference)."""
    d = _rows(disturbed)
    want = {(r, c) for r in range(runs) for c in controllers}
    lost = sorted(want - set(d))
    repeated = sorted(k for k, v in d.items() if len(v) > 1)
    differ = []
    if reference is not None:
        ref = _rows(reference)
        for k in sorted(want & set(d) & set(ref)):
            a, b = d[k][0], ref[k][0]
            fa = {f: (a[0] if f == "status" else a[1].get(f)) for f in COMPARED}
            fb = {f: (b[0] if f == "status" else b[1].get(f)) for f in COMPARED}
            if fa != fb:
                differ.append({"run": list(k), "fields": sorted(f for f in COMPARED if fa[f] != fb[f])})
    return {"lost": len(lost), "lost_first": [list(k) for k in lost[:10]], "repeated": len(repeated),
            "differ": len(differ), "differ_first": differ[:10]}


def main(argv: Optional[list[str]] = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", type=Path, default=REPO / "build" / "closed_loop.ssp")
    p.add_argument("--runs", type=int, default=1000)
    p.add_argument("--kill-every", type=int, default=100, help="SIGKILL a worker every N stored runs")
    p.add_argument("--campaign-kills", type=int, default=2, help="SIGKILL and resume the campaign this often")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--controllers", default="first_pulse")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--steps-per-stage", type=int, default=None)
    p.add_argument("--out", type=Path, default=REPO / "results" / "soak")
    p.add_argument("--no-reference", action="store_true", help="skip the undisturbed reference campaign")
    args = p.parse_args(argv)
    out = args.out.resolve()
    tmp = out / "tmp"
    for sub in ("disturbed", "reference"):
        if (out / sub).exists():
            raise SystemExit(f"soak: {out / sub} exists: choose another --out (the soak starts from empty stores)")
    tmp.mkdir(parents=True, exist_ok=True)
    controllers = [c.strip() for c in args.controllers.split(",") if c.strip()]
    print(f"disturbed campaign: {args.runs} runs x {controllers}, {args.workers} workers, a worker killed every "
          f"{args.kill_every} runs, the campaign killed and resumed {args.campaign_kills} times", flush=True)
    disturbed = run_campaign(args, out / "disturbed", tmp, disturb=True)
    left_after_disturbed = sorted(x.name for x in tmp.iterdir())
    reference = None
    if not args.no_reference:
        print("reference campaign (undisturbed)", flush=True)
        reference = run_campaign(args, out / "reference", tmp, disturb=False)
    checks = compare_stores(out / "disturbed" / "campaign.sqlite",
                            None if reference is None else out / "reference" / "campaign.sqlite",
                            args.runs, controllers)
    report = {"runs": args.runs, "controllers": controllers, "kill_every": args.kill_every,
              "campaign_kills": args.campaign_kills, "workers": args.workers,
              "steps_per_stage": args.steps_per_stage, "disturbed": disturbed, "reference": reference,
              "checks": checks, "temp_folders_left_after_disturbed": left_after_disturbed,
              "temp_folders_left_at_end": sorted(x.name for x in tmp.iterdir())}
    (out / "soak.json").write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
    print(json.dumps(report, indent=2))
    ok = (checks["lost"] == 0 and checks["repeated"] == 0 and checks["differ"] == 0
          and disturbed["campaign_kills"] == args.campaign_kills)
    print("soak: " + ("every check holds" if ok else "CHECKS FAILED"))
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
