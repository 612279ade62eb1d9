"""Per-step cost of the closed loop through the FMUs, item by item, with the guidance law left out.

    python benchmarks/bench_cosim_steps.py [--loops 5] [--order zeroth] [--code-root TREE]

Issue 12's co-simulation overhead in absolute microseconds per communication step. A first
(untimed) run of ``build/closed_loop.ssp`` records, inside the Guidance FMU, the law's outputs
(its ``GuidanceLaw.update`` of the FMU's own copy of the code, found in ``sys.modules``); the
timed runs replay them by call index, so the plant flies the same trajectory to the same cut-off
and everything is measured but the law: doSteps (pythonfmu's dispatch, the slaves' glue, the
plant's ``integrate.step`` -- which the in-process flight pays too -- and its derived outputs),
the output reads, the input sets, the NaN checks, the CSV row, the schedule. Each item is the
thread CPU time inside the master's method (``time.thread_time``), per step; the minimum and
median over ``--loops`` loops. The wrappers cost about 0.5 us each, so the items' sum is a little
above the unwrapped loop (``loop_cpu``, measured in a separate unwrapped pass).

``--code-root TREE`` measures another checkout (its ``build/`` folder must exist): run this
script once per tree, alternating, to compare two trees. Not part of the test run.
"""
from __future__ import annotations

import argparse
import collections
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--loops", type=int, default=5)
    ap.add_argument("--order", default="zeroth", help="guidance order of the recorded run (default zeroth)")
    ap.add_argument("--code-root", type=Path, default=Path(__file__).resolve().parent.parent)
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)
    root = args.code_root.resolve()
    sys.path.insert(0, str(root))
    import fmus  # noqa: F401  (the tree measured, before any FMU loads)
    from orchestrator import master, ssp
    from orchestrator.master import instance, recorder, run, schedules, session

    tape = {"outs": [], "i": 0, "replay": False}
    loop = run._gauss_seidel_loop

    def patched_loop(sess, result, t0, **kw):  # patch the FMU's own law class, once it is loaded
        for name, mod in list(sys.modules.items()):
            law = getattr(mod, "GuidanceLaw", None) if name.endswith(".guidance.law") else None
            if law is None or name.startswith("fmus.") or hasattr(law, "_bench_update"):
                continue
            law._bench_update = law.update

            def update(self, *a, _orig=law._bench_update, **k):
                if not tape["replay"]:
                    out = _orig(self, *a, **k)
                    tape["outs"].append(out)
                    return out
                out = tape["outs"][tape["i"]]
                tape["i"] += 1
                return out
            law.update = update
        tape["i"] = 0
        return loop(sess, result, t0, **kw)

    run._gauss_seidel_loop = patched_loop
    acc: dict = collections.defaultdict(float)
    clock = time.thread_time

    def wrap(obj, attr, key):
        f = getattr(obj, attr)

        def w(*a, **k):
            c = clock()
            try:
                return f(*a, **k)
            finally:
                acc[key(a)] += clock() - c
        return f, w

    items = [(instance.FmuComponent, "do_step", lambda a: f"doStep {a[0].name}"),
             (instance.FmuComponent, "read_outputs", lambda a: f"read outputs {a[0].name}"),
             (instance.FmuComponent, "first_nan", lambda a: f"NaN check {a[0].name}"),
             (session.Session, "set_inputs", lambda a: f"set inputs {a[1].name}"),
             (recorder.CsvRecorder, "record", lambda a: "CSV row (format + write)"),
             (recorder, "_write_all", lambda a: "  of which os.write"),
             (schedules.StagedAscentSchedule, "next_step", lambda a: "schedule"),
             (session.Session, "apply_events", lambda a: "events")]

    def fly():
        tape["i"] = 0
        with tempfile.TemporaryDirectory(prefix="bench_steps_") as tmp:
            st, mds = ssp.read_scenario(root / "build" / "closed_loop.ssp", Path(tmp) / "work")
            r = master.run_gauss_seidel(st, mds, Path(tmp) / "out", plot=False,
                                        overrides=ssp.check_overrides(st, mds, {"guidance": {"order": args.order}}))
        if r.status not in ("ok", "missed_target"):
            raise SystemExit(f"the loop failed: {r.message}")
        return r

    fly()  # records the law's outputs
    tape["replay"] = True
    fly()  # warm-up
    per_loop, plain = [], []
    for _ in range(args.loops):
        r = fly()
        plain.append(r.loop_cpu_time_s / sum(r.steps.values()) * 1e6)
    originals = []
    for obj, attr, key in items:
        f, w = wrap(obj, attr, key)
        originals.append((obj, attr, f))
        setattr(obj, attr, w)
    for _ in range(args.loops):
        acc.clear()
        r = fly()
        n = sum(r.steps.values())
        per_loop.append({k: v / n * 1e6 for k, v in acc.items()} | {"loop_cpu (wrapped)": r.loop_cpu_time_s / n * 1e6})
    for obj, attr, f in originals:
        setattr(obj, attr, f)
    keys = sorted(per_loop[0])
    res = {"tree": str(root), "order": args.order, "steps": n, "t_f_s": r.final_time_s,
           "loop_cpu_us_per_step": {"min": min(plain), "median": statistics.median(plain)},
           "items_us_per_step": {k: {"min": min(d.get(k, 0.0) for d in per_loop),
                                     "median": statistics.median(d.get(k, 0.0) for d in per_loop)} for k in keys}}
    if args.json:
        print(json.dumps(res))
        return 0
    print(f"{root}: {args.order} law replayed, {n} steps, cut-off {r.final_time_s!r} s; CPU us per step")
    print(f"  {'loop_cpu (unwrapped)':34s} min {min(plain):7.1f}  median {statistics.median(plain):7.1f}")
    for k in keys:
        v = res["items_us_per_step"][k]
        print(f"  {k:34s} min {v['min']:7.1f}  median {v['median']:7.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
