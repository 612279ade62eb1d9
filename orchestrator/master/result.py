"""The outcome of a run (summary.json) and the pieces every master fills it with."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping, Optional

from orchestrator.master import recorder as rec
from orchestrator.master.settings import MasterSettings
from orchestrator.ssp import SystemStructure

if TYPE_CHECKING:
    from orchestrator.master.session import Session


@dataclass
class RunResult:
    """Outcome of one run (the content of summary.json, see :meth:`summary`).

    Attributes
    ----------
    status : str
        ``"ok"`` (the engine cut off) or ``"failed"``.
    message : str
        What happened, one line.
    final_time_s, final_weight_lb : float
        At the cut-off (NaN if the run failed before it).
    terminal_error : dict
        ``{h_ft, V_ft_s, gamma_deg}``: plant value at the cut-off minus the
        controller's target (None where no target is known).
    terminal_state : dict
        The plant's h, V, gamma at the cut-off.
    terminal_state_source : str
        ``"plant cut-off-state outputs"`` or ``"end of the cut-off step ..."``.
    coast_after_cutoff_s : float
        End of the cut-off step minus the cut-off time, s.
    steps : dict
        ``stage1``, ``stage2``, ``extra`` communication steps done.
    rows : int
        CSV data rows (communication points, t_0 included).
    wall_time_s, guidance_time_s, plant_time_s : float
        Wall time of the run, in the controllers' doStep, in the plant's doStep, s.
    setup_time_s, loop_time_s : float
        Wall time to the first recorded point (reading hashes, unpacking,
        instantiation, initialization) and of the stepping loop, s.
    failure : dict or None
        ``component``, ``variable``, ``time_s``, ``kind``, ``message`` of a failure.
    """

    status: str = "failed"
    message: str = ""
    master: str = "gauss-seidel"
    final_time_s: float = math.nan
    final_weight_lb: float = math.nan
    terminal_error: dict = field(default_factory=dict)
    terminal_state: dict = field(default_factory=dict)
    terminal_state_source: str = ""
    targets: dict = field(default_factory=dict)
    steps: dict = field(default_factory=lambda: {"stage1": 0, "stage2": 0, "extra": 0})
    rows: int = 0
    wall_time_s: float = 0.0
    guidance_time_s: float = 0.0
    plant_time_s: float = 0.0
    setup_time_s: float = math.nan
    loop_time_s: float = math.nan
    staging_time_s: float = math.nan
    coast_after_cutoff_s: float = math.nan
    controller_status_counts: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)
    failure: Optional[dict] = None
    scenario: dict = field(default_factory=dict)
    fmus: dict = field(default_factory=dict)
    versions: dict = field(default_factory=dict)
    files: dict = field(default_factory=dict)

    def summary(self) -> dict:
        """The summary.json content."""
        return {
            "status": self.status, "message": self.message, "master": self.master,
            "final_time_s": self.final_time_s, "final_weight_lb": self.final_weight_lb,
            "terminal_error": self.terminal_error, "terminal_state": self.terminal_state,
            "terminal_state_source": self.terminal_state_source, "targets": self.targets,
            "steps": self.steps, "rows": self.rows, "wall_time_s": self.wall_time_s,
            "guidance_time_s": self.guidance_time_s, "plant_time_s": self.plant_time_s,
            "setup_time_s": self.setup_time_s, "loop_time_s": self.loop_time_s,
            "staging_time_s": self.staging_time_s, "coast_after_cutoff_s": self.coast_after_cutoff_s,
            "controller_status_counts": self.controller_status_counts, "notes": self.notes,
            "failure": self.failure, "scenario": self.scenario, "fmus": self.fmus,
            "versions": self.versions, "files": self.files,
        }


def provenance(structure: SystemStructure, settings: MasterSettings) -> tuple[dict, dict, dict]:
    """(scenario, fmus, versions) fields of the summary."""
    scenario = {
        "file": str(structure.archive or structure.file), "ssd": structure.display,
        "name": structure.name, "system": structure.system_name,
        "start_time_s": structure.start_time_s, "stop_time_s": structure.stop_time_s,
        "parameter_files": list(structure.parameter_files),
        "connections": [f"{c.start_element}.{c.start_connector} -> {c.end_element}.{c.end_connector}"
                        + (f" (x {c.factor:.12g} + {c.offset:.12g})" if (c.factor, c.offset) != (1.0, 0.0) else "")
                        for c in structure.connections],
        "master_settings": {k: (list(map(list, v)) if isinstance(v, tuple) else v)
                            for k, v in vars(settings).items()},
    }
    from orchestrator.build import fmu_code_module

    # "code": the FMU's slave module, named by the content tag of the code it ships (orchestrator/build.py).
    fmus = {c.name: {"file": f"{structure.archive}!{c.source}" if structure.archive else str(c.fmu),
                     "source": c.source, "sha256": rec.sha256_file(c.fmu), "code": fmu_code_module(c.fmu)}
            for c in structure.components}
    return scenario, fmus, rec.environment_versions()


def finish_terminal(result: RunResult, session: Session, before: Mapping[str, Any], t_before: float,
                    t_after: float) -> None:
    """Fill the final time, weight, terminal state and errors from the plant at the cut-off."""
    s = session.settings
    plant = session.plant
    after = plant.values
    t_c = after.get(s.cutoff_time_output, math.nan)
    if not (isinstance(t_c, float) and t_before - 1e-9 <= t_c <= t_after + 1e-9):
        result.notes.append(f"plant output {s.cutoff_time_output!r} = {t_c!r} does not lie in the last step "
                            f"[{t_before!r}, {t_after!r}] s: final time taken as the end of the step")
        t_c = t_after
    result.final_time_s = float(t_c)
    cut = dict(s.cutoff_state_outputs)
    state, sources = {}, set()
    coast = t_after - float(t_c)
    for var in [v for v, _ in s.targets] + [s.weight_output]:
        if var not in after:
            continue
        cv = cut.get(var)
        if cv is not None and cv in after:
            state[var] = float(after[cv])
            sources.add("plant cut-off-state outputs")
        else:
            state[var] = float(after[var])
            sources.add(f"end of the cut-off step: includes {coast:.6g} s of coast after the cut-off "
                        "(the plant has no cut-off-state outputs)")
    result.coast_after_cutoff_s = coast
    result.final_weight_lb = state.pop(s.weight_output, math.nan)
    result.terminal_state = state
    result.terminal_state_source = "; ".join(sorted(sources))
    targets = {}
    for var, param in s.targets:
        v = session.controller.variables.get(param)
        targets[var] = session.controller.get(param) if v is not None and v.type == "Real" else None
    result.targets = targets
    result.terminal_error = {var: (state[var] - targets[var]) if targets.get(var) is not None and var in state
                             else None for var, _ in s.targets}


def _status_counts(session: Session, counts: dict) -> None:
    name = session.settings.status_output
    v = session.controller.values.get(name)
    if v is not None:
        counts[str(v)] = counts.get(str(v), 0) + 1


def plot_run(result: RunResult, session: Session, png: Path) -> Optional[Path]:
    """The PNG of alpha (controller), h, V, gamma (plant) against time, from the CSV."""
    header, data = rec.read_csv(Path(result.files["csv"]))
    if data.shape[0] < 2:
        return None
    t = data[:, 0]
    series = []
    units = {n: {v.name: v.unit for v in comp.outputs} for n, comp in session.components.items()}
    wanted = [(session.controller.name, "alpha_deg", True)] + [(session.plant.name, v, False)
                                                                for v in ("h_ft", "V_ft_s", "gamma_deg")]
    for comp, var, held in wanted:
        if var not in units.get(comp, {}):
            continue
        col = rec.column_name(comp, var, units[comp][var])
        series.append((col, data[:, header.index(col)], held))
    return rec.plot_trajectories(t, series, png, title=f"{session.structure.name}: {result.status}")
