"""The 3-D cases of issue 14 and their optima: the rows of the 3-D shooting table, in one place.

Both cases start from chapter 7's state at t0 = 35 s (Earth-relative V0,
gamma0, heading) at 28.5 deg N, 80.6 deg W, and end on the report's orbit
conditions (h_f, inertial V_f, inertial gamma_f) in a plane of inclination
i_f (node free):

* ``east``: heading 90 deg (due east) into i_f = 28.5 deg;
* ``northeast``: heading 42.8 deg into i_f = 51.6 deg (42.8 deg is the
  Earth-relative azimuth of the 51.6-deg plane at orbital speed:
  :func:`azimuth_for_inclination_deg`, 42.73 deg, rounded);
* more: ``kourou_east`` (5.2 deg N, 52.8 deg W, due east into 5.2 deg) and
  ``polar`` (from 28.5 deg N into 90 deg).

With no Earth rate each case is the 2-D problem in its great circle
(tests/test_shooting3d.py), so the non-rotating optimum is the 2-D one and
the payload that Earth rotation buys is the 3-D optimum's final weight minus
the 2-D optimum's.

:func:`solve_cases` returns, per case, the rotating and non-rotating optima
side by side and the optimum re-flown through the RK4 plant (400 steps per
stage, the "shooting" row of a closed-loop table).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

from fmus.openloop.shooting import ShootingResult, solve_shooting
from fmus.openloop.shooting3d import Problem3D, Result3D, fly_open_loop, solve_shooting_3d
from fmus.vehicle import model3d


def azimuth_for_inclination_deg(lat_deg: float, incl_deg: float, problem: Problem3D = Problem3D()) -> float:
    """Earth-relative heading (deg) whose inertial azimuth at the target orbit's speed lies in the plane i.

    sin(chi_I) = cos(i)/cos(lat) (ascending branch), then the Earth's eastward
    surface speed removed at V_I = V_f, gamma = gamma_f, h = h_f.
    """
    lat = math.radians(lat_deg)
    chi_I = float(model3d.launch_azimuth_rad(lat, math.radians(incl_deg)))
    p = problem
    v_rel = p.V_f_ft_s - p.omega_rad_s * (p.data.r_e_ft + p.h_f_ft) * math.cos(lat) * math.sin(chi_I)
    return math.degrees(float(model3d.relative_heading_for_inertial_azimuth_rad(
        p.h_f_ft, lat, v_rel, p.gamma_f_rad, chi_I, p.data, p.omega_rad_s)))


CASES: dict[str, Problem3D] = {
    "east": Problem3D(),
    "northeast": Problem3D(chi0_rad=math.radians(42.8), incl_f_rad=math.radians(51.6)),
    # more (``benchmarks/optimum3d_table.py --more``): near the equator, and a polar orbit.
    "kourou_east": Problem3D(lat0_rad=math.radians(5.2), lon0_rad=math.radians(-52.8), incl_f_rad=math.radians(5.2)),
    "polar": Problem3D(chi0_rad=math.radians(azimuth_for_inclination_deg(28.5, 90.0)), incl_f_rad=math.radians(90.0)),
}
#: The two cases of the issue's table.
MAIN_CASES = ("east", "northeast")


@dataclass
class CaseResult:
    """One case: the rotating optimum, the 2-D (non-rotating) optimum, the re-flight."""

    name: str
    rotating: Result3D
    non_rotating: ShootingResult
    flown: dict

    @property
    def payload_gain_lb(self) -> float:
        """Final weight of the rotating optimum minus the non-rotating one, lb."""
        return float(self.rotating.weight_f_lb - self.non_rotating.weight_f_lb)

    def row(self) -> dict:
        """A flat row for tables (units in the keys)."""
        r, n, f = self.rotating, self.non_rotating, self.flown
        p = r.problem
        term = r.terminal()
        return dict(case=self.name, latitude0_deg=math.degrees(p.lat0_rad), heading0_deg=math.degrees(p.chi0_rad),
                    inclination_f_deg=math.degrees(p.incl_f_rad), earth_rate_rad_s=p.omega_rad_s,
                    t_f_s=r.t_f_s, weight_f_lb=r.weight_f_lb, t_f_non_rotating_s=n.t_f_s,
                    weight_f_non_rotating_lb=n.weight_f_lb, payload_gain_lb=self.payload_gain_lb,
                    payload_gain_pct=100.0 * self.payload_gain_lb / n.weight_f_lb,
                    latitude_f_deg=term["latitude_deg"], longitude_f_deg=term["longitude_deg"],
                    heading_f_deg=term["heading_deg"], node_inertial_deg=term["ascending_node_inertial_deg"],
                    node_earth_fixed_at_cutoff_deg=term["ascending_node_earth_fixed_at_cutoff_deg"],
                    lambda_lat0_s_rad=float(r.lam0[1]), lambda_chi0_s_rad=float(r.lam0[4]),
                    flown_t_f_s=f.get("t_f_s"), flown_weight_f_lb=f.get("weight_f_lb"), flown_dh_ft=f.get("dh_ft"),
                    flown_dgamma_inertial_deg=f.get("dgamma_inertial_deg"), flown_dincl_deg=f.get("dincl_deg"),
                    iterations=r.iterations, wall_time_s=r.wall_time_s)


def solve_cases(names=MAIN_CASES, two_d: Optional[ShootingResult] = None) -> dict[str, CaseResult]:
    """Solve the named cases (and the 2-D optimum once, if not given); raise ``RuntimeError`` on failure."""
    if two_d is None:
        two_d = solve_shooting()
    if not two_d.success:
        raise RuntimeError(f"2-D optimum: {two_d.message}")
    out = {}
    for name in names:
        r = solve_shooting_3d(CASES[name], two_d=two_d)
        if not r.success:
            raise RuntimeError(f"3-D optimum of case {name!r}: {r.message}")
        out[name] = CaseResult(name, r, two_d, fly_open_loop(r))
    return out
