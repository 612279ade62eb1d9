"""The benchmark suite of issue 12: every speed figure beside its goal, optionally against a baseline revision.

    python benchmarks/run_all.py [--quick] [--baseline REV] [--repeats N] [--steps-per-stage N]
                                 [--orders zeroth,first,...] [--compare] [--campaign]
                                 [--out results/benchmarks.json]

What is measured (medians over ``--repeats``, each measurement in a fresh
subprocess so that the two code trees never share a process):

* ``guidance``: the in-process closed loop of each order (GuidanceLaw + the RK4
  plant of :mod:`fmus.vehicle.integrate`, the report's schedule: 400 steps per
  stage, stage-2 steps from the predicted cut-off, cut-off on velocity): median
  and 90th percentile of one ``GuidanceLaw.update``, the whole flight's wall time;
  beside them (no goal changed) the mean update without the first (cold) one, the
  median of each stage's updates and the CPU-time median. The goals are judged on the
  median, except for first_pulse_plus, whose two stages cost differently (eps^2 P2x
  in stage 1 only): the median of its 400 + 401-update flight sits at the edge of the
  two modes and jumps between them, so its goal is judged on the mean over the flight
  (the median printed beside it);
* ``plant``: one ``fmi2DoStep`` of Vehicle.fmu through fmpy (one ``setReal`` of
  alpha included) and one in-process ``advance()``, on the report's 800-step grid;
* ``shooting``: the cold solve (zeroth-order start) and a warm re-solve from a
  perturbed state on the optimum at 100 s;
* ``cosim``: ``python -m orchestrator run build/closed_loop.ssp --set
  guidance.order=X --no-plot`` (the master through the FMUs); its summary gives
  the loop's wall time and the final time and weight (the accuracy check: they
  must be the same in both trees to the printed digits);
* ``order_pair`` (with ``guidance``, this tree): each goal between two orders (first_pulse_body and
  first_pulse_plus over first_pulse, the chapter 8 orders over chapter 5's) also measured in pairs in ONE
  process (:func:`section_order_pair`: the two orders' flights alternated ``max(--repeats, 3)`` times; the
  median of the pairs' ratios), printed beside the ratio of the two orders' medians; likewise (with
  ``guidance`` and ``plant``) the first_pulse and zeroth updates over the plant's doStep (``plant_pair``);
* ``cosim_pair`` (with ``cosim``): the co-simulation overhead of first_pulse measured in pairs in
  ONE process (:func:`section_cosim_pair`: an untimed warm-up pair, then ``max(--repeats, 3)``
  pairs of the in-process flight and the same flight through the FMUs, back to back; the median of
  the pairs' ratios), which does not carry the noise of two separate processes;
* ``--compare``: the wall time of ``python -m orchestrator compare`` (minutes);
* ``--campaign``: a first_pulse campaign (``--campaign-runs`` runs, default 50) on 1 and 2 workers,
  the trees side by side at each worker count; runs per minute over the command's wall time
  (cluster start included), the fixed cost per run against the flight and the workers' peak RSS
  (from the campaign summary, where the tree reports them) and the machine's load. This tree's
  campaigns are repeated in ``--campaign-rounds`` rounds (default 3), 1 and 2 workers back to back in
  alternating order, each round beside the machine's own 2-to-1 scaling (:func:`_machine_scaling`: the
  same in-process flights in one process and in two at once); the 2-to-1 figure is the median of the
  rounds' ratios.

``--baseline REV`` checks REV out into a temporary git worktree, builds its
FMUs there and runs the same measurements on it, alternating with this tree
(asv-style: ratios measured side by side in one run), then prints the ratios.
This tree's code is measured from the directory this script is in; each
subprocess gets ``PYTHONPATH`` = the tree it measures (which wins over the
editable install). ``--quick``: 1 repeat, 100 steps per stage.
Not part of the test run; numbers go to stdout and to ``--out`` (JSON).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent

ORDERS = ("zeroth", "first", "first_pulse", "first_pulse_body", "first_pulse_plus", "first_ch8", "first_pulse_ch8")
COSIM_ORDERS = ("zeroth", "first", "first_pulse", "first_pulse_body")


# ----------------------------------------------------------------------
# Sections: run inside a subprocess whose sys.path starts with the tree measured

def section_guidance(order: str, steps_per_stage: int, first_solve_untimed: bool = False) -> dict:
    """One in-process closed loop of ``order`` (the report's schedule), update times and flight wall time.

    ``first_solve_untimed`` (the in-process half of :func:`section_cosim_pair`): the law's first (cold)
    solve at t0 is made before the clock starts, as the Guidance FMU makes it in its initialization,
    which ``loop_time_s`` of the FMU loop does not count; the timed flight then updates at t0 (warm),
    t1, ... exactly as the FMU's doSteps do.
    """
    import numpy as np

    from fmus.guidance.bvp import Targets
    from fmus.guidance.law import GuidanceLaw
    from fmus.vehicle import integrate, model
    from fmus.vehicle.model import VehicleData

    data, targets = VehicleData(), Targets()
    s = integrate.initial_state(35.0, 9406.0, 660.0, math.radians(58.0), math.radians(-79.0),
                                model.mass_from_weight_slug(3021107.44, data), data)
    if first_solve_untimed:
        law = GuidanceLaw(order=order, targets=targets, data=data)
        law.update(s.t_s, s.h_ft, s.V_ft_s, s.gamma_rad, s.m_slug, stage=s.stage)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    if not first_solve_untimed:
        law = GuidanceLaw(order=order, targets=targets, data=data)
    ts, dt1 = data.t_stage_s, (data.t_stage_s - 35.0) / steps_per_stage
    times, cpus, k, left, extra, cut = [], [], 0, steps_per_stage, 0, None
    while cut is None:
        w, c = time.perf_counter(), time.process_time()
        out = law.update(s.t_s, s.h_ft, s.V_ft_s, s.gamma_rad, s.m_slug, stage=s.stage)
        times.append(time.perf_counter() - w)
        cpus.append(time.process_time() - c)
        if s.stage == 1 and s.t_s < ts:
            k += 1
            dt = (35.0 + k * dt1 if k < steps_per_stage else ts) - s.t_s
        else:
            ttg = out.t_f_pred_s - s.t_s if math.isfinite(out.t_f_pred_s) else 1.0
            if left > 0:
                dt = max(ttg / left, 1e-3)
                left -= 1
            else:
                dt = max(ttg, 0.05)
                extra += 1
                if extra > 200:
                    raise RuntimeError("no cut-off")
        r = integrate.step(s, dt, out.alpha_rad, data, cutoff_velocity_ft_s=targets.V_f_ft_s)
        s = r.state
        cut = r.cutoff_state
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    ut = np.asarray(times)
    # The mean and the stage medians beside the median: an order whose stage-1 and stage-2 updates cost
    # differently (first_pulse_plus adds eps^2 P2x in stage 1 only) has a bimodal distribution whose median
    # sits at the boundary of the two modes and jumps between them from run to run. The mean leaves out the
    # first update (the cold start: the first solve and, with the compiled kernels, numba's import and the
    # kernels' loading, about 1 s once per process). The CPU-time median (time.process_time per update) is
    # less sensitive than the wall time to a machine shared with other work.
    n1 = steps_per_stage  # the first steps_per_stage updates are stage 1's
    return {"update_median_s": float(np.median(ut)), "update_mean_s": float(np.mean(ut[1:])),
            "update_cpu_median_s": float(np.median(cpus)),
            "update_median_stage1_s": float(np.median(ut[:n1])), "update_median_stage2_s": float(np.median(ut[n1:])),
            "update_p90_s": float(np.percentile(ut, 90)),
            "updates": len(times), "flight_wall_s": wall, "flight_cpu_s": cpu, "t_f_s": cut.t_s,
            "weight_f_lb": float(model.weight_lb(cut.m_slug, data))}


def section_plant(build_dir: str) -> dict:
    """Vehicle.fmu doStep through fmpy and advance() in-process, s per step (800-step grid)."""
    from dataclasses import replace

    import numpy as np
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    from fmus.vehicle import model
    from fmus.vehicle.integrate import advance, initial_state

    d = model.VehicleData()
    grid = np.concatenate([np.linspace(35.0, d.t_stage_s, 401), np.linspace(d.t_stage_s, 369.6, 401)[1:]])
    alphas = 6.0 - 3.0 * (grid[:-1] - 35.0) / 300.0 + 0.5 * np.sin(grid[:-1] / 7.0)  # deg
    steps = [(float(a), float(b - a)) for a, b in zip(grid[:-1], grid[1:])]
    s = initial_state(35.0, 9406.0, 660.0, math.radians(58.0), math.radians(-79.0),
                      model.mass_from_weight_slug(3021107.44, d), d)
    t0 = time.perf_counter()
    for (t, dt), a in zip(steps, alphas):
        s = advance(replace(s, t_s=t), dt, math.radians(float(a)), d, cutoff_velocity_ft_s=25770.0)
    adv = (time.perf_counter() - t0) / len(steps)
    fmu = str(Path(build_dir) / "Vehicle.fmu")
    md = read_model_description(fmu)
    unz = extract(fmu)
    try:
        vr = {v.name: v.valueReference for v in md.modelVariables}
        f = FMU2Slave(guid=md.guid, unzipDirectory=unz, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="bench")
        f.instantiate()
        f.setupExperiment(startTime=35.0)
        f.enterInitializationMode()
        f.exitInitializationMode()
        va = [vr["alpha_deg"]]
        t0 = time.perf_counter()
        for (t, dt), a in zip(steps, alphas):
            f.setReal(va, [float(a)])
            f.doStep(currentCommunicationPoint=t, communicationStepSize=dt)
        dos = (time.perf_counter() - t0) / len(steps)
        f.terminate()
        f.freeInstance()
    finally:
        shutil.rmtree(unz, ignore_errors=True)
    return {"doStep_fmu_s": dos, "advance_in_process_s": adv, "steps": len(steps)}


def section_shooting(warm_time_s: float = 100.0) -> dict:
    """Shooting cold solve and a warm re-solve from a perturbed state on the optimum."""
    from dataclasses import replace

    from fmus.openloop import shooting
    from fmus.vehicle import model

    prob = shooting.ShootingProblem()
    cold = shooting.solve_shooting(prob)
    if not cold.success:
        return {"status": "failed", "message": cold.message}
    h, V, g = (float(x) for x in cold.states_at(warm_time_s))
    d = prob.data
    m = model.mass_slug(warm_time_s, prob.t0_s, model.mass_from_weight_slug(prob.weight0_lb, d), d)
    wprob = replace(prob, t0_s=warm_time_s, h0_ft=h + 50.0, V0_ft_s=V + 2.0, gamma0_rad=g + math.radians(0.02),
                    weight0_lb=float(model.weight_lb(m, d)))
    guess = shooting.ShootingGuess(tuple(float(v) for v in cold.costates_at(warm_time_s)), float(cold.t_f_s), "warm")
    warm = shooting.solve_shooting(wprob, guess)
    return {"status": "ok" if warm.success else "failed", "cold_s": cold.wall_time_s, "warm_s": warm.wall_time_s,
            "cold_iterations": cold.iterations, "cold_nfev": cold.nfev, "t_f_s": float(cold.t_f_s),
            "weight_f_lb": float(cold.weight_f_lb)}


def section_cosim_pair(root: str, order: str, steps_per_stage: int, pairs: int) -> dict:
    """The in-process flight and the closed loop through the FMUs, alternated ``pairs`` times in ONE process.

    The co-simulation overhead is a ratio of two wall times; measured in two fresh processes (the
    ``guidance`` and ``cosim`` sections) it carries the noise of both, and of whatever else the
    machine did in between. Here each pair is flown back to back in the same interpreter (the
    in-process closed loop of :func:`section_guidance`, then the scenario ``build/closed_loop.ssp``
    through ``orchestrator.master.run_gauss_seidel``, as ``python -m orchestrator run`` does, without
    the plot), after one untimed pair that warms both up, and the figure is the median of the per-pair ratios of the stepping-loop time
    (``loop_time_s``: doSteps, value transfer, CSV rows) to the in-process flight time; the CPU-time
    ratios beside it. Both halves do the same guidance work: the FMU solves cold in its
    initialization (outside ``loop_time_s``) and then updates at t0, t1, ... in its doSteps, so the
    in-process flight makes its cold solve untimed too (``first_solve_untimed``; until 2026-12 it was
    timed, which charged the in-process flight one cold solve, ~30 ms of first_pulse, that the FMU
    loop did not pay). ``overhead_us_per_step_median``: (loop - flight) / steps, the absolute
    per-step cost of going through the FMUs (wall and CPU).
    """
    import dataclasses
    import statistics as st

    from orchestrator import master, ssp

    scen = Path(root) / "build" / "closed_loop.ssp"
    walls, cpus, loops, loop_cpus, steps = [], [], [], [], []
    for k in range(int(pairs) + 1):  # pair 0 warms both up (first calls, the FMU's own copy of the code), untimed
        g = section_guidance(order, steps_per_stage, first_solve_untimed=True)
        with tempfile.TemporaryDirectory(prefix="bench_pair_") as tmp:
            structure, mds = ssp.read_scenario(scen, Path(tmp) / "work")
            typed = ssp.check_overrides(structure, mds, {"guidance": {"order": order}})
            kw = {}
            if steps_per_stage != 400:
                settings_of = getattr(master, "settings_of", None)  # an older tree: the structure's own
                settings = settings_of(structure, mds) if settings_of is not None else structure.master
                kw["settings"] = dataclasses.replace(settings, steps_stage1=steps_per_stage,
                                                     steps_stage2=steps_per_stage)
            r = master.run_gauss_seidel(structure, mds, Path(tmp) / "out", overrides=typed, plot=False, **kw)
            if k == int(pairs):
                row_us = _csv_row_cost_us(Path(tmp) / "out" / "trajectory.csv")
        if k == 0:
            continue
        walls.append(g["flight_wall_s"])
        cpus.append(g["flight_cpu_s"])
        loops.append(r.loop_time_s)
        loop_cpus.append(getattr(r, "loop_cpu_time_s", math.nan))
        steps.append(sum(r.steps.values()) or math.nan)
    return {"pairs": int(pairs), "flight_wall_s": walls, "loop_s": loops,
            "overhead_us_per_step_median": st.median(1e6 * (b - a) / n for a, b, n in zip(walls, loops, steps)),
            "overhead_cpu_us_per_step_median": st.median(1e6 * (b - a) / n for a, b, n in zip(cpus, loop_cpus, steps)),
            "ratio_median": st.median(b / a for a, b in zip(walls, loops)),
            "ratio_cpu_median": st.median(b / a for a, b in zip(cpus, loop_cpus)),
            "loop_s_median": st.median(loops), "flight_wall_s_median": st.median(walls), "status": r.status,
            # what the goal <= 1.05 leaves per step, and what the CSV row alone costs of it (same process)
            "budget_us_per_step": 0.05 * 1e6 * st.median(walls) / st.median(steps), "csv_row_us": row_us}


def _csv_row_cost_us(csv_path: Path, rows: int = 2000) -> float:
    """The master's CSV row (``recorder.CsvRecorder.record``: format and write) of the last row of a run's
    ``trajectory.csv`` (its cells typed again: Integer and Boolean columns, ``[1]``, as int), in us per row:
    the median of 5 batches of ``rows`` rows written to a scratch file."""
    import csv
    import statistics as st

    from orchestrator.master import recorder

    with open(csv_path, newline="") as f:
        table = list(csv.reader(f))
    header, last = table[0], table[-1]
    values = [int(float(x)) if h.endswith("[1]") and float(x).is_integer() else float(x)
              for h, x in zip(header[1:], last[1:])]
    times = []
    with tempfile.TemporaryDirectory(prefix="bench_row_") as tmp:
        with recorder.CsvRecorder(Path(tmp) / "rows.csv", header[1:]) as rec:
            for _ in range(5):
                c = time.perf_counter()
                for _ in range(rows):
                    rec.record(1.0, values)
                times.append((time.perf_counter() - c) / rows)
    return 1e6 * st.median(times)


#: The per-update goals between two orders (order, reference): also measured in pairs in one process.
ORDER_PAIRS = (("first_pulse_body", "first_pulse"), ("first_pulse_plus", "first_pulse"), ("first_ch8", "first"),
               ("first_pulse_ch8", "first_pulse"))


def section_order_pair(order: str, reference: str, steps_per_stage: int, pairs: int) -> dict:
    """The in-process flights of ``order`` and ``reference`` (:func:`section_guidance`) alternated ``pairs`` times
    in ONE process, after one untimed flight of each: the per-update ratio of the two orders as the median of
    the pairs' ratios (of the update medians, and of the means). Two flights of a pair are seconds apart, so a
    change of the machine's speed between the repeats of the ``guidance`` section (each order in its own
    process, minutes apart) does not enter the ratio; the order within a pair alternates, so a drift does not
    favour one order."""
    import statistics as st

    for o in (order, reference):
        section_guidance(o, steps_per_stage, first_solve_untimed=True)
    med, mean = [], []
    for k in range(int(pairs)):
        first, second = (order, reference) if k % 2 == 0 else (reference, order)
        r = {first: section_guidance(first, steps_per_stage, first_solve_untimed=True)}
        r[second] = section_guidance(second, steps_per_stage, first_solve_untimed=True)
        med.append(r[order]["update_median_s"] / r[reference]["update_median_s"])
        mean.append(r[order]["update_mean_s"] / r[reference]["update_mean_s"])
    return {"pairs": int(pairs), "ratios_median": med, "ratios_mean": mean, "ratio_median": st.median(med),
            "ratio_mean": st.median(mean)}


#: The goals of an update against the plant's doStep: also measured in pairs in one process.
PLANT_PAIRS = ("first_pulse", "zeroth")


def section_plant_pair(build_dir: str, orders: str, steps_per_stage: int, pairs: int) -> dict:
    """The plant's doStep through fmpy (:func:`section_plant`) and the in-process flights of ``orders``
    (comma-separated, :func:`section_guidance`) alternated ``pairs`` times in ONE process, after one untimed
    round: per order the median of the pairs' ratios update median / doStep (as :func:`section_order_pair`)."""
    import statistics as st

    names = [o for o in orders.split(",") if o]
    section_plant(build_dir)
    for o in names:
        section_guidance(o, steps_per_stage, first_solve_untimed=True)
    ratios: dict = {o: [] for o in names}
    for k in range(int(pairs)):
        upd = {}
        if k % 2 == 0:
            dos = section_plant(build_dir)["doStep_fmu_s"]
        for o in names:
            upd[o] = section_guidance(o, steps_per_stage, first_solve_untimed=True)["update_median_s"]
        if k % 2 == 1:
            dos = section_plant(build_dir)["doStep_fmu_s"]
        for o in names:
            ratios[o].append(upd[o] / dos)
    return {"pairs": int(pairs), **{f"ratios/{o}": r for o, r in ratios.items()},
            **{f"ratio/{o}": st.median(r) for o, r in ratios.items()}}


def section_flights(order: str, steps_per_stage: int, flights: int, go_file: str) -> dict:
    """``flights`` in-process flights of ``order`` (:func:`section_guidance`, no dask, no FMUs) after one untimed
    flight (imports, the kernels' loading, first calls), started when ``go_file`` exists: the machine's own
    scaling (:func:`_machine_scaling` starts one such process, or two at once). Writes ``go_file.ready.<pid>``
    when warm."""
    section_guidance(order, steps_per_stage, first_solve_untimed=True)
    Path(f"{go_file}.ready.{os.getpid()}").write_text("")
    while not Path(go_file).exists():
        time.sleep(0.005)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    for _ in range(int(flights)):
        section_guidance(order, steps_per_stage, first_solve_untimed=True)
    return {"flights": int(flights), "wall_s": time.perf_counter() - wall0, "cpu_s": time.process_time() - cpu0}


SECTIONS = {"guidance": section_guidance, "plant": section_plant, "shooting": section_shooting,
            "cosim_pair": section_cosim_pair, "flights": section_flights, "order_pair": section_order_pair,
            "plant_pair": section_plant_pair}


# ----------------------------------------------------------------------
# The driver

def _env(root: Path) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(root)
    return env


def _section(root: Path, name: str, *args) -> dict:
    """Run one section in a fresh interpreter on the code of ``root``."""
    with tempfile.NamedTemporaryFile("r", suffix=".json", delete=False) as tmp:
        out = Path(tmp.name)
    try:
        cmd = [sys.executable, str(Path(__file__).resolve()), "--section", name, "--section-out", str(out),
               "--code-root", str(root), *[str(a) for a in args]]
        p = subprocess.run(cmd, cwd=str(root), env=_env(root), capture_output=True, text=True)
        if p.returncode != 0:
            return {"status": "failed", "message": (p.stderr or p.stdout).strip().splitlines()[-1:]}
        r = json.loads(out.read_text())
        r.setdefault("status", "ok")
        return r
    finally:
        out.unlink(missing_ok=True)


def _machine_scaling(root: Path, steps: int, flights: int = 4, order: str = "first_pulse") -> dict:
    """The machine's own 2-to-1 scaling: the same CPU-bound work (``flights`` in-process flights of ``order``,
    :func:`section_flights`: no dask, no FMUs, no files) in one process, then in two processes started
    together. ``ratio``: the two processes' summed flights per second over the one's. A campaign on 2
    workers cannot scale better than this (the campaign adds its parent process and its fixed costs);
    on a machine whose two CPUs slow each other down (a virtual machine whose vCPUs share a host core,
    or a host under load) it is below 2, whatever the code."""
    out: dict = {}
    for n in (1, 2):
        with tempfile.TemporaryDirectory(prefix="bench_machine_") as tmp:
            go = Path(tmp) / "go"
            procs = []
            for k in range(n):
                res_k = Path(tmp) / f"out{k}.json"
                cmd = [sys.executable, str(Path(__file__).resolve()), "--section", "flights", "--section-out",
                       str(res_k), "--code-root", str(root), order, str(steps), str(flights), str(go)]
                procs.append((subprocess.Popen(cmd, cwd=str(root), env=_env(root), stdout=subprocess.DEVNULL,
                                               stderr=subprocess.PIPE, text=True), res_k))
            deadline = time.perf_counter() + 600.0
            while len(list(Path(tmp).glob("go.ready.*"))) < n and time.perf_counter() < deadline \
                    and all(p.poll() is None for p, _ in procs):
                time.sleep(0.01)
            go.write_text("")
            rates, cpus = [], []
            for p, res_k in procs:
                _, err = p.communicate(timeout=1800)
                if p.returncode != 0 or not res_k.exists():
                    return {"status": "failed", "message": (err or "").strip().splitlines()[-1:]}
                r = json.loads(res_k.read_text())
                rates.append(r["flights"] / r["wall_s"])
                cpus.append(r["cpu_s"] / r["flights"])
        out[f"flights_per_s_{n}"] = sum(rates)
        out[f"cpu_per_flight_s_{n}"] = statistics.median(cpus)
    out["ratio"] = out["flights_per_s_2"] / out["flights_per_s_1"]
    out["status"] = "ok"
    return out


def _cli(root: Path, *args, timeout: float = 3600.0) -> tuple[float, subprocess.CompletedProcess]:
    w = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "orchestrator", *args], cwd=str(root), env=_env(root),
                       capture_output=True, text=True, timeout=timeout)
    return time.perf_counter() - w, p


#: The verdict's default tolerances at the report's 400 steps per stage (orchestrator/master/verdict.py).
_TOLERANCES_400 = {"other": {"h_ft": 1.0, "V_ft_s": 0.1, "gamma_deg": 0.001}}


def coarse_tolerances(order: str, steps: int) -> str | None:
    """The verdict tolerances of a first-order closed loop on a coarse grid (``steps`` < 400 per stage), else None.

    The terminal errors of the first-order orders in h and gamma grow about as the square of the
    step (first_pulse: gamma 0.00012 deg at 400 steps per stage, 0.00125-0.00143 deg at 100, 10-12
    times more for 4 times the step): the defaults times (400 / steps)^2; V stays (the engine is cut
    on velocity). ``zeroth``: None (its tolerances of 100 ft and 0.5 deg are set by the law's own
    errors, of first order in the aerodynamic forces, not by the grid).
    """
    if steps >= 400 or order == "zeroth":
        return None
    k = (400.0 / steps) ** 2
    tol = _TOLERANCES_400["other"]
    return f"h_ft={tol['h_ft'] * k:g} V_ft_s={tol['V_ft_s']:g} gamma_deg={tol['gamma_deg'] * k:g}"


def _has_option(root: Path, command: str, option: str, _cache: dict = {}) -> bool:  # noqa: B006 (a cache)
    """Whether ``python -m orchestrator COMMAND`` of the tree ``root`` knows ``option``."""
    key = (str(root), command, option)
    if key not in _cache:
        _, p = _cli(root, command, "--help", timeout=120)
        _cache[key] = option in p.stdout
    return _cache[key]


def _cosim(root: Path, order: str, steps: int) -> dict:
    """One closed loop through the FMUs. On a coarse grid, with coarse tolerances where the tree's
    ``run`` takes ``--tolerances`` (:func:`coarse_tolerances`); a run that reaches its cut-off but
    misses a target (exit 3) is still timed, its status ``missed_target`` and the verdict shown."""
    tol = coarse_tolerances(order, steps)
    extra = ["--tolerances", tol] if tol is not None and _has_option(root, "run", "--tolerances") else []
    with tempfile.TemporaryDirectory(prefix="bench_cosim_") as tmp:
        wall, p = _cli(root, "run", str(root / "build" / "closed_loop.ssp"), "--set", f"guidance.order={order}",
                       "--no-plot", "--steps-per-stage", str(steps), *extra, "--out", tmp)
        sj = Path(tmp) / "summary.json"
        if p.returncode not in (0, 3) or not sj.exists():
            return {"status": "failed", "message": (p.stderr or p.stdout).strip().splitlines()[-1:]}
        s = json.loads(sj.read_text())
    out = {"status": s.get("status", "?")}
    if out["status"] != "ok":
        out["message"] = s.get("message")
    if extra:
        out["tolerances"] = tol
    return {**out, "process_wall_s": wall, "wall_s": s.get("wall_time_s"),
            "loop_s": s.get("loop_time_s"), "loop_cpu_s": s.get("loop_cpu_time_s", math.nan),
            "setup_s": s.get("setup_time_s"),
            "controller_s": s.get("guidance_time_s"), "plant_s": s.get("plant_time_s"),
            "t_f_s": s.get("final_time_s"), "weight_f_lb": s.get("final_weight_lb")}


def _campaign(root: Path, workers: int, runs: int, steps: int) -> dict:
    """A ``runs``-run first_pulse campaign of the tree ``root`` on ``workers`` workers (the default
    dispersions, seed 1, ``steps`` per stage). ``runs_per_min``: runs over the whole command's wall time
    (interpreter, checks, cluster start included: what a user waits for); ``runs_per_min_in_campaign``:
    the campaign's own figure (from the first submission). A campaign that did not store every run
    gets no rate. Fixed cost and worker memory where the tree's summary reports them."""
    load = Path("/proc/loadavg").read_text().split()[:3] if Path("/proc/loadavg").exists() else []
    with tempfile.TemporaryDirectory(prefix="bench_campaign_") as tmp:
        w, p = _cli(root, "campaign", str(root / "build" / "closed_loop.ssp"), "--runs", str(runs), "--seed", "1",
                    "--workers", str(workers), "--controllers", "first_pulse", "--steps-per-stage", str(steps),
                    "--out", tmp, timeout=7200)
        sj = Path(tmp) / "summary.json"
        s = json.loads(sj.read_text()) if sj.exists() else {}
    per = s.get("per_controller", {}).get("first_pulse", {})
    done = s.get("status") == "complete" and per.get("runs") == runs
    inv = s.get("this_invocation", {})
    cost = per.get("run_cost", {})
    mem = s.get("workers_memory", {})
    out = {"status": "ok" if done else f"failed (exit {p.returncode}: {(p.stderr or p.stdout).strip()[-200:]})",
           "wall_s": w, "runs_per_min": 60.0 * runs / w if done else math.nan,
           "runs_per_min_in_campaign": (inv.get("runs_per_minute") or math.nan) if done else math.nan,
           "failed_runs": per.get("failed"), "load": " ".join(load)}
    if cost:
        out.update(fixed_s_median=cost.get("fixed_s", {}).get("median"),
                   loop_s_median=cost.get("loop_s", {}).get("median"), fixed_over_loop=cost.get("fixed_over_loop"))
    if mem:
        out.update(peak_rss_mib=mem.get("peak_rss_mib"), peak_rss_mib_max=mem.get("max_peak_rss_mib"))
    return out


#: Table columns that hold this run's measured times (they differ between any two runs).
_TIMED_COLUMNS = ("time", "per update", "doStep", "CPU", "ratio to shooting", "report ratio")


def _untimed(csv_path: Path) -> list:
    """The rows of a table CSV without its measured-time columns (for the comparison of two trees)."""
    import csv

    with open(csv_path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        return rows
    keep = [i for i, h in enumerate(rows[0]) if not any(k in h for k in _TIMED_COLUMNS)]
    return [[r[i] for i in keep if i < len(r)] for r in rows]


def _untimed_md(md_path: Path) -> list:
    """The rows of a table's Markdown (the printed digits) without its measured-time columns."""
    rows = [[c.strip() for c in line.strip().strip("|").split("|")]
            for line in md_path.read_text().splitlines() if line.startswith("|")]
    rows = [r for r in rows if not all(set(c) <= set("-: ") for c in r)]  # the |---| line
    if not rows:
        return rows
    keep = [i for i, h in enumerate(rows[0]) if not any(k in h for k in _TIMED_COLUMNS)]
    return [[r[i] for i in keep if i < len(r)] for r in rows]


def compare_tables(a_dir: Path, b_dir: Path) -> dict:
    """Table by table: ``identical`` (every printed digit, the measured times left out),
    ``identical to the printed digits`` (the CSV's full-precision values differ beyond them)
    or ``DIFFERENT`` (a printed digit differs)."""
    out = {}
    for name in sorted({f.stem for d in (a_dir, b_dir) for f in Path(d).glob("table_*.csv")}):
        a_md, b_md = Path(a_dir) / f"{name}.md", Path(b_dir) / f"{name}.md"
        a_csv, b_csv = Path(a_dir) / f"{name}.csv", Path(b_dir) / f"{name}.csv"
        if not (a_csv.exists() and b_csv.exists()):
            out[name] = "DIFFERENT (missing in one tree)"
        elif _untimed(a_csv) == _untimed(b_csv):
            out[name] = "identical"
        elif a_md.exists() and b_md.exists() and _untimed_md(a_md) == _untimed_md(b_md):
            out[name] = "identical to the printed digits"
        else:
            out[name] = "DIFFERENT"
    return out


def _median(rows: list, key: str) -> float:
    xs = [r[key] for r in rows if isinstance(r, dict) and isinstance(r.get(key), (int, float))
          and math.isfinite(r[key])]
    return statistics.median(xs) if xs else math.nan


def _fmt(x: float, unit: str = "") -> str:
    if not isinstance(x, (int, float)) or not math.isfinite(x):
        return "n/a"
    return f"{x:.4g}{unit}"


def _goal(value: float, goal: str, show: bool = False) -> str:
    """``met``/``NOT met`` (``show``: with the value judged, e.g. ``met (5.21x)``)."""
    op, lim = goal.split()
    lim = float(lim)
    if not math.isfinite(value):
        return "n/a"
    ok = value <= lim if op == "<=" else value >= lim
    return ("met" if ok else "NOT met") + (f" ({value:.3g}x)" if show else "")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="1 repeat, 100 steps per stage")
    ap.add_argument("--baseline", default=None, help="git revision to measure beside this tree (e.g. 05bb377)")
    ap.add_argument("--orders", default=",".join(ORDERS))
    ap.add_argument("--repeats", type=int, default=None, help="repeats (default 3, --quick 1)")
    ap.add_argument("--steps-per-stage", type=int, default=None, help="flights' steps per stage (default 400)")
    ap.add_argument("--compare", action="store_true", help="also time `python -m orchestrator compare` (minutes)")
    ap.add_argument("--campaign", action="store_true", help="also time a first_pulse campaign on 1 and 2 workers")
    ap.add_argument("--campaign-runs", type=int, default=None,
                    help="runs of each --campaign campaign (default 50, --quick 10)")
    ap.add_argument("--campaign-rounds", type=int, default=None,
                    help="rounds of this tree's 1- and 2-worker campaigns, each beside the machine's own scaling "
                         "(default 3, --quick 1; the baseline tree runs in the first round only)")
    ap.add_argument("--no-build", action="store_true", help="use the trees' existing build/ folders")
    ap.add_argument("--sections", default="guidance,plant,shooting,cosim",
                    help="which of guidance, plant, shooting, cosim to run (default all)")
    ap.add_argument("--out", type=Path, default=REPO / "results" / "benchmarks.json",
                    help="write the numbers as JSON here (default results/benchmarks.json of this tree)")
    # internal: one section in a subprocess
    ap.add_argument("--section", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--section-out", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--code-root", default=None, help=argparse.SUPPRESS)
    ap.add_argument("section_args", nargs="*", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)

    if args.section:
        sys.path.insert(0, str(args.code_root or REPO))
        import fmus  # noqa: F401,I001  (pin the package of the tree measured before any FMU loads)

        fn = SECTIONS[args.section]
        sargs = [int(a) if a.isdigit() else a for a in args.section_args]
        Path(args.section_out).write_text(json.dumps(fn(*sargs), default=str))
        return 0

    repeats = args.repeats or (1 if args.quick else 3)
    steps = args.steps_per_stage or (100 if args.quick else 400)
    orders = [o for o in args.orders.split(",") if o]
    args.campaign_runs = args.campaign_runs or (10 if args.quick else 50)
    args.campaign_rounds = max(1, args.campaign_rounds or (1 if args.quick else 3))
    t0 = time.perf_counter()
    trees = {"this": REPO}
    tmpdir = None
    if args.baseline:
        tmpdir = Path(tempfile.mkdtemp(prefix="bench_baseline_"))
        wt = tmpdir / args.baseline
        subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", str(wt), args.baseline],
                       check=True, capture_output=True)
        trees["baseline"] = wt
    res: dict = {"repeats": repeats, "steps_per_stage": steps, "baseline": args.baseline,
                 "trees": {k: str(v) for k, v in trees.items()}, "raw": {k: {} for k in trees}}
    print(f"benchmarks: repeats {repeats}, {steps} steps per stage, trees {', '.join(trees)}"
          + (f" (baseline {args.baseline})" if args.baseline else ""), flush=True)
    if steps < 400:
        res["coarse_tolerances"] = {o: coarse_tolerances(o, steps) or "defaults" for o in COSIM_ORDERS}
        print(f"coarse grid ({steps} steps per stage): the closed loops through the FMUs are judged with the "
              f"default tolerances x (400/{steps})^2 where a tree's `run` takes --tolerances: "
              + "; ".join(f"{o}: {t}" for o, t in res["coarse_tolerances"].items()), flush=True)
    try:
        for name, root in trees.items():
            if not args.no_build or not (root / "build" / "closed_loop.ssp").exists():
                w, p = _cli(root, "build")
                print(f"[{time.perf_counter() - t0:6.1f} s] {name}: build {w:.1f} s "
                      f"({'ok' if p.returncode == 0 else 'FAILED: ' + p.stderr[-300:]})", flush=True)
        raw = res["raw"]

        def measure(key, fn, *a):
            for name, root in trees.items():
                r = fn(root, *a)
                raw[name].setdefault(key, []).append(r)
                print(f"[{time.perf_counter() - t0:6.1f} s] {name:8s} {key:28s} "
                      + ", ".join(f"{k}={_fmt(v) if isinstance(v, float) else v}" for k, v in r.items()
                                  if k != "message" or r.get("status") != "ok"), flush=True)

        sections = set(args.sections.split(","))
        for _ in range(repeats):
            for o in orders:  # each order's in-process flight and its closed loop through the FMUs back to back
                if "guidance" in sections:
                    measure(f"guidance/{o}", _section, "guidance", o, steps)
                if "cosim" in sections and o in COSIM_ORDERS:
                    measure(f"cosim/{o}", _cosim, o, steps)
            if "plant" in sections:
                measure("plant", lambda root: _section(root, "plant", str(root / "build")))
            if "shooting" in sections:
                measure("shooting", _section, "shooting")
        if "guidance" in sections:  # the ratios between orders, paired in one process (this tree)
            for o, ref in ORDER_PAIRS:
                if o in orders and ref in orders:
                    r = _section(REPO, "order_pair", o, ref, steps, max(repeats, 3))
                    raw["this"][f"order_pair/{o}"] = [r]
                    print(f"[{time.perf_counter() - t0:6.1f} s] this     order_pair/{o} / {ref}: "
                          f"{_fmt(r.get('ratio_median'))} (pairs {', '.join(_fmt(x) for x in r.get('ratios_median', []))}"
                          f"; means {_fmt(r.get('ratio_mean'))})", flush=True)
        if "guidance" in sections and "plant" in sections:  # update / doStep, paired in one process (this tree)
            po = [o for o in PLANT_PAIRS if o in orders]
            if po:
                r = _section(REPO, "plant_pair", str(REPO / "build"), ",".join(po), steps, max(repeats, 3))
                raw["this"]["plant_pair"] = [r]
                print(f"[{time.perf_counter() - t0:6.1f} s] this     plant_pair: " + "; ".join(
                    f"{o} / doStep {_fmt(r.get(f'ratio/{o}'))} (pairs "
                    + ", ".join(_fmt(x) for x in r.get(f"ratios/{o}", [])) + ")" for o in po), flush=True)
        if "cosim" in sections and "first_pulse" in orders:  # the overhead ratio, paired in one process
            measure("cosim_pair/first_pulse", lambda root: _section(root, "cosim_pair", str(root), "first_pulse",
                                                                    steps, max(repeats, 3)))
        if args.compare:
            outs = {}
            cmp_tmp = Path(tempfile.mkdtemp(prefix="bench_compare_"))
            try:
                for name, root in trees.items():
                    outs[name] = cmp_tmp / name
                    w, p = _cli(root, "compare", "--out", str(outs[name]), timeout=7200)
                    raw[name]["compare"] = [{"wall_s": w, "status": "ok" if p.returncode == 0 else "failed"}]
                    print(f"[{time.perf_counter() - t0:6.1f} s] {name:8s} compare wall {w:.1f} s", flush=True)
                if len(outs) == 2:  # the published tables cell by cell, the measured compute times left out
                    res["compare_tables"] = compare_tables(outs["this"], outs["baseline"])
                    print("compare tables against the baseline: " + ", ".join(
                        f"{k} {v}" for k, v in res["compare_tables"].items()), flush=True)
            finally:
                shutil.rmtree(cmp_tmp, ignore_errors=True)
        if args.campaign:
            # Round 1: both trees at each worker count (the speed-up against the baseline). Every round: this
            # tree's 1- and 2-worker campaigns back to back (in alternating order, so that a drift of the
            # machine's speed does not favour one worker count) and the machine's own scaling beside them
            # (_machine_scaling). The 2-to-1 figure is the median of the rounds' ratios.
            for rnd in range(args.campaign_rounds):
                m = _machine_scaling(REPO, steps)
                raw["this"].setdefault("machine", []).append(m)
                print(f"[{time.perf_counter() - t0:6.1f} s] machine: 2 processes / 1, the same in-process flights: "
                      f"{_fmt(m.get('ratio'))} (CPU per flight {_fmt(m.get('cpu_per_flight_s_1'))} s alone, "
                      f"{_fmt(m.get('cpu_per_flight_s_2'))} s two at once)", flush=True)
                pair = {}
                for workers in ((1, 2) if rnd % 2 == 0 else (2, 1)):
                    for name, root in (trees.items() if rnd == 0 else [("this", REPO)]):
                        r = _campaign(root, workers, args.campaign_runs, steps)
                        raw[name].setdefault(f"campaign/{workers}", []).append(r)
                        if name == "this":
                            pair[workers] = r["runs_per_min"]
                        print(f"[{time.perf_counter() - t0:6.1f} s] {name:8s} campaign {workers} worker(s), round "
                              f"{rnd + 1}: {r['status']}, {_fmt(r['runs_per_min'])} runs/min "
                              f"({_fmt(r['runs_per_min_in_campaign'])} from the first submission), fixed cost per "
                              f"run {_fmt(r.get('fixed_s_median'))} s, worker peak RSS "
                              f"{_fmt(r.get('peak_rss_mib_max'))} MiB, load {r['load']}", flush=True)
                raw["this"].setdefault("campaign_ratio", []).append(
                    {"ratio": pair[2] / pair[1], "machine_ratio": m.get("ratio", math.nan),
                     "share_of_machine": pair[2] / pair[1] / m.get("ratio", math.nan)})
    finally:
        if tmpdir is not None:
            subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(trees["baseline"])],
                           capture_output=True)
            shutil.rmtree(tmpdir, ignore_errors=True)

    # ------------------------------------------------------------------ the table
    def med(tree, key, field):
        return _median(res["raw"].get(tree, {}).get(key, []), field)

    rows = []  # (figure, this, baseline, goal, verdict)

    def row(figure, this, base=math.nan, goal="", verdict=""):
        rows.append({"figure": figure, "this": this, "baseline": base, "goal": goal, "verdict": verdict})

    has_base = "baseline" in trees
    B = "baseline"
    for o in orders:
        a, b = med("this", f"guidance/{o}", "update_median_s"), med(B, f"guidance/{o}", "update_median_s")
        row(f"guidance update {o} [ms]", 1e3 * a, 1e3 * b, "speed-up", f"{b / a:.2f}x" if has_base else "")
    dos, adv = med("this", "plant", "doStep_fmu_s"), med("this", "plant", "advance_in_process_s")
    row("plant doStep through fmpy [us]", 1e6 * dos, 1e6 * med(B, "plant", "doStep_fmu_s"))
    row("plant advance() in-process [us]", 1e6 * adv, 1e6 * med(B, "plant", "advance_in_process_s"))
    g = {o: med("this", f"guidance/{o}", "update_median_s") for o in orders}
    gb = {o: med(B, f"guidance/{o}", "update_median_s") for o in orders}
    dosb = med(B, "plant", "doStep_fmu_s")

    def ratio(figure, x, y, xb, yb, goal):
        v = x / y
        row(figure, v, xb / yb, goal, _goal(v, goal))

    def paired(key, field, goal):  # the ratio above measured in pairs in one process (this tree only)
        pr = med("this", key, field)
        if math.isfinite(pr):
            row("  the same, paired in one process (median of the pairs' ratios)", pr, math.nan, goal, _goal(pr, goal))

    if "first_pulse" in g:
        ratio("first_pulse update / plant doStep", g["first_pulse"], dos, gb.get("first_pulse", math.nan), dosb,
              "<= 10")
        paired("plant_pair", "ratio/first_pulse", "<= 10")
    if "zeroth" in g:
        ratio("zeroth update / plant doStep", g["zeroth"], dos, gb.get("zeroth", math.nan), dosb, "<= 2")
        paired("plant_pair", "ratio/zeroth", "<= 2")
    o, fp = "first_pulse_body", "first_pulse"
    if o in g and fp in g:
        ratio(f"{o} / first_pulse update", g[o], g[fp], gb.get(o, math.nan), gb.get(fp, math.nan), "<= 1.5")
        paired(f"order_pair/{o}", "ratio_median", "<= 1.5")
    o = "first_pulse_plus"
    if o in g and fp in g:
        # Its 400 stage-1 updates carry eps^2 P2x, its 401 stage-2 updates do not: the median of the flight's
        # updates sits at the edge of the two modes and jumps between them from run to run, so the goal is
        # judged on the mean over the flight (what a flight costs); the median beside it, no goal.
        mean = lambda tree, k: med(tree, f"guidance/{k}", "update_mean_s")  # noqa: E731
        ratio(f"{o} / first_pulse update, mean over the flight", mean("this", o), mean("this", fp), mean(B, o),
              mean(B, fp), "<= 1.5")
        paired(f"order_pair/{o}", "ratio_mean", "<= 1.5")
        row(f"{o} / first_pulse update, median (bimodal: no goal)", g[o] / g[fp], gb.get(o, math.nan) / gb.get(fp, math.nan))
    for o8, o5 in (("first_ch8", "first"), ("first_pulse_ch8", "first_pulse")):
        if o8 in g and o5 in g:
            ratio(f"{o8} / {o5} update", g[o8], g[o5], gb.get(o8, math.nan), gb.get(o5, math.nan), "<= 3")
            paired(f"order_pair/{o8}", "ratio_median", "<= 3")
    warm, warmb = med("this", "shooting", "warm_s"), med(B, "shooting", "warm_s")
    if "first_pulse" in g:
        row("first_pulse update / warm shooting re-solve", g["first_pulse"] / warm, gb.get("first_pulse", math.nan) / warmb)
    cold, coldb = med("this", "shooting", "cold_s"), med(B, "shooting", "cold_s")
    row("shooting cold [s]", cold, coldb, "speed-up >= 3" if has_base else "",
        _goal(coldb / cold, ">= 3", True) if has_base else "")
    row("shooting warm [s]", warm, warmb)
    if "first_pulse" in orders:
        loop, loopb = med("this", "cosim/first_pulse", "loop_s"), med(B, "cosim/first_pulse", "loop_s")
        fl, flb = med("this", "guidance/first_pulse", "flight_wall_s"), med(B, "guidance/first_pulse", "flight_wall_s")
        # Two fresh processes: the guidance section's flight includes the law's cold first solve and, with
        # the kernels, numba's import and their loading (about 0.4-1 s), which the FMU loop pays in its
        # initialization instead: no goal here; the paired figure below (cold solve untimed in both) is judged.
        row("co-simulation (FMUs) / in-process flight, first_pulse (separate processes, no goal)", loop / fl,
            loopb / flb)
        # The same in CPU time (trees whose summaries carry loop_cpu_time_s): other processes on a
        # shared machine lengthen the wall times of the two runs differently, not their CPU times.
        lc, lcb = med("this", "cosim/first_pulse", "loop_cpu_s"), med(B, "cosim/first_pulse", "loop_cpu_s")
        fc, fcb = med("this", "guidance/first_pulse", "flight_cpu_s"), med(B, "guidance/first_pulse", "flight_cpu_s")
        row("  the same in CPU time (separate processes, no goal)", lc / fc, lcb / fcb)
        pr, prb = med("this", "cosim_pair/first_pulse", "ratio_median"), med(B, "cosim_pair/first_pulse", "ratio_median")
        row("  the same, paired in one process (median of the pairs' ratios)", pr, prb, "<= 1.05",
            _goal(pr, "<= 1.05"))
        pc, pcb = (med("this", "cosim_pair/first_pulse", "ratio_cpu_median"),
                   med(B, "cosim_pair/first_pulse", "ratio_cpu_median"))
        row("  the same paired, in CPU time", pc, pcb, "<= 1.05", _goal(pc, "<= 1.05"))
        for key, label in (("overhead_us_per_step_median", "  overhead per step, paired (loop - flight) [us]"),
                           ("overhead_cpu_us_per_step_median", "  the same in CPU time [us]"),
                           ("budget_us_per_step", "  what <= 1.05 leaves per step (5 % of the flight per step) [us]"),
                           ("csv_row_us", "  the CSV row alone (format + write, every output) [us]")):
            row(label, med("this", "cosim_pair/first_pulse", key), med(B, "cosim_pair/first_pulse", key))
        row("first_pulse closed loop through the FMUs [s]", loop, loopb, "speed-up >= 5" if has_base else "",
            _goal(loopb / loop, ">= 5", True) if has_base else "")
    if args.compare:
        c, cb = med("this", "compare", "wall_s"), med(B, "compare", "wall_s")
        row("compare (the main job) [s]", c, cb, "speed-up >= 4" if has_base else "",
            _goal(cb / c, ">= 4", True) if has_base else "")
    if args.campaign:
        r2 = med("this", "campaign/2", "runs_per_min")
        row("campaign first_pulse, 2 workers [runs/min]", r2, med(B, "campaign/2", "runs_per_min"),
            "speed-up >= 4" if has_base else "",
            _goal(r2 / med(B, "campaign/2", "runs_per_min"), ">= 4", True) if has_base else "")
        cr = med("this", "campaign_ratio", "ratio")
        row(f"campaign 2 workers / 1 worker throughput (median of {args.campaign_rounds} alternated rounds)", cr,
            math.nan, ">= 1.8", _goal(cr, ">= 1.8"))
        row("  the machine's own: 2 processes / 1, the same in-process flights (no dask, no FMUs)",
            med("this", "campaign_ratio", "machine_ratio"))
        row("  the campaign's ratio / the machine's (median of the rounds)",
            med("this", "campaign_ratio", "share_of_machine"))
    print()
    print(f"| figure | this tree | baseline {args.baseline or '-'} | goal | |")
    print("|---|---:|---:|---|---|")
    for r in rows:
        print(f"| {r['figure']} | {_fmt(r['this'])} | {_fmt(r['baseline'])} | {r['goal']} | {r['verdict']} |")
    # Accuracy: the co-simulations of both trees to the printed digits.
    acc = []
    for o in COSIM_ORDERS:
        if o not in orders:
            continue
        vals = {}
        for name in trees:
            rr = [r for r in res["raw"][name].get(f"cosim/{o}", []) if r.get("status") in ("ok", "missed_target")]
            vals[name] = (f"{rr[0]['t_f_s']:.2f}", f"{rr[0]['weight_f_lb']:,.0f}") if rr else ("n/a", "n/a")
        same = len(set(vals.values())) == 1
        acc.append({"order": o, **{k: v for k, v in vals.items()}, "identical": same})
    if acc:
        print("\nclosed loops through the FMUs (t_f s, weight_f lb), to the printed digits:")
        for a in acc:
            print(f"  {a['order']:17s} " + "  ".join(f"{k}: {a[k][0]} s {a[k][1]} lb" for k in trees)
                  + ("" if len(trees) == 1 else ("  identical" if a["identical"] else "  DIFFERENT")))
    if args.campaign:  # what the table does not show: fixed cost, memory, load, per tree and worker count
        print("\ncampaigns (first_pulse, %d runs, %d steps per stage):" % (args.campaign_runs, steps))
        for name in trees:
            for workers, r in [(w, r) for w in (1, 2) for r in res["raw"][name].get(f"campaign/{w}") or [{}]]:
                print(f"  {name:8s} {workers} worker(s): {r.get('status')}, {_fmt(r.get('runs_per_min'))} runs/min "
                      f"({_fmt(r.get('runs_per_min_in_campaign'))} from the first submission); fixed cost per run "
                      f"{_fmt(r.get('fixed_s_median'))} s = {_fmt(100 * (r.get('fixed_over_loop') or math.nan))} % of "
                      f"the flight ({_fmt(r.get('loop_s_median'))} s) [goal <= 10 %]; worker peak RSS "
                      f"{_fmt(r.get('peak_rss_mib_max'))} MiB; load before {r.get('load')}")
    res["table"] = rows
    res["accuracy"] = acc
    res["total_s"] = time.perf_counter() - t0
    print(f"total {res['total_s']:.1f} s")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(res, indent=2, default=str) + "\n")
        print(f"written {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
