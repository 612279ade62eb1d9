"""Shared fixtures: FMUs built once per test session, an fmpy driver, the vehicle reference.

Fixtures
--------
built_fmus (session)
    :class:`BuiltFMUs`, a dict ``model identifier -> Path`` (``"Vehicle"``,
    ``"Guidance"``, ``"OpenLoop"``) of the FMUs whose scripts exist, built by
    :func:`orchestrator.build.build_all`'s rules into a session temporary
    folder (so the run works from a clean clone). A script that fails to build
    does not stop the others: ``built_fmus.errors`` maps its script to the
    error, and ``built_fmus["X"]`` for a failed or missing FMU fails the test
    with that error.
packed_scenarios (session)
    ``(packed, skipped)`` of ``orchestrator.ssp.pack_all`` into the ``built_fmus`` folder, once.
fmu_instance
    A factory ``fmu_instance(path, name="instance") -> FmuInstance`` whose
    instances are freed at the end of the test.

vehicle_reference (session)
    :class:`VehicleReference`: the report's initial state, a piecewise-constant
    alpha schedule on a communication grid through 150 s and 300 s (with a
    step straddling staging at 153.54 s), and the plant integrated on it by
    ``scipy.integrate.solve_ivp`` (DOP853, rtol 1e-11), independent of the
    RK4 code under test.

closed_loop_flights (session)
    :class:`Flights`: ``closed_loop_flights[order]``, the in-process closed loop of a guidance
    order (``benchmarks.bench_first_order.fly``, 400 steps per stage), flown once per session and
    shared by the modules that check it (its law a :class:`RecordingLaw`).
unconstrained, touch (session)
    The shooting optimum of ``ShootingProblem()`` (through the session's open-loop cache) and the
    q-limited one.

Helpers (import from ``tests.conftest``)
----------------------------------------
FmuInstance
    The master's FMU instance layer (``orchestrator.master.instance.FmuComponent``)
    by variable name, capturing its log messages (``.messages``: list of (status,
    category, text)).
ivp_reference
    The solve_ivp reference of the plant on any grid and alpha schedule.
"""
from __future__ import annotations

import math
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Optional

import os

import numpy as np
import pytest

# No pinning of the ``fmus`` package is needed before an FMU is instantiated: every built FMU
# runs its own copy of the code under names tagged by its content (orchestrator/build.py,
# fmus/common/host.py), whatever this process has imported.
from orchestrator import build
from orchestrator.master.instance import FmuComponent


# The optional compiled guidance kernel (fmus/guidance/kernels.py, the [fast] extra) is off in the test
# processes and the runs they start (the numpy path is the reference; each process that used the kernel
# would pay numba's import and start-up, about 1 s), except where tests/test_kernels.py switches it on.
# ALS_GUIDANCE_JIT=1 python -m pytest runs every test with the kernel.
os.environ.setdefault("ALS_GUIDANCE_JIT", "0")


# Property-based tests: random exploration on developers' machines, the same
# examples on every CI run (CI=true), so that a landing never depends on luck.
from hypothesis import settings as _hypothesis_settings  # noqa: E402

_hypothesis_settings.register_profile("ci", derandomize=True, database=None)
if os.environ.get("CI", "").lower() in ("1", "true", "yes"):
    _hypothesis_settings.load_profile("ci")


# ----------------------------------------------------------------------
# FMUs built once per session

class BuiltFMUs(dict):
    """``model identifier -> FMU path``; ``errors``: ``script -> build error``."""

    def __init__(self, fmus: Mapping[str, Path], errors: Mapping[Path, Exception]):
        super().__init__(fmus)
        self.errors = dict(errors)

    def __missing__(self, key: str) -> Path:
        if self.errors:
            details = "\n".join(f"{s}: {e}" for s, e in self.errors.items())
            pytest.fail(f"FMU {key!r} is not available; build errors:\n{details}")
        pytest.fail(f"FMU {key!r} is not available (its script does not exist); built: {sorted(self)}")


@pytest.fixture(scope="session")
def built_fmus(tmp_path_factory: pytest.TempPathFactory) -> BuiltFMUs:
    """Every FMU whose script exists, built once into a session temporary folder."""
    out = tmp_path_factory.mktemp("fmus")
    fmus: dict[str, Path] = {}
    errors: dict[Path, Exception] = {}
    for script in build.present_scripts():
        try:
            fmu = build.build_fmu(script, out)
        except build.BuildError as exc:
            errors[script] = exc
            continue
        fmus[fmu.stem] = fmu
    return BuiltFMUs(fmus, errors)


@pytest.fixture(scope="session")
def packed_scenarios(built_fmus: BuiltFMUs) -> tuple[list[Path], list[str]]:
    """``ssp.pack_all`` of the session's FMU folder, once: (the .ssp archives beside the FMUs, what was skipped)."""
    from orchestrator import ssp

    return ssp.pack_all(built_fmus["Vehicle"].parent)


# ----------------------------------------------------------------------
# Driving an FMU with fmpy

#: instance name -> log messages, shared by every FmuInstance of the test session
#: (test-side state only; the FMUs themselves keep none).
_LOG_SINK: dict[str, list[tuple[int, str, str]]] = {}


class FmuInstance(FmuComponent):
    """One co-simulation instance of an FMU: the master's instance layer
    (:class:`orchestrator.master.instance.FmuComponent`) with a test-friendly surface.

    Parameters
    ----------
    path : Path
        The FMU file.
    instance_name : str, optional
        The instance name passed to ``fmi2Instantiate``.
    unzipdir : Path, optional
        Where to extract the FMU (default: a temporary folder removed by :meth:`free`).
    logging_on : bool, optional
        ``loggingOn`` of ``fmi2Instantiate``.

    Attributes
    ----------
    messages : list of (int, str, str)
        Log messages (fmi2Status, category, message) received from the FMU, routed by
        instance name through a sink shared by all FmuInstances (pythonfmu 0.7.0
        delivers every instance's messages to the logger of the instance created last).
    model_description
        fmpy's model description.
    fmu
        fmpy's ``FMU2Slave``.
    """

    def __init__(self, path: Path, instance_name: str = "instance", unzipdir: Optional[Path] = None,
                 logging_on: bool = True) -> None:
        from fmpy import read_model_description

        self.path = Path(path)
        self.model_description = read_model_description(str(self.path))
        self._own_dir = unzipdir is None
        work = Path(tempfile.mkdtemp(prefix="fmu_instance_")) if unzipdir is None else Path(unzipdir)
        self._work = work
        _LOG_SINK[instance_name] = []
        super().__init__(instance_name, self.path, self.model_description, work, _LOG_SINK, logging_on=logging_on)
        self.instance_name = instance_name
        self.unzipdir = self.unzip_dir
        self.fmu = self.slave

    # -- values by name ------------------------------------------------
    def set(self, **values: Any) -> None:  # type: ignore[override]
        """Set variables by name (Real, Integer, Boolean or String, by their declared type)."""
        for name, value in values.items():
            if name not in self.variables:
                raise KeyError(f"{self.path.name} has no variable {name!r}")
            FmuComponent.set(self, name, value)

    def get(self, name: str) -> Any:
        """One variable's value by name."""
        if name not in self.variables:
            raise KeyError(f"{self.path.name} has no variable {name!r}")
        return FmuComponent.get(self, name)

    def get_many(self, names: Iterable[str]) -> dict[str, Any]:
        """Several variables by name."""
        return {n: self.get(n) for n in names}

    # -- life cycle ----------------------------------------------------
    def initialize(self, start_time: float, parameters: Optional[Mapping[str, Any]] = None,
                   stop_time: Optional[float] = None) -> None:
        """setupExperiment, set ``parameters``, enter and exit initialization mode."""
        self.fmu.setupExperiment(startTime=start_time, stopTime=stop_time)
        if parameters:
            self.set(**parameters)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def free(self) -> None:
        """Terminate (if possible) and free the instance, remove its temporary folder."""
        if self._freed:
            return
        super().free()
        if self._own_dir:
            shutil.rmtree(self._work, ignore_errors=True)

    def __enter__(self) -> "FmuInstance":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.free()


@pytest.fixture
def fmu_instance() -> Iterable[Callable[..., FmuInstance]]:
    """Factory of :class:`FmuInstance` objects freed at the end of the test."""
    made: list[FmuInstance] = []

    def make(path: Path, name: str = "instance", **kw: Any) -> FmuInstance:
        inst = FmuInstance(path, name, **kw)
        made.append(inst)
        return inst

    yield make
    for inst in reversed(made):
        inst.free()



# ----------------------------------------------------------------------
# Independent reference of the plant: solve_ivp (DOP853) on a piecewise-constant alpha

#: The report's initial state at t0 = 35 s (chapter 7, ERRATA.md items 1-2).
T0_S, H0_FT, V0_FT_S, GAMMA0_DEG, THETA0_DEG, WEIGHT0_LB = 35.0, 9406.0, 660.0, 58.0, -79.0, 3021107.44


def ivp_reference(y0: np.ndarray, grid: np.ndarray, alphas_rad: np.ndarray, data,
                  cutoff_velocity_ft_s: float = math.inf, cutoff_time_s: float = math.inf,
                  rtol: float = 1e-11, atol: float = 1e-12) -> tuple[np.ndarray, float]:
    """The plant integrated by ``solve_ivp`` (DOP853) step by step with alpha held.

    Parameters
    ----------
    y0 : ndarray, shape (5,)
        (h ft, V ft/s, gamma rad, theta rad, m slug) at ``grid[0]`` (burning;
        stage 1 if ``grid[0] < data.t_stage_s``).
    grid : ndarray, shape (n + 1,)
        Communication points, s.
    alphas_rad : ndarray, shape (n,)
        Angle of attack over each step, rad.
    data : VehicleData
        Vehicle data.
    cutoff_velocity_ft_s, cutoff_time_s : float
        Engine cut-off on velocity (a terminal solve_ivp event, then a coast)
        and at a fixed time (a split), as the plant does.

    Returns
    -------
    states : ndarray, shape (n + 1, 5)
        The state at every grid point.
    t_cut : float
        Time of the engine cut-off, s (nan if none).
    """
    from scipy.integrate import solve_ivp

    from fmus.vehicle import model

    def rhs(t, y, alpha, n, burning):  # Eqs. (3.1)-(3.3), (3.5), (3.7)
        return np.array(model.equations_of_motion(y[0], y[1], y[2], y[4], alpha, n, data, burning))

    def v_event(t, y, *args):
        return y[1] - cutoff_velocity_ft_s
    v_event.terminal = True
    v_event.direction = 1

    y = np.array(y0, dtype=float)
    stage = 1 if grid[0] < data.t_stage_s else 2
    burning = True
    t_cut = math.nan
    out = [y.copy()]
    for a, b, alpha in zip(grid[:-1], grid[1:], alphas_rad):
        cuts = {a, b}
        if stage == 1 and a < data.t_stage_s < b:
            cuts.add(data.t_stage_s)
        if burning and a < cutoff_time_s < b:
            cuts.add(cutoff_time_s)
        cuts = sorted(cuts)
        for p, q in zip(cuts[:-1], cuts[1:]):
            events = v_event if burning and math.isfinite(cutoff_velocity_ft_s) else None
            r = solve_ivp(rhs, (p, q), y, method="DOP853", rtol=rtol, atol=atol, events=events,
                          args=(alpha, data.engines(stage), 1.0 if burning else 0.0))
            assert r.success, r.message
            y = r.y[:, -1]
            if r.status == 1:  # velocity cut-off, then coast
                t_cut = float(r.t_events[0][0])
                y = r.y_events[0][0]
                burning = False
                r = solve_ivp(rhs, (t_cut, q), y, method="DOP853", rtol=rtol, atol=atol,
                              args=(alpha, data.engines(stage), 0.0))
                assert r.success, r.message
                y = r.y[:, -1]
            if stage == 1 and q == data.t_stage_s:
                stage = 2
                y = y.copy()
                y[4] -= data.staging_drop_mass_slug
            if burning and q == cutoff_time_s:
                burning = False
                t_cut = q
        out.append(np.array(y, dtype=float))
    return np.array(out), t_cut


def alpha_schedule_deg(t_s: np.ndarray) -> np.ndarray:
    """A test schedule of alpha, deg: a slow ramp (lofts the climb) plus a ripple that varies per step."""
    t = np.asarray(t_s, dtype=float)
    return 6.0 - 3.0 * (t - 35.0) / 300.0 + 0.5 * np.sin(t / 7.0)


@dataclass(frozen=True)
class VehicleReference:
    """The solve_ivp reference on the test grid (see :func:`vehicle_reference`).

    Attributes
    ----------
    grid : ndarray
        Communication points, s: 383 steps of 0.300 s from 35 to 150 s, then
        277 steps of 0.542 s to 300 s (the step 153.25 -> 153.79 s straddles
        staging at 153.54 s).
    alphas_deg : ndarray
        alpha over each step, deg (:func:`alpha_schedule_deg` at the step start).
    states : ndarray, shape (len(grid), 5)
        Reference states (h ft, V ft/s, gamma rad, theta rad, m slug).
    i150, i300 : int
        Grid indices of t = 150 s and t = 300 s.
    """

    grid: np.ndarray
    alphas_deg: np.ndarray
    states: np.ndarray
    i150: int
    i300: int
    y0: np.ndarray


@pytest.fixture(scope="session")
def vehicle_reference() -> VehicleReference:
    """The report's initial state flown on the test schedule, integrated by solve_ivp."""
    from fmus.vehicle import model

    data = model.VehicleData()
    grid = np.concatenate([np.linspace(35.0, 150.0, 384), np.linspace(150.0, 300.0, 278)[1:]])
    alphas = alpha_schedule_deg(grid[:-1])
    y0 = np.array([H0_FT, V0_FT_S, math.radians(GAMMA0_DEG), math.radians(THETA0_DEG),
                   model.mass_from_weight_slug(WEIGHT0_LB, data)])
    states, _ = ivp_reference(y0, grid, np.radians(alphas), data)
    i150, i300 = 383, len(grid) - 1
    assert grid[i150] == 150.0 and grid[i300] == 300.0
    return VehicleReference(grid, alphas, states, i150, i300, y0)


@pytest.fixture(scope="session")
def built_fmus3(tmp_path_factory: pytest.TempPathFactory) -> BuiltFMUs:
    """The FMI 3.0 FMUs (pythonfmu3), built once into a session temporary folder (``fmi3/``)."""
    out = tmp_path_factory.mktemp("fmus3")
    fmus: dict[str, Path] = {}
    errors: dict[Path, Exception] = {}
    for script in [build.REPO_ROOT / s for s in build.FMU3_SCRIPTS]:
        try:
            fmu = build.build_fmu3_result(script, out / build.FMI3_SUBDIR).fmu
        except build.BuildError as exc:
            errors[script] = exc
            continue
        fmus[fmu.stem] = fmu
    return BuiltFMUs(fmus, errors)
# ----------------------------------------------------------------------
# The q-limited optimum (Appendix C), solved once per session for every module that needs it

#: The dynamic-pressure limit of ssp/q_limit.ssv, lbf/ft^2 (binding on the unconstrained optimum).
Q_MAX_LBF_FT2 = 750.0


@pytest.fixture(scope="session")
def unconstrained(tmp_path_factory):
    """The default case's unconstrained shooting optimum (through the session's openloop cache)."""
    from fmus.openloop.io import load_or_solve
    from fmus.openloop.shooting import ShootingProblem

    res, _ = load_or_solve(ShootingProblem(), tmp_path_factory.getbasetemp() / "openloop_cache")
    assert res.success, res.message
    return res


@pytest.fixture(scope="session")
def touch(unconstrained):
    """The default case's optimum under q <= 750 lbf/ft^2 (one touch point)."""
    from fmus.openloop.constrained import STATUS_OK, solve_q_limited

    r = solve_q_limited(unconstrained.problem, Q_MAX_LBF_FT2, unconstrained=unconstrained)
    assert r.status == STATUS_OK, r.message
    return r


# ----------------------------------------------------------------------
# In-process closed loops (Table 7.1), flown once per session for every module that needs them

class RecordingLaw:
    """A GuidanceLaw that records, at every update, ``(t s, t_f_pred s, eps P1 s, t_f0 s)``: the
    zeroth-order final time of the solution whose P1 the first-order correction computed (NaN when
    the update did not converge or has no first-order result). The commands are the law's own."""

    def __init__(self, order: str) -> None:
        from fmus.guidance.law import GuidanceLaw

        self.law = GuidanceLaw(order)
        self.rows: list[tuple[float, float, float, float]] = []

    def update(self, t, h, V, g, m, stage=None):
        out = self.law.update(t, h, V, g, m, stage=stage)
        r = getattr(self.law.strategy, "last_first_order", None)
        ok = out.status_name == "converged" and r is not None
        self.rows.append((t, out.t_f_pred_s, r.P1_s if ok else math.nan, r.t_f0_s if ok else math.nan))
        return out


class Flights:
    """``flights[order]``: :func:`benchmarks.bench_first_order.fly` of ``order`` (400 steps per stage from the
    chapter-7 initial state, the law a :class:`RecordingLaw`), flown on first use and kept for the session;
    ``flights.recording(order)`` is its law. ``flights.put(order, flight)`` stores a flight flown elsewhere
    (a worker process)."""

    def __init__(self) -> None:
        self._flights: dict[str, Any] = {}
        self._laws: dict[str, RecordingLaw] = {}

    def __getitem__(self, order: str):
        if order not in self._flights:
            from benchmarks.bench_first_order import fly

            self._laws[order] = RecordingLaw(order)
            self._flights[order] = fly(order, law=self._laws[order])
        return self._flights[order]

    def __contains__(self, order: str) -> bool:
        return order in self._flights

    def put(self, order: str, flight) -> None:
        self._flights.setdefault(order, flight)

    def recording(self, order: str) -> RecordingLaw:
        self[order]
        if order not in self._laws:
            raise KeyError(f"the flight of {order!r} was flown elsewhere: no recording")
        return self._laws[order]


@pytest.fixture(scope="session")
def closed_loop_flights() -> Flights:
    """The in-process closed loops of the guidance orders, each flown once per session (tests/test_first_order.py,
    tests/test_chapter8_law.py: the same flights of ``first`` and ``first_pulse``)."""
    return Flights()


@pytest.fixture(scope="session")
def due_east_zeroth_3d():
    """The in-process 3-D closed loop (fmus.guidance.simulate_3d.fly_3d, 400 steps per stage) of the zeroth-order
    law from 28.5 deg N, 80.6 deg W due east into i = 28.5 deg over the rotating Earth (ssp/closed_loop_3d.ssd's
    case), flown once per session (tests/test_law_3d.py, tests/test_guidance_fmu3d.py)."""
    from fmus.guidance.bvp_3d import Targets3D
    from fmus.guidance.law_3d import GuidanceLaw3D
    from fmus.guidance.simulate_3d import fly_3d
    from fmus.vehicle import integrate3d, model3d
    from fmus.vehicle.model import VehicleData

    d, w = VehicleData(), model3d.EARTH_RATE_RAD_S
    law = GuidanceLaw3D("zeroth", Targets3D(inclination_rad=math.radians(28.5)), d, w)
    start = integrate3d.initial_state(35.0, 9406.0, math.radians(28.5), math.radians(-80.6), 660.0,
                                      math.radians(58.0), math.radians(90.0), 3021107.44 / d.g_s_ft_s2, d)
    return fly_3d(law, start, d, w)


#: Skip a test of the compiled kernels where numba (the ``[fast]`` extra) is not installed (tests/test_kernels*.py).
needs_numba = pytest.mark.skipif(__import__("importlib.util").util.find_spec("numba") is None,
                                 reason="numba (the [fast] extra) not installed")


@pytest.fixture(scope="session")
def vacuum_bvp_states():
    """Vacuum zeroth-order BVP solutions from the chapter-7 state at 35 s (``"stage1"``) and from the states
    its path reaches at 150 s (``"near_staging"``, 3.5 s before staging) and 250 s (``"stage2"``): the
    states at which the compiled kernels are checked against the numpy paths (test_kernels*.py)."""
    from fmus.guidance import bvp
    from fmus.vehicle.model import VehicleData

    d, targets = VehicleData(), bvp.Targets()
    first = bvp.solve(bvp.BVPState(t0_s=35.0, h0_ft=9406.0, V0_ft_s=660.0, gamma0_rad=math.radians(58.0),
                                   m0_slug=3021107.44 / d.g_s_ft_s2), targets, d)
    assert first.converged, first.message
    out = {"stage1": first}
    for name, t in (("near_staging", 150.0), ("stage2", 250.0)):
        s = first.evaluate(np.array([t]))
        r = bvp.solve(bvp.BVPState(t0_s=t, h0_ft=float(s.h_ft[0]), V0_ft_s=float(s.V_ft_s[0]),
                                   gamma0_rad=float(s.gamma_rad[0]), m0_slug=float(s.m_slug[0])),
                      targets, d, guess=first)
        assert r.converged, r.message
        out[name] = r
    return out


# ----------------------------------------------------------------------
# Parallel runs: pytest-xdist (the README's and .ci/run's ``python -m pytest -q -n 2``)
#
# A worker is a process of its own, with its own session fixtures and its own basetemp (every fixture
# above writes under tmp_path_factory), so each file runs whole in one worker: its module fixtures and
# the session fixtures it alone uses (test_compare's real_compare, test_host_isolation's installed
# python, test_shooting3d's 3-D optimum) are made once, as in a serial run. Files that share an
# expensive session fixture go to the same worker (one group); the longest files are sent first.
# Every test runs, unchanged, whatever the order; ``python -m pytest -q`` (no -n) runs them serially.

#: Test files run by one worker because they share an expensive session fixture.
XDIST_GROUPS = {
    "test_first_order.py": "closed_loop_flights",  # the 400-step first / first_pulse flights
    "test_chapter8_law.py": "closed_loop_flights",
    "test_law_3d.py": "due_east_zeroth_3d",  # the 3-D zeroth-order flight
    "test_guidance_fmu3d.py": "due_east_zeroth_3d",
    "test_constrained.py": "touch",  # the q-limited optimum (about 4 s of CPU)
    "test_qlimit.py": "touch",
    "test_compare_qlimit.py": "touch",
    "test_campaign_prefix.py": "touch",
}

#: Rough cost of the longest files (or groups), s: the sums of their --durations in a run with -n 2 on the
#: 2-core machine shared with other work (so inflated; only the ratios matter). The files are handed to the
#: workers in this order, longest first, so that no long file starts last while the other worker idles; a
#: file not listed counts 0 (then pytest's order). Only the order depends on these numbers, never what runs.
XDIST_COST_S = {
    "test_fmi3.py": 209, "test_host_isolation.py": 150, "touch": 115, "test_kernels_ch8.py": 70,
    "due_east_zeroth_3d": 72, "test_faults.py": 66, "test_shooting3d.py": 62, "test_kernels.py": 60,
    "test_direct.py": 57, "test_kernels_law.py": 50, "test_compare.py": 49, "test_fmu_state.py": 49, "test_campaign_reuse.py": 42,
    "closed_loop_flights": 38, "test_build.py": 37, "test_campaign.py": 37, "test_table_7_1_3d.py": 35,
    "test_openloop_fmu.py": 23, "test_chapter8.py": 21, "test_cli.py": 18, "test_openloop_fmu3d.py": 16,
}


def xdist_scope(nodeid: str) -> str:
    """The unit of work of a parallel run that a test belongs to: its file's group, or its file."""
    path = nodeid.split("::", 1)[0]
    return XDIST_GROUPS.get(Path(path).name, path)


def _xdist_cost(scope: str) -> float:
    return XDIST_COST_S.get(Path(scope).name, 0.0)


def pytest_collection_modifyitems(config: pytest.Config, items: list) -> None:
    """In an xdist worker: the items by unit of work, the longest units first (every worker sorts the same
    collection the same way, as xdist requires). A serial run keeps pytest's order."""
    if hasattr(config, "workerinput"):
        items.sort(key=lambda item: -_xdist_cost(xdist_scope(item.nodeid)))  # stable: files keep their order


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_make_scheduler(config: pytest.Config, log):
    """``-n N`` (``--dist load``, the default) or ``--dist loadfile``: whole files (and the groups above) per
    worker, in the order of :func:`pytest_collection_modifyitems`; the other ``--dist`` modes are xdist's."""
    if config.getvalue("dist") not in ("load", "loadfile"):
        return None
    from xdist.scheduler import LoadScopeScheduling

    class FileGroupScheduling(LoadScopeScheduling):
        def _split_scope(self, nodeid: str) -> str:
            return xdist_scope(nodeid)

    config.option.loadscopereorder = False  # keep the longest-first order (xdist would sort by test count)
    return FileGroupScheduling(config, log)
