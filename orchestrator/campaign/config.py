"""What a campaign runs (:class:`CampaignConfig`) and what it did (:class:`CampaignResult`)."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional

from orchestrator.campaign.dispersions import DispersionSet
from orchestrator.ssp.resolve import SSP_DIR

#: Default dispersion file (of the built-in scenarios, orchestrator.ssp.SSP_DIR).
DEFAULT_DISPERSIONS = SSP_DIR / "dispersions" / "default.json"


#: Terminal tolerances of the acceptance criterion (issue #7).
TOLERANCES = {"h_ft": 1.0, "V_ft_s": 0.1, "gamma_deg": 0.001, "inclination_deg": 0.001}
#: Tolerance keys checked only when the scenario reports them (the plane of a 3-D scenario).
OPTIONAL_TOLERANCES = ("inclination_deg",)
#: The store's file name in the campaign folder.
STORE_NAME = "campaign.sqlite"
#: Run statuses stored as failed (the others -- ok, missed_target -- are finished runs with a verdict).
FAILED_STATUSES = ("failed", "error", "fatal", "discard", "timeout", "running")


Runner = Callable[[dict], dict]


@dataclass(frozen=True)
class CampaignConfig:
    """What a campaign runs.

    Attributes
    ----------
    scenario : str
        The scenario file handed to the runner (``.ssp`` or ``.ssd``).
    runs : int
        Number of dispersion draws (run ids ``0 .. runs-1``).
    seed : int
        Campaign seed.
    controllers : tuple of str
        Controllers to run every draw under (e.g. ``("zeroth", "openloop")``).
    dispersions : DispersionSet
        The dispersions.
    out_dir : Path
        Output folder (store, summary, plots, per-run folders).
    steps_per_stage : int or None
        Master steps per stage (None: the scenario's default).
    keep_run_files : bool
        Give each run its own ``runs/<controller>/<id>`` folder for its CSV and summary
        (False: the runner gets ``out_dir=None`` and writes nothing).
    extra : dict
        Extra fields merged into every spec (runner options, e.g. the open-loop scenario).
    common_prefix_to_s : float or None
        Share the nominal flight to this time, s: flown once per controller and saved in
        ``out_dir/prefix/<controller>``; every run starts there with its draw
        (orchestrator/campaign/prefix.py). Part of :meth:`identity`.
    reuse : bool
        Workers keep the loaded scenario and the FMU instances from run to run (reset between
        runs; orchestrator/campaign/pool.py). Results are bit-identical either way, so it is not
        part of :meth:`identity` (a campaign may be resumed with or without it).
    """

    scenario: str
    runs: int
    seed: int
    controllers: tuple[str, ...]
    dispersions: DispersionSet
    out_dir: Path
    steps_per_stage: Optional[int] = None
    keep_run_files: bool = False
    extra: dict = field(default_factory=dict)
    common_prefix_to_s: Optional[float] = None
    reuse: bool = True

    def identity(self) -> dict:
        """What must not change between an interrupted campaign and its rerun."""
        return {"scenario": str(self.scenario), "seed": int(self.seed),
                "dispersions_digest": self.dispersions.digest,
                "steps_per_stage": self.steps_per_stage,
                "extra": {k: str(v) for k, v in sorted(self.extra.items())},
                **({"common_prefix_to_s": repr(float(self.common_prefix_to_s))}
                   if self.common_prefix_to_s is not None else {})}

    def spec(self, run_id: int, controller: str) -> dict:
        """The runner's spec of one run (the draw depends on (seed, run_id) only)."""
        draw = self.dispersions.draw(self.seed, run_id)
        out = None
        if self.keep_run_files:
            out = str(Path(self.out_dir) / "runs" / controller / f"{run_id:05d}")
        return {"run_id": int(run_id), "controller": controller, "seed": int(self.seed),
                "scenario": str(self.scenario), "overrides": draw,
                "apply_to": {d.name: list(d.apply_to) for d in self.dispersions.dispersions},
                "units": {d.name: d.unit for d in self.dispersions.dispersions},
                "steps_per_stage": self.steps_per_stage, "out_dir": out, "reuse": bool(self.reuse),
                **({"prefix": str(Path(self.out_dir).resolve() / "prefix" / controller)}
                   if self.common_prefix_to_s is not None else {}),
                **self.extra}


@dataclass
class CampaignResult:
    """Outcome of one invocation of :func:`run_campaign`.

    Attributes
    ----------
    status : str
        ``complete`` (every run stored), ``interrupted`` (stopped early; rerun to resume).
    message : str
    requested : int
        Runs in the campaign (draws x controllers).
    submitted : int
        Runs submitted by this invocation (the missing ones).
    stored : int
        New rows stored by this invocation.
    duplicates : int
        Results rejected by the store as already stored.
    failed : int
        Runs of this invocation stored with status ``failed``.
    wall_time_s : float
        Wall time of this invocation (cluster start included), s.
    run_time_s : float
        Wall time from the first submission to the last stored result, s.
    runs_per_minute : float
        ``stored / run_time_s * 60``.
    workers : int
        Workers of the cluster at the start.
    prefix_flown : dict
        ``controller -> bool``: the common prefix was flown by this invocation (False: found saved).
    summary_path, plot_paths : Path, list of Path
    summary : dict
    """

    status: str
    message: str
    requested: int
    submitted: int
    stored: int
    duplicates: int
    failed: int
    wall_time_s: float
    run_time_s: float
    runs_per_minute: float
    workers: int
    prefix_flown: dict = field(default_factory=dict)
    summary_path: Optional[Path] = None
    plot_paths: list = field(default_factory=list)
    summary: dict = field(default_factory=dict)
