"""An example of a *user's own plant* FMU, flown with our guidance by ``ssp/user_plant.ssd``.

It stands for a plant someone else wrote: SI units and names of its own (``alt`` m, ``vel``
m/s, ``fpa`` rad, ``mass`` kg, input ``aoa`` rad, staging-time parameter ``t_sep``, burning
flag ``engine_on``, ...), nothing named after our Vehicle FMU. Inside it flies the same
two-stage ALS point mass (:func:`fmus.vehicle.integrate.step`), so that the example can be
checked against Table 7.1; a user's FMU would carry its own dynamics. What makes it fly with
our guidance is all in the SSD: connections with unit conversion (m -> ft, rad -> deg, kg ->
lb), parameter mappings onto its names (``ssp/examples/user_plant.ssm``), and the roles of the
staged-ascent schedule mapped to its variables in the master annotation.

Built by ``python -m orchestrator build`` into ``build/UserPlant.fmu`` (pythonfmu, FMI 2.0).
No module-level mutable state.
"""
from __future__ import annotations

import math
from typing import Optional
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Boolean, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Status

from fmus.vehicle import model
from fmus.vehicle.integrate import PlantState, initial_state, step

FT_M = 0.3048               # m per ft
SLUG_KG = 14.5939029372064  # kg per slug
#: The SI units this FMU declares: name -> (base-unit exponents, factor).
SI_UNITS = {"m": {"m": 1}, "m/s": {"m": 1, "s": -1}, "rad": {"rad": 1}, "kg": {"kg": 1}, "s": {"s": 1},
            "m2": {"m": 2}}


class UserPlant(Fmi2Slave):
    """A launch-vehicle plant in SI units with its own variable names (example of a user's FMU)."""

    description = "example user plant: two-stage launch vehicle in SI units (flies with the ALS HJB guidance)"
    author = "als-hjb-guidance example"
    default_experiment = DefaultExperiment(start_time=35.0, stop_time=400.0, step_size=0.5)

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self._units: dict[str, str] = {}
        self.aoa = 0.0
        self._real("aoa", "input", "rad", "angle of attack, held over each step")
        for name, value, unit, desc in (
                ("t_init", 35.0, "s", "time of the initial state from lift-off"),
                ("alt0", 9406.0 * FT_M, "m", "initial altitude"),
                ("vel0", 660.0 * FT_M, "m/s", "initial speed"),
                ("fpa0", math.radians(58.0), "rad", "initial flight-path angle"),
                ("range0", math.radians(-79.0), "rad", "initial range angle"),
                ("mass0", 3021107.44 / 32.174 * SLUG_KG, "kg", "initial mass"),
                ("v_cutoff", 25770.0 * FT_M, "m/s", "engine cut-off speed"),
                ("t_sep", 153.54, "s", "staging time from lift-off"),
                ("ref_area", 1413.7 * FT_M ** 2, "m2", "aerodynamic reference area")):
            setattr(self, name, value)
            self._real(name, "parameter", unit, desc)
        for name, unit, desc in (("alt", "m", "altitude"), ("vel", "m/s", "speed"), ("fpa", "rad", "flight-path angle"),
                                 ("mass", "kg", "mass"), ("t_cutoff", "s", "engine cut-off time (-1 before)"),
                                 ("alt_cut", "m", "altitude at cut-off (0 before)"),
                                 ("vel_cut", "m/s", "speed at cut-off (0 before)"),
                                 ("fpa_cut", "rad", "flight-path angle at cut-off (0 before)"),
                                 ("mass_cut", "kg", "mass at cut-off (0 before)")):
            setattr(self, name, 0.0)
            self._real(name, "output", unit, desc)
        self.engine_on = True
        self.register_variable(Boolean("engine_on", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete, initial=Fmi2Initial.exact,
                                       description="true while the engines burn"))
        self._state: Optional[PlantState] = None
        self._cut: Optional[PlantState] = None
        self._data = model.VehicleData()
        self._error: Optional[str] = None

    def _real(self, name: str, causality: str, unit: str, description: str) -> None:
        kw = {"causality": getattr(Fmi2Causality, causality), "description": description}
        if causality == "parameter":
            kw["variability"] = Fmi2Variability.fixed
        else:
            kw["variability"] = Fmi2Variability.continuous
        if causality == "output":
            kw["initial"] = Fmi2Initial.exact
        self.register_variable(Real(name, **kw))
        self._units[name] = unit

    def to_xml(self, model_options: dict[str, str] = dict()) -> Element:  # noqa: B006 (pythonfmu's signature)
        """The model description with each variable's SI unit and the UnitDefinitions."""
        root = super().to_xml(model_options)
        for sv in root.iter("ScalarVariable"):
            real = sv.find("Real")
            if real is not None and sv.get("name") in self._units:
                real.set("unit", self._units[sv.get("name")])
        outputs = root.find("ModelStructure/Outputs")
        for unknown in (outputs.findall("Unknown") if outputs is not None else []):
            unknown.set("dependencies", "")  # outputs change only in do_step
        defs = Element("UnitDefinitions")
        for name, exps in SI_UNITS.items():
            SubElement(SubElement(defs, "Unit", name=name), "BaseUnit", {k: str(v) for k, v in exps.items()})
        children = list(root)
        root.insert(next(i for i, ch in enumerate(children) if ch.tag not in ("CoSimulation", "ModelExchange")), defs)
        return root

    # ------------------------------------------------------------------
    def _publish(self) -> None:
        s, c = self._state, self._cut
        self.alt, self.vel, self.fpa, self.mass = s.h_ft * FT_M, s.V_ft_s * FT_M, s.gamma_rad, s.m_slug * SLUG_KG
        self.engine_on = bool(s.burning)
        self.t_cutoff = -1.0 if math.isnan(s.cutoff_time_s) else s.cutoff_time_s
        self.alt_cut = c.h_ft * FT_M if c is not None else 0.0
        self.vel_cut = c.V_ft_s * FT_M if c is not None else 0.0
        self.fpa_cut = c.gamma_rad if c is not None else 0.0
        self.mass_cut = c.m_slug * SLUG_KG if c is not None else 0.0

    def exit_initialization_mode(self) -> None:
        try:
            self._data = model.VehicleData(t_stage_s=float(self.t_sep), s_ref_ft2=float(self.ref_area) / FT_M ** 2)
            self._state = initial_state(float(self.t_init), float(self.alt0) / FT_M, float(self.vel0) / FT_M,
                                        float(self.fpa0), float(self.range0), float(self.mass0) / SLUG_KG, self._data)
        except (ValueError, TypeError) as exc:
            self._error = f"initialization failed: {exc}"
            self.log(self._error, Fmi2Status.error)
            return
        self._cut = None
        self._publish()

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self._error is not None or self._state is None:
            self.log(self._error or "doStep before initialization", Fmi2Status.error)
            return False
        aoa = float(self.aoa)
        if not (math.isfinite(aoa) and abs(aoa) <= math.pi):
            self.log(f"input aoa = {aoa!r} rad: expected a finite angle within +-pi", Fmi2Status.error)
            return False
        s = self._state
        start = PlantState(float(current_time), s.h_ft, s.V_ft_s, s.gamma_rad, s.theta_rad, s.m_slug, s.stage,
                           s.burning, s.cutoff_time_s)
        try:
            r = step(start, float(step_size), aoa, self._data, cutoff_velocity_ft_s=float(self.v_cutoff) / FT_M)
        except ValueError as exc:
            self.log(f"doStep(t = {current_time!r} s, dt = {step_size!r} s) refused: {exc}", Fmi2Status.error)
            return False
        self._state = r.state
        if r.cutoff_state is not None:
            self._cut = r.cutoff_state
        self._publish()
        return True
