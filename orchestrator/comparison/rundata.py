"""Reading a recorded run (summary.json + trajectory.csv) into table rows and figure traces."""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Optional

import numpy as np

from orchestrator.comparison import tables as tb
from orchestrator.comparison.runs import PLANT, _num

#: Controller component names in the scenarios.
from orchestrator.comparison.case import GUIDANCE

OPENLOOP = "openloop"


@dataclass(frozen=True)
class RunData:
    """A recorded run: its summary and its CSV columns.

    Attributes
    ----------
    method : str
    run_dir : Path
    summary : dict
        ``summary.json``.
    header : tuple of str
        CSV column names (``time [s]``, ``component.variable [unit]``).
    data : ndarray, shape (rows, columns)
        CSV values (strings as NaN).
    """

    method: str
    run_dir: Path
    summary: Mapping[str, Any]
    header: tuple[str, ...]
    data: np.ndarray

    def find(self, variable: str, component: Optional[str] = None) -> Optional[int]:
        """Index of column ``component.variable [unit]`` (any component if None), or None."""
        for i, name in enumerate(self.header):
            base = name.rsplit(" [", 1)[0]
            comp, _, var = base.rpartition(".")
            if var == variable and (component is None or comp == component) and comp:
                return i
        return None

    def unit(self, index: int) -> str:
        """Unit of column ``index`` (the text in brackets)."""
        name = self.header[index]
        return name.rsplit(" [", 1)[1].rstrip("]") if " [" in name else ""

    @property
    def time_s(self) -> np.ndarray:
        """Communication points, s from lift-off."""
        return self.data[:, self.header.index("time [s]")]

    def column(self, variable: str, component: Optional[str] = None) -> Optional[np.ndarray]:
        """Values of a column, or None if absent."""
        i = self.find(variable, component)
        return None if i is None else self.data[:, i]


def load_run(run_dir: Path, method: str = "") -> RunData:
    """Read ``run_dir/summary.json`` and the CSV it names (or ``trajectory.csv``).

    Raises
    ------
    FileNotFoundError
        If the summary is missing.
    """
    from orchestrator.master.recorder import read_csv

    run_dir = Path(run_dir)
    summary = json.loads((run_dir / "summary.json").read_text())
    csv_path = run_dir / "trajectory.csv"
    if not csv_path.is_file() and summary.get("files", {}).get("csv"):
        csv_path = Path(summary["files"]["csv"])
    if csv_path.is_file():
        header, data = read_csv(csv_path)
    else:
        header, data = ["time [s]"], np.zeros((0, 1))
    return RunData(method, run_dir, summary, tuple(header), data)


def controller_update_time_s(run: RunData, component: str = GUIDANCE) -> float:
    """Sum of the controller's ``update_time_s`` output over the run, s (NaN if not recorded).

    Row k+1 holds the value computed in the step from row k (the first row is
    the value after initialisation), so rows 1.. are summed.
    """
    col = run.column("update_time_s", component)
    if col is None or col.size < 2:
        return math.nan
    vals = col[1:]
    return float(np.nansum(vals)) if np.any(np.isfinite(vals)) else math.nan


def method_result(run: RunData, compute_time_s: Optional[float] = None) -> tb.MethodResult:
    """The Table 7.1/7.2 row of one run, from its summary.json.

    Parameters
    ----------
    run : RunData
    compute_time_s : float, optional
        The method's compute time; default: the guidance's summed
        ``update_time_s`` if recorded, else the controllers' doStep time
        (``guidance_time_s`` of the summary).
    """
    s = run.summary
    err = s.get("terminal_error") or {}
    steps = s.get("steps") or {}
    n = int(sum(int(steps.get(k, 0) or 0) for k in ("stage1", "stage2", "extra")))
    if compute_time_s is None:
        compute_time_s = controller_update_time_s(run)
        if not math.isfinite(compute_time_s):
            compute_time_s = _num(s.get("guidance_time_s"))
    status = s.get("status", "missing")
    if status == "missed_target":  # a finished flight: the table shows its terminal errors (issue 15 verdict)
        status = "ok"
    if status != "ok":
        status = f"{status}: {s.get('message', '')}"
    return tb.MethodResult(
        method=run.method, t_f_s=_num(s.get("final_time_s")), weight_f_lb=_num(s.get("final_weight_lb")),
        gamma_err_deg=_num(err.get("gamma_deg")), h_err_ft=_num(err.get("h_ft")),
        V_err_ft_s=_num(err.get("V_ft_s")), compute_time_s=float(compute_time_s),
        n_updates=n if run.method != "shooting" else 0, wall_time_s=_num(s.get("wall_time_s")),
        status=status, run_dir=str(run.run_dir), controller_dostep_s=_num(s.get("guidance_time_s")))


def end_game(run: RunData, component: str = GUIDANCE) -> Optional[dict]:
    """The controller's last command: time it was computed at (s), its alpha (deg), the predicted time-to-go (s).

    None if the run has no such columns. Row k+1 holds the command computed at t_k.
    """
    a, tf = run.column("alpha_deg", component), run.column("t_f_pred_s", component)
    if a is None or tf is None or a.size < 2:
        return None
    t = run.time_s
    return {"t_s": float(t[-2]), "alpha_deg": float(a[-1]), "time_to_go_s": float(tf[-1] - t[-2]),
            "previous_alpha_deg": float(a[-2]) if a.size > 2 else math.nan}


def _held(run: RunData, variable: str, component: Optional[str]) -> Optional[tuple[np.ndarray, np.ndarray]]:
    """A controller output against the time it was computed at (row k+1's value belongs to t_k)."""
    col = run.column(variable, component)
    if col is None or col.size < 2:
        return None
    return run.time_s[:-1], col[1:]


def run_traces(run: RunData) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Quantities of :data:`orchestrator.comparison.figures.QUANTITIES` recorded in a run, ``key -> (t_s, values)``.

    Plant outputs are plotted at their communication points; controller
    outputs (alpha, theta_p, multipliers) at the time they were computed for.
    theta_p of a controller that does not output it is gamma + alpha (the
    thrust direction above the local horizon).
    """
    t = run.time_s
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for key in ("h_ft", "V_ft_s", "gamma_deg", "q_lbf_ft2"):
        col = run.column(key, PLANT)
        if col is not None:
            out[key] = (t, col)
    ctrl = None
    for comp in (GUIDANCE, OPENLOOP):
        if run.find("alpha_deg", comp) is not None:
            ctrl = comp
            break
    if ctrl is not None:
        out["alpha_deg"] = _held(run, "alpha_deg", ctrl)
        theta = _held(run, "theta_p_deg", ctrl)
        if theta is None and "gamma_deg" in out:
            ta, a = out["alpha_deg"]
            theta = (ta, out["gamma_deg"][1][:-1] + a)
        if theta is not None:
            out["theta_p_deg"] = theta
        for lam in ("lambda_V", "lambda_gamma"):
            tr = _held(run, lam, ctrl)
            if tr is not None:
                out[lam] = tr
    return {k: v for k, v in out.items() if v is not None}
