"""Save and load shooting solutions (JSON metadata + NPZ samples), keyed by a hash of all parameters.

A solution is stored as two files with a common stem: ``<stem>.json`` (the
problem with every vehicle datum, the solver options, the parameter hash,
the scalar results, the continuation record) and ``<stem>.npz`` (the
samples: time, stage, states, costates, alpha, H, H_alpha, H_alpha_alpha).
Loading checks the hash written in the JSON against the one recomputed from
the stored parameters, and against the requested one when loading from a
cache: a cached solution is used only when every parameter matches exactly
(floats compared by their exact binary value, via ``float.hex``).
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
from dataclasses import asdict, fields
from pathlib import Path
from typing import Optional

import numpy as np

from fmus.openloop.shooting import (ShootingGuess, ShootingOptions, ShootingProblem, ShootingResult,
                                    solve_shooting)
from fmus.vehicle.model import VehicleData

#: Bumped whenever the numerics change what a solution is; part of the hash.
SOLVER_VERSION = "openloop-shooting-1"

_ARRAYS = ("t_s", "stage", "states", "costates", "alpha_rad", "H", "H_alpha", "H_alpha_alpha")


def _canonical(value):
    """JSON-ready value with floats as exact hex strings (for hashing)."""
    if isinstance(value, bool):
        return value
    if isinstance(value, int):
        return value
    if isinstance(value, float):
        return float(value).hex()
    if isinstance(value, (tuple, list)):
        return [_canonical(v) for v in value]
    if isinstance(value, dict):
        return {k: _canonical(v) for k, v in sorted(value.items())}
    return str(value)


def problem_dict(problem: ShootingProblem) -> dict:
    """The problem as a plain dict (vehicle data nested under ``data``)."""
    d = {f.name: getattr(problem, f.name) for f in fields(problem) if f.name != "data"}
    d["data"] = {f.name: getattr(problem.data, f.name) for f in fields(problem.data)}
    return d


def problem_from_dict(d: dict) -> ShootingProblem:
    """Inverse of :func:`problem_dict`."""
    d = dict(d)
    data = VehicleData(**d.pop("data"))
    return ShootingProblem(data=data, **{k: float(v) for k, v in d.items()})


def parameter_hash(problem: ShootingProblem, options: ShootingOptions = ShootingOptions()) -> str:
    """SHA-256 (hex) of every parameter of the case, the options and :data:`SOLVER_VERSION`."""
    payload = dict(version=SOLVER_VERSION, problem=_canonical(problem_dict(problem)),
                   options=_canonical(asdict(options)))
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _finite_or_none(x):
    x = float(x)
    return x if math.isfinite(x) else None


def _atomic_write(path: Path, writer) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=str(path.parent), prefix=path.name + ".", suffix=".tmp")
    os.close(fd)
    try:
        writer(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def save_result(result: ShootingResult, stem: Path, options: ShootingOptions = ShootingOptions()) -> tuple[Path, Path]:
    """Write ``<stem>.json`` and ``<stem>.npz``; returns both paths (atomic replace)."""
    stem = Path(stem)
    json_path, npz_path = stem.with_suffix(".json"), stem.with_suffix(".npz")
    meta = dict(
        version=SOLVER_VERSION,
        hash=parameter_hash(result.problem, options),
        problem=problem_dict(result.problem),
        options=asdict(options),
        lam0=[_finite_or_none(v) for v in result.lam0],
        t_f_s=_finite_or_none(result.t_f_s),
        weight_f_lb=_finite_or_none(result.weight_f_lb),
        status=int(result.status), message=result.message,
        iterations=int(result.iterations), nfev=int(result.nfev),
        residuals={k: _finite_or_none(v) for k, v in result.residuals.items()},
        residual_norm=_finite_or_none(result.residual_norm),
        wall_time_s=float(result.wall_time_s),
        start=dict(lam0=[_finite_or_none(v) for v in result.start.lam0],
                   t_f_s=_finite_or_none(result.start.t_f_s), source=result.start.source),
        path=result.path,
        arrays=npz_path.name,
    )
    arrays = {k: np.asarray(getattr(result, k)) for k in _ARRAYS}
    _atomic_write(npz_path, lambda tmp: _save_npz(tmp, arrays))
    _atomic_write(json_path, lambda tmp: Path(tmp).write_text(json.dumps(meta, indent=1)))
    return json_path, npz_path


def _save_npz(tmp: str, arrays: dict) -> None:
    with open(tmp, "wb") as fh:
        np.savez(fh, **arrays)


def _nan(x):
    return math.nan if x is None else float(x)


def load_result(json_path: Path, expected_hash: Optional[str] = None) -> ShootingResult:
    """Read a solution written by :func:`save_result`.

    Raises
    ------
    ValueError
        If the stored hash does not match the stored parameters, or
        ``expected_hash`` is given and differs.
    """
    json_path = Path(json_path)
    meta = json.loads(json_path.read_text())
    problem = problem_from_dict(meta["problem"])
    options = ShootingOptions(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in meta["options"].items()})
    h = parameter_hash(problem, options)
    if meta.get("version") != SOLVER_VERSION or meta.get("hash") != h:
        raise ValueError(f"{json_path}: stored hash/version do not match its parameters")
    if expected_hash is not None and h != expected_hash:
        raise ValueError(f"{json_path}: parameter hash {h[:12]} differs from the requested {expected_hash[:12]}")
    with np.load(json_path.with_name(meta["arrays"])) as z:
        arrays = {k: np.array(z[k]) for k in _ARRAYS}
    st = meta["start"]
    return ShootingResult(
        problem=problem, lam0=np.array([_nan(v) for v in meta["lam0"]]), t_f_s=_nan(meta["t_f_s"]),
        weight_f_lb=_nan(meta["weight_f_lb"]), status=int(meta["status"]), message=meta["message"],
        iterations=int(meta["iterations"]), nfev=int(meta["nfev"]),
        residuals={k: _nan(v) for k, v in meta["residuals"].items()},
        residual_norm=_nan(meta["residual_norm"]), wall_time_s=float(meta["wall_time_s"]),
        start=ShootingGuess(tuple(_nan(v) for v in st["lam0"]), _nan(st["t_f_s"]), st["source"]),
        path=list(meta["path"]), **arrays)


def cache_stem(cache_dir: Path, problem: ShootingProblem, options: ShootingOptions = ShootingOptions()) -> Path:
    """``<cache_dir>/openloop_<hash>`` for this case."""
    return Path(cache_dir) / f"openloop_{parameter_hash(problem, options)}"


def load_or_solve(problem: ShootingProblem, cache_dir: Optional[Path],
                  options: ShootingOptions = ShootingOptions(),
                  guess: Optional[ShootingGuess] = None) -> tuple[ShootingResult, bool]:
    """A converged solution from ``cache_dir`` if its parameters match exactly, else solve (and store it).

    Parameters
    ----------
    problem : ShootingProblem
    cache_dir : Path or None
        Cache folder (None: no cache).
    options : ShootingOptions
    guess : ShootingGuess, optional
        Start for the solve.

    Returns
    -------
    (ShootingResult, bool)
        The solution and whether it came from the cache. Only converged
        solutions are stored; an unreadable or mismatching cache entry is
        ignored (and overwritten).
    """
    if cache_dir:
        stem = cache_stem(Path(cache_dir), problem, options)
        js = stem.with_suffix(".json")
        if js.is_file():
            try:
                res = load_result(js, parameter_hash(problem, options))
                if res.success:
                    return res, True
            except (ValueError, KeyError, OSError, json.JSONDecodeError):
                pass
    res = solve_shooting(problem, guess, options)
    if cache_dir and res.success:
        save_result(res, cache_stem(Path(cache_dir), problem, options), options)
    return res, False
