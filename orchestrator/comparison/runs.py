"""The comparison's runs: one co-simulation per method through the master and the SSP archives, in worker processes."""
from __future__ import annotations

import concurrent.futures as cf
import math
import multiprocessing
import os
import tempfile
import time
import traceback
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Mapping, Optional, Sequence

from orchestrator.ssp.resolve import SSP_DIR

#: The plant's component name in the scenarios.
PLANT = "vehicle"

#: Repository root.
REPO_ROOT = Path(__file__).resolve().parents[2]


#: Scenario files (SSD, packed into .ssp archives with the built FMUs).
CLOSED_LOOP_SSD = SSP_DIR / "closed_loop.ssd"


OPEN_LOOP_SSD = SSP_DIR / "open_loop.ssd"


Progress = Callable[[str], None]


@dataclass(frozen=True)
class RunSpec:
    """One co-simulation of the comparison.

    Attributes
    ----------
    method : str
        ``zeroth``, ``first``, ``first_pulse``, ``first_pulse_body`` or ``shooting``.
    scenario : Path
        The ``.ssp`` archive (or ``.ssd``) to run.
    out_dir : Path
        The run folder (``trajectory.csv``, ``summary.json``).
    overrides : mapping component -> {variable: value}
        Applied after the scenario's parameter bindings.
    steps_stage1, steps_stage2 : int or None
        Communication steps per stage (None: the scenario's, 400 each).
    fmu_dirs : tuple of Path
        Where the FMUs of a bare ``.ssd`` are.
    """

    method: str
    scenario: Path
    out_dir: Path
    overrides: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    steps_stage1: Optional[int] = None
    steps_stage2: Optional[int] = None
    fmu_dirs: tuple[Path, ...] = ()


def run_scenario(scenario: Path, out_dir: Path, *, overrides: Mapping[str, Mapping[str, Any]] = {},  # noqa: B006
                 steps_stage1: Optional[int] = None, steps_stage2: Optional[int] = None,
                 fmu_dirs: Sequence[Path] = (), plot: bool = False) -> dict:
    """Run one scenario with the Gauss-Seidel master; return its summary (also in ``out_dir/summary.json``).

    This is what ``python -m orchestrator run`` does: read the ``.ssp``/``.ssd``
    (:func:`orchestrator.ssp.read_scenario`), then
    :func:`orchestrator.master.run_gauss_seidel`.

    Raises
    ------
    orchestrator.ssp.SSPError, orchestrator.master.MasterError
        If the run cannot start (a failure during the run is status ``failed``).
    """
    from orchestrator import master, ssp

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="compare_") as work:
        sc = master.load_scenario(Path(scenario), Path(work), list(fmu_dirs) or None)
        structure, mds, settings = sc.structure, sc.model_descriptions, sc.settings
        if steps_stage1 is not None:
            settings = replace(settings, steps_stage1=int(steps_stage1))
        if steps_stage2 is not None:
            settings = replace(settings, steps_stage2=int(steps_stage2))
        typed = ssp.check_overrides(structure, mds, overrides)  # as ``run --set`` does
        result = master.run_gauss_seidel(structure, mds, out_dir, settings=settings, overrides=typed, plot=plot)
    return result.summary()


def _run_spec(spec: RunSpec) -> tuple[str, dict, float]:
    """Worker entry: (method, summary, wall time s); exceptions become a failed summary."""
    t0 = time.perf_counter()
    try:
        summary = run_scenario(spec.scenario, spec.out_dir, overrides=spec.overrides,
                               steps_stage1=spec.steps_stage1, steps_stage2=spec.steps_stage2,
                               fmu_dirs=spec.fmu_dirs)
    except Exception as exc:  # noqa: BLE001 -- reported in the tables, never swallowed
        summary = {"status": "failed", "message": f"{type(exc).__name__}: {exc}",
                   "traceback": traceback.format_exc()}
    return spec.method, summary, time.perf_counter() - t0


def _default_jobs() -> int:
    return max(1, min(2, os.cpu_count() or 1))


def prepare_scenarios(build_dir: Path, progress: Progress = print) -> tuple[dict[str, Path], list[str]]:
    """Build missing/stale FMUs into ``build_dir`` and pack every ``ssp/*.ssd`` there.

    Returns
    -------
    (dict scenario stem -> .ssp archive, list of skip messages)
    """
    from orchestrator import build, ssp

    t0 = time.perf_counter()
    for script in build.present_scripts():
        r = build.build_fmu_result(script, build_dir)
        progress(f"  {'built' if r.rebuilt else 'up to date':10s} {r.fmu.name} ({r.wall_time_s:.1f} s)")
    written, skipped = ssp.pack_all(Path(build_dir), Path(build_dir), CLOSED_LOOP_SSD.parent)
    archives = {p.stem: p for p in written}
    progress(f"  packed {', '.join(p.name for p in written) or 'nothing'} ({time.perf_counter() - t0:.1f} s)")
    for line in skipped:
        progress(f"  {line}")
    return archives, skipped


def _num(x: Any) -> float:
    """float, or NaN for None / non-numbers (summary.json writes NaN as null)."""
    try:
        return math.nan if x is None else float(x)
    except (TypeError, ValueError):
        return math.nan


def run_all(specs: Sequence[RunSpec], jobs: int, progress: Progress, t_start: float) -> tuple[dict, dict]:
    """Run the specs with ``jobs`` worker processes (in this process if ``jobs`` is 1).

    Returns
    -------
    (summaries by method, run wall times by method, s)
    """
    summaries: dict[str, dict] = {}
    walls: dict[str, float] = {}

    def done(method: str, summary: dict, wall: float) -> None:
        summaries[method] = summary
        walls[method] = wall
        if summary.get("status") in ("ok", "missed_target"):
            what = (f"t_f = {_num(summary.get('final_time_s')):.2f} s, "
                    f"weight_f = {_num(summary.get('final_weight_lb')):,.0f} lb")
        else:
            what = f"FAILED: {summary.get('message', '')}"
        progress(f"[{time.perf_counter() - t_start:6.1f} s] run {method:17s} {what} ({wall:.1f} s)")

    if jobs <= 1 or len(specs) <= 1:
        for spec in specs:
            done(*_run_spec(spec))
        return summaries, walls
    ctx = multiprocessing.get_context("spawn")
    with cf.ProcessPoolExecutor(max_workers=min(jobs, len(specs)), mp_context=ctx) as pool:
        futures = {pool.submit(_run_spec, s): s.method for s in specs}
        for fut in cf.as_completed(futures):
            try:
                done(*fut.result())
            except Exception as exc:  # noqa: BLE001 -- a dead worker is a failed run, not a crash
                done(futures[fut], {"status": "failed",
                                    "message": f"worker failed: {type(exc).__name__}: {exc}"}, math.nan)
    return summaries, walls
