"""Schedules: where the communication points of a run are (pure Python, no FMU).

A schedule answers one question: from ``t`` (and what the FMUs said), where is
the next communication point? The master (:mod:`orchestrator.master.run`), the
in-process closed loops of the benchmarks and the tests all ask the same
objects, so a schedule exists once.

:class:`StagedAscentSchedule`
    The report's schedule (DESIGN.md, chapter 7): stage 1 from t_0 to the
    staging time in ``steps_stage1`` equal steps, the last exactly on the
    staging time (none when t_0 is at or after staging); stage 2 in
    ``steps_stage2`` steps, each ``(t_f_pred - t_k) / (steps left)``; then,
    while the engine still burns (or once the prediction no longer lies
    ahead), at most ``max_extra_steps`` steps of the last step size.
:class:`FixedStepSchedule`
    A constant step from t_0 to the first point at or after a stop time.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional

#: Stage 2 step sizes at or below this are treated as "the prediction is not ahead", s.
MIN_STEP_S = 1e-9


class ScheduleError(Exception):
    """The schedule cannot give a next step.

    Attributes
    ----------
    kind : str
        ``"configuration"`` (the first stage-2 step cannot be sized, no step was
        taken) or ``"no-cutoff"`` (planned and extra steps exhausted).
    role : str
        ``"controller"`` (its prediction is at fault) or ``"plant"``.
    """

    def __init__(self, kind: str, role: str, message: str) -> None:
        self.kind = kind
        self.role = role
        super().__init__(message)


@dataclass(frozen=True)
class Step:
    """One communication step: to ``t_next_s`` by ``dt_s`` (s), in ``phase`` (stage1, stage2, extra)."""

    t_next_s: float
    dt_s: float
    phase: str


def stage1_times(t0_s: float, t_stage_s: float, n: int) -> list[float]:
    """Communication points t_1..t_n of stage 1: equal steps, the last exactly on ``t_stage_s``."""
    if t0_s >= t_stage_s:
        return []
    return [t_stage_s if k == n else t0_s + k * (t_stage_s - t0_s) / n for k in range(1, n + 1)]


def stage2_step(t_f_pred_s: float, t_s: float, steps_left: int) -> float:
    """dt_k = (t_f_pred - t_k) / (steps left), s (may be <= 0 or NaN: the caller checks)."""
    return (t_f_pred_s - t_s) / steps_left


@dataclass
class StagedAscentSchedule:
    """The staged-ascent schedule (module docstring); ask :meth:`next_step` once per step.

    Parameters
    ----------
    t0_s, t_stage_s : float
        Start and staging times, s.
    steps_stage1, steps_stage2, max_extra_steps : int
        Planned steps per stage, and extra steps allowed after them.
    prediction_label : str
        How messages name the predicted cut-off (e.g. ``guidance.t_f_pred_s``).

    Attributes
    ----------
    steps : dict
        Steps handed out per phase (``stage1``, ``stage2``, ``extra``).
    notes : list of str
        What the schedule decided that a reader should know (a prediction not ahead).
    """

    t0_s: float
    t_stage_s: float
    steps_stage1: int = 400
    steps_stage2: int = 400
    max_extra_steps: int = 50
    prediction_label: str = "t_f_pred_s"
    steps: dict = field(default_factory=lambda: {"stage1": 0, "stage2": 0, "extra": 0})
    notes: list = field(default_factory=list)
    last_dt_s: float = math.nan
    _stage1: list = field(default_factory=list, repr=False)
    _phase: str = "stage1"

    def __post_init__(self) -> None:
        self._stage1 = stage1_times(self.t0_s, self.t_stage_s, self.steps_stage1)
        if not self._stage1:
            self._phase = "stage2"

    @property
    def phase(self) -> str:
        """The phase of the next step: ``stage1``, ``stage2`` or ``extra``."""
        return self._phase

    def next_step(self, t_s: float, t_f_pred_s: Optional[float] = None) -> Step:
        """The step from ``t_s``; ``t_f_pred_s`` is the latest predicted cut-off, s (stage 2 only).

        Raises
        ------
        ScheduleError
            If the first stage-2 step cannot be sized, or the steps are exhausted.
        """
        if self._phase == "stage1":
            k = self.steps["stage1"]
            t_next = self._stage1[k]
            self.steps["stage1"] = k + 1
            if k + 1 == len(self._stage1):
                self._phase = "stage2"
            return self._take(t_next, t_next - t_s, "stage1")
        if self._phase == "stage2":
            j = self.steps["stage2"]
            if j < self.steps_stage2:
                left = self.steps_stage2 - j
                tf = math.nan if t_f_pred_s is None else t_f_pred_s
                dt = stage2_step(tf, t_s, left)
                if math.isfinite(dt) and dt > MIN_STEP_S:
                    self.steps["stage2"] = j + 1
                    return self._take(t_s + dt, dt, "stage2")
                if not math.isfinite(self.last_dt_s):
                    raise ScheduleError("configuration", "controller", f"cannot size the first stage-2 step: "
                                        f"{self.prediction_label} = {tf!r} s is not after t = {t_s!r} s")
                self.notes.append(f"stage-2 step {j + 1}: {self.prediction_label} = {tf!r} s is not "
                                  f"after t = {t_s!r} s with {left} steps left; continuing with the last "
                                  f"step size {self.last_dt_s!r} s")
            self._phase = "extra"
        if not math.isfinite(self.last_dt_s):
            raise ScheduleError("configuration", "plant", "no step was taken")
        if self.steps["extra"] >= self.max_extra_steps:
            raise ScheduleError("no-cutoff", "plant", f"the engine still burns at t = {t_s!r} s after "
                                f"{self.steps['stage1']} + {self.steps['stage2']} planned and "
                                f"{self.steps['extra']} extra steps (maxExtraSteps = {self.max_extra_steps})")
        self.steps["extra"] += 1
        return self._take(t_s + self.last_dt_s, self.last_dt_s, "extra")

    def _take(self, t_next: float, dt: float, phase: str) -> Step:
        self.last_dt_s = dt
        return Step(t_next, dt, phase)


def jacobi_times(t0_s: float, step_s: float, stop_s: float) -> list[float]:
    """Communication points t_1, t_2, ... = t0 + k step up to the first one >= ``stop_s``."""
    n = int(math.ceil((stop_s - t0_s) / step_s - 1e-12))
    return [t0_s + k * step_s for k in range(1, max(n, 0) + 1)]


def fixed_times(t0_s: float, step_s: float, stop_s: float) -> list[float]:
    """Communication points t_k = t0 + k step, the last one clipped to ``stop_s`` (fmpy's grid).

    As ``fmpy.simulate_fmu`` does for co-simulation: stop when t_k is at ``stop_s`` (within
    ``math.isclose``), and a point beyond ``stop_s`` becomes ``stop_s``.
    """
    out: list[float] = []
    t = t0_s
    k = 0
    while not (t > stop_s or math.isclose(t, stop_s)):
        k += 1
        t = t0_s + k * step_s
        if t > stop_s and not math.isclose(t, stop_s):
            t = stop_s
        out.append(t)
    return out


@dataclass
class FixedStepSchedule:
    """A constant step ``step_s`` from ``t0_s`` to ``stop_s`` (s).

    ``clip_to_stop`` (default): the grid of :func:`fixed_times`, ending on ``stop_s``; else that
    of :func:`jacobi_times`, ending at the first point at or after ``stop_s``.
    """

    t0_s: float
    step_s: float
    stop_s: float
    clip_to_stop: bool = True
    steps: int = 0
    _times: list = field(default_factory=list, repr=False)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.step_s) and self.step_s > 0.0):
            raise ValueError(f"step_size_s = {self.step_s!r}: expected > 0")
        grid = fixed_times if self.clip_to_stop else jacobi_times
        self._times = grid(self.t0_s, self.step_s, self.stop_s)

    @property
    def done(self) -> bool:
        """True when the stop time is reached."""
        return self.steps >= len(self._times)

    def next_step(self, t_s: float, t_f_pred_s: Optional[float] = None) -> Step:  # noqa: ARG002 (same interface)
        """The step from ``t_s`` to the next grid point.

        Raises
        ------
        ScheduleError
            ``no-cutoff`` past the stop time.
        """
        if self.done:
            raise ScheduleError("no-cutoff", "plant", f"stop time {self.stop_s!r} s reached")
        t_next = self._times[self.steps]
        self.steps += 1
        return Step(t_next, t_next - t_s, "fixed")
