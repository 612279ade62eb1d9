"""The 3-D option of the OpenLoop FMU: parameters (one table), the 3-D optimum, its cache.

With parameter ``model_3d`` true the OpenLoop FMU solves
:func:`fmus.openloop.shooting3d.solve_shooting_3d` for its parameters (the
2-D case parameters plus the ones below; the 2-D optimum of the same case is
its start) and plays back the step means of the optimal alpha **and bank**
(output ``bank_deg``), for the Vehicle FMU with ``model_3d`` true.

Cache: with a non-empty ``cache_dir`` the converged unknowns (lambda(t0),
t_f) are stored as JSON under a hash of every parameter; a later
initialization with the same parameters starts Newton from them (it then
converges in no iteration; the solution is still re-integrated and checked,
nothing is trusted blindly).
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
from dataclasses import fields
from pathlib import Path
from typing import Optional

from fmus.common.slave import Var, output, parameter
from fmus.vehicle import model3d

#: Bumped whenever the numerics change what a solution is; part of the hash.
SOLVER_VERSION_3D = "openloop-shooting3d-1"

#: The 3-D parameters: (name, default, unit, description). Defaults: 28.5 deg N due east into 28.5 deg.
PARAMETERS_3D: tuple[tuple[str, float, str, str], ...] = (
    ("launch_latitude_deg", 28.5, "deg", "3-D: geocentric latitude of the initial state at t0_s"),
    ("launch_longitude_deg", -80.6, "deg", "3-D: Earth-fixed longitude of the initial state at t0_s"),
    ("heading0_deg", 90.0, "deg", "3-D: initial Earth-relative heading, azimuth clockwise from north"),
    ("earth_rate_rad_s", model3d.EARTH_RATE_RAD_S, "rad/s", "3-D: Earth rotation rate (0: non-rotating)"),
    ("inclination_f_deg", 28.5, "deg",
     "3-D: target orbit inclination (ascending node free; V_f_ft_s and gamma_f_deg are inertial in 3-D)"),
)


#: The 3-D option's FMI variables, appended to the open-loop table (fmus/openloop/slave.py).
VARIABLES_3D: tuple[Var, ...] = (
    parameter("model_3d", "", "true: the 3-D rotating-Earth optimum (fmus/openloop/shooting3d.py), with output "
              "bank_deg, for the Vehicle FMU with model_3d true", False),
    *(parameter(name, unit, desc, default) for name, default, unit, desc in PARAMETERS_3D),
    output("bank_deg", "deg", "3-D: bank angle, mean of the optimal bank over the step (0 in 2-D)"),
)


def problem_3d(slave, problem_2d):
    """The 3-D problem (:class:`fmus.openloop.shooting3d.Problem3D`) of the slave's parameters.

    Raises ``ValueError`` naming a bad parameter.
    """
    from fmus.openloop.shooting3d import Problem3D  # (imported when used: the FMU loads fast)

    from fmus.vehicle.integrate import check_finite

    vals = {name: check_finite(f"parameter {name}", getattr(slave, name), unit) for name, _, unit, _ in PARAMETERS_3D}
    p = Problem3D(t0_s=problem_2d.t0_s, h0_ft=problem_2d.h0_ft, lat0_rad=math.radians(vals["launch_latitude_deg"]),
                  lon0_rad=math.radians(vals["launch_longitude_deg"]), V0_ft_s=problem_2d.V0_ft_s,
                  gamma0_rad=problem_2d.gamma0_rad, chi0_rad=math.radians(vals["heading0_deg"]),
                  weight0_lb=problem_2d.weight0_lb, h_f_ft=problem_2d.h_f_ft, V_f_ft_s=problem_2d.V_f_ft_s,
                  gamma_f_rad=problem_2d.gamma_f_rad, incl_f_rad=math.radians(vals["inclination_f_deg"]),
                  omega_rad_s=vals["earth_rate_rad_s"], data=problem_2d.data)
    try:
        p.validate()
    except ValueError as exc:
        raise ValueError(f"3-D case: {exc}") from None
    return p


def parameter_hash_3d(problem) -> str:
    """SHA-256 of every parameter (floats by exact binary value) and the solver version."""
    d = {f.name: getattr(problem, f.name) for f in fields(problem) if f.name != "data"}
    d.update({f"data.{f.name}": getattr(problem.data, f.name) for f in fields(problem.data)})
    canon = {k: (float(v).hex() if isinstance(v, float) else v) for k, v in sorted(d.items())}
    canon["solver"] = SOLVER_VERSION_3D
    return hashlib.sha256(json.dumps(canon, sort_keys=True).encode()).hexdigest()[:32]


def solve_cached(problem, two_d, cache_dir: Optional[Path]):
    """The 3-D optimum (Result3D), started from cached unknowns when the parameter hash matches: (result, from_cache)."""
    from fmus.openloop.shooting3d import solve_shooting_3d

    guess = None
    path = None
    if cache_dir:
        path = Path(cache_dir) / f"openloop3d_{parameter_hash_3d(problem)}.json"
        if path.is_file():
            try:
                d = json.loads(path.read_text())
                if d.get("hash") == parameter_hash_3d(problem):
                    guess = ([float(v) for v in d["lambda0"]], float(d["t_f_s"]))
            except (ValueError, KeyError, OSError, TypeError):
                guess = None
    res = solve_shooting_3d(problem, two_d=two_d, guess=guess)
    from_cache = guess is not None and res.success and res.start == "given"
    if path is not None and res.success and not from_cache:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
        with os.fdopen(fd, "w") as fh:
            json.dump(dict(hash=parameter_hash_3d(problem), lambda0=[float(v) for v in res.lam0],
                           t_f_s=float(res.t_f_s), weight_f_lb=float(res.weight_f_lb)), fh)
        os.replace(tmp, path)
    return res, from_cache
