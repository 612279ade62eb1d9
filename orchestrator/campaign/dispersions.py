"""Dispersions of a campaign: declared in a documented file, drawn reproducibly per run.

A dispersion file (JSON or TOML, kept beside the SSP files in ``ssp/dispersions``)
lists FMU parameters and how each is dispersed::

    {
      "description": "...",
      "parameters": {
        "h0_ft": {"distribution": "normal", "mean": 9406.0, "sigma": 50.0, "unit": "ft",
                  "description": "initial altitude at t0 = 35 s"},
        "isp_s": {"distribution": "uniform", "low": 425.7, "high": 434.3, "unit": "s"},
        "rho_s_slug_ft3": {"distribution": "truncnormal", "mean": 0.002377, "sigma": 0.0001,
                           "low": 0.0, "unit": "slug/ft3", "apply_to": ["vehicle"]}
      }
    }

Distributions
-------------
``normal``       mean, sigma (sigma >= 0).
``truncnormal``  mean, sigma, and ``low`` and/or ``high``: the normal law restricted
                 to [low, high] (drawn by the inverse CDF, no rejection loop).
``uniform``      low < high.
``relative`` (optional, default false): mean/sigma/bounds are fractions; the drawn
value is ``nominal * (1 + x)`` with the nominal supplied by the caller.

Units: ``unit`` is required and must have the same dimension as the FMU parameter's
declared unit (the table :data:`fmus.common.fmi.UNITS`); values are converted to the
parameter's unit by the same path as every SSV value (``orchestrator.campaign.runners``;
a sigma in ``ft`` or ``deg`` stays as is; one given in ``rad`` for a ``deg`` parameter is
converted).

``apply_to`` (optional): the SSP component names (case-insensitive) whose parameter is
set; default: every component of the scenario that has a parameter of that name.
Whether the guidance "knows" a dispersed thrust is a modelling decision that belongs in
the file, not in the code.

Reproducibility: run ``i`` of a campaign with seed ``S`` draws from the numpy
``Generator`` of ``SeedSequence(S, spawn_key=(i,))``, which is the ``i``-th child of
``SeedSequence(S).spawn(...)``: a run's draw depends only on (S, i), never on how many
runs or workers there are or on the order in which they run. Each parameter uses one
uniform variate, in the order of the file.

Pure functions and frozen dataclasses; the file reading is :func:`load_dispersions`.
"""
from __future__ import annotations

import hashlib
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

import numpy as np

from fmus.common.fmi import UNITS

DISTRIBUTIONS = ("normal", "truncnormal", "uniform")

#: Maximum size of a dispersion file, bytes (a dispersion file is a few kB).
MAX_FILE_BYTES = 1_000_000


class DispersionError(ValueError):
    """A dispersion file or entry is invalid; the message names the entry and the value."""


@dataclass(frozen=True)
class Dispersion:
    """How one FMU parameter is dispersed (values in ``unit``).

    Attributes
    ----------
    name : str
        FMU parameter name (e.g. ``isp_s``).
    distribution : str
        One of :data:`DISTRIBUTIONS`.
    unit : str
        Unit of ``mean``, ``sigma``, ``low``, ``high`` (a key of ``UNITS``), or ``"1"``
        for relative dispersions.
    mean, sigma : float
        Normal-law parameters (``normal``, ``truncnormal``).
    low, high : float
        Bounds (``uniform``; optional for ``truncnormal``: -inf/+inf when absent).
    relative : bool
        Values are fractions of the nominal value.
    apply_to : tuple of str
        Component names to set (empty: every component having the parameter).
    description : str
        What is dispersed and why this law.
    """

    name: str
    distribution: str
    unit: str
    mean: float = 0.0
    sigma: float = 0.0
    low: float = -math.inf
    high: float = math.inf
    relative: bool = False
    apply_to: tuple[str, ...] = ()
    description: str = ""

    def sample(self, u: float, nominal: Optional[float] = None) -> float:
        """The value (in ``unit``) at the uniform variate ``u`` in (0, 1) (inverse CDF).

        Parameters
        ----------
        u : float
            Uniform variate in the open interval (0, 1).
        nominal : float, optional
            The nominal value, required when ``relative``.

        Returns
        -------
        float
        """
        # scipy.special is imported where it is used: at module level it cost every process that
        # imports the campaign (each worker) about 0.3 s.
        if self.distribution == "uniform":
            x = self.low + u * (self.high - self.low)
        elif self.distribution == "normal":
            from scipy.special import ndtri

            x = self.mean + self.sigma * float(ndtri(u))
        else:  # truncnormal by the inverse CDF restricted to [low, high]
            from scipy.special import ndtr, ndtri

            if self.sigma == 0.0:
                x = min(max(self.mean, self.low), self.high)
            else:
                a = float(ndtr((self.low - self.mean) / self.sigma))
                b = float(ndtr((self.high - self.mean) / self.sigma))
                x = self.mean + self.sigma * float(ndtri(a + u * (b - a)))
                x = min(max(x, self.low), self.high)  # round-off at the tails
        if self.relative:
            if nominal is None:
                raise DispersionError(f"dispersion {self.name!r} is relative: a nominal value is needed")
            return float(nominal) * (1.0 + x)
        return float(x)


@dataclass(frozen=True)
class DispersionSet:
    """The dispersions of a campaign, in file order.

    Attributes
    ----------
    dispersions : tuple of Dispersion
    description : str
    source : str
        The file it came from ("" when built in code).
    digest : str
        SHA-256 of the canonical JSON of the entries (identifies the set in a store).
    """

    dispersions: tuple[Dispersion, ...]
    description: str = ""
    source: str = ""
    digest: str = field(default="")

    def names(self) -> tuple[str, ...]:
        """Parameter names, in file order."""
        return tuple(d.name for d in self.dispersions)

    def draw(self, seed: int, run_id: int, nominal: Optional[Mapping[str, float]] = None
             ) -> dict[str, float]:
        """The dispersed values of run ``run_id`` of a campaign seeded with ``seed``.

        Parameters
        ----------
        seed : int
            Campaign seed (>= 0).
        run_id : int
            Run index (>= 0).
        nominal : mapping, optional
            Nominal values by name (needed for relative dispersions).

        Returns
        -------
        dict
            Parameter name -> value in the dispersion's unit.
        """
        rng = run_generator(seed, run_id)
        u = rng.random(len(self.dispersions))
        u = np.clip(u, 1e-16, 1.0 - 1e-16)  # open interval for the inverse CDF
        nominal = nominal or {}
        return {d.name: d.sample(float(ui), nominal.get(d.name)) for d, ui in zip(self.dispersions, u)}


def run_generator(seed: int, run_id: int) -> np.random.Generator:
    """The numpy Generator of run ``run_id``: ``SeedSequence(seed, spawn_key=(run_id,))``.

    Identical to ``SeedSequence(seed).spawn(n)[run_id]`` for any ``n > run_id``.
    """
    if int(seed) < 0 or int(run_id) < 0:
        raise DispersionError(f"seed = {seed!r} and run_id = {run_id!r} must be >= 0")
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(int(seed), spawn_key=(int(run_id),))))


# ----------------------------------------------------------------------
# Validation

def _number(entry: str, key: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise DispersionError(f"dispersion {entry!r}: {key} = {v!r} is not a number")
    v = float(v)
    if math.isnan(v):
        raise DispersionError(f"dispersion {entry!r}: {key} is NaN")
    return v


def dispersion_from_dict(name: str, spec: Mapping[str, Any]) -> Dispersion:
    """Validate one entry of a dispersion file.

    Raises
    ------
    DispersionError
        Naming the entry, the key and the value.
    """
    if not isinstance(name, str) or not name.isidentifier():
        raise DispersionError(f"dispersion name {name!r} is not an FMU parameter name (identifier)")
    if not isinstance(spec, Mapping):
        raise DispersionError(f"dispersion {name!r}: expected a table/object, got {type(spec).__name__}")
    allowed = {"distribution", "mean", "sigma", "low", "high", "unit", "relative", "apply_to", "description"}
    unknown = set(spec) - allowed
    if unknown:
        raise DispersionError(f"dispersion {name!r}: unknown keys {sorted(unknown)} (allowed: {sorted(allowed)})")
    dist = spec.get("distribution")
    if dist not in DISTRIBUTIONS:
        raise DispersionError(f"dispersion {name!r}: distribution = {dist!r}, expected one of {DISTRIBUTIONS}")
    unit = spec.get("unit")
    if not isinstance(unit, str) or unit not in UNITS:
        raise DispersionError(f"dispersion {name!r}: unit = {unit!r} is missing or unknown "
                              f"(known: {sorted(UNITS)})")
    relative = spec.get("relative", False)
    if not isinstance(relative, bool):
        raise DispersionError(f"dispersion {name!r}: relative = {relative!r}, expected true/false")
    if relative and unit != "1":
        raise DispersionError(f"dispersion {name!r}: a relative dispersion has unit \"1\", got {unit!r}")
    apply_to = spec.get("apply_to", [])
    if isinstance(apply_to, str):
        apply_to = [apply_to]
    if not isinstance(apply_to, (list, tuple)) or not all(isinstance(c, str) and c for c in apply_to):
        raise DispersionError(f"dispersion {name!r}: apply_to = {apply_to!r}, expected a list of component names")
    description = spec.get("description", "")
    if not isinstance(description, str):
        raise DispersionError(f"dispersion {name!r}: description must be a string")
    kw: dict[str, Any] = dict(name=name, distribution=dist, unit=unit, relative=relative,
                              apply_to=tuple(apply_to), description=description)
    if dist in ("normal", "truncnormal"):
        for key in ("mean", "sigma"):
            if key not in spec:
                raise DispersionError(f"dispersion {name!r}: {dist} needs {key!r}")
        mean = _number(name, "mean", spec["mean"])
        sigma = _number(name, "sigma", spec["sigma"])
        if not math.isfinite(mean):
            raise DispersionError(f"dispersion {name!r}: mean = {mean!r} is not finite")
        if not (math.isfinite(sigma) and sigma >= 0.0):
            raise DispersionError(f"dispersion {name!r}: sigma = {sigma!r}, expected a finite number >= 0")
        kw.update(mean=mean, sigma=sigma)
        if dist == "normal" and ("low" in spec or "high" in spec):
            raise DispersionError(f"dispersion {name!r}: bounds need distribution \"truncnormal\"")
        if dist == "truncnormal":
            low = _number(name, "low", spec.get("low", -math.inf))
            high = _number(name, "high", spec.get("high", math.inf))
            if not low < high:
                raise DispersionError(f"dispersion {name!r}: low = {low!r} must be < high = {high!r}")
            if math.isinf(low) and math.isinf(high):
                raise DispersionError(f"dispersion {name!r}: truncnormal needs low and/or high")
            if sigma > 0 and (low - mean) / sigma > 8.0 or sigma > 0 and (high - mean) / sigma < -8.0:
                raise DispersionError(f"dispersion {name!r}: [low, high] = [{low}, {high}] lies more than "
                                      f"8 sigma from the mean {mean}")
            kw.update(low=low, high=high)
    else:
        if "mean" in spec or "sigma" in spec:
            raise DispersionError(f"dispersion {name!r}: uniform takes low/high, not mean/sigma")
        for key in ("low", "high"):
            if key not in spec:
                raise DispersionError(f"dispersion {name!r}: uniform needs {key!r}")
        low = _number(name, "low", spec["low"])
        high = _number(name, "high", spec["high"])
        if not (math.isfinite(low) and math.isfinite(high) and low < high):
            raise DispersionError(f"dispersion {name!r}: need finite low < high, got [{low!r}, {high!r}]")
        kw.update(low=low, high=high)
    return Dispersion(**kw)


def _digest(entries: Sequence[Dispersion]) -> str:
    canon = json.dumps([[d.name, d.distribution, d.unit, d.mean, d.sigma, repr(d.low), repr(d.high),
                         d.relative, list(d.apply_to)] for d in entries])
    return hashlib.sha256(canon.encode()).hexdigest()


def dispersion_set_from_dict(doc: Mapping[str, Any], source: str = "") -> DispersionSet:
    """Validate a parsed dispersion document (see the module docstring).

    Raises
    ------
    DispersionError
    """
    if not isinstance(doc, Mapping):
        raise DispersionError(f"{source or 'dispersion document'}: top level must be an object/table")
    unknown = set(doc) - {"description", "parameters"}
    if unknown:
        raise DispersionError(f"{source or 'dispersion document'}: unknown top-level keys {sorted(unknown)}")
    params = doc.get("parameters")
    if not isinstance(params, Mapping) or not params:
        raise DispersionError(f"{source or 'dispersion document'}: 'parameters' must be a non-empty table")
    entries = tuple(dispersion_from_dict(k, v) for k, v in params.items())
    desc = doc.get("description", "")
    if not isinstance(desc, str):
        raise DispersionError(f"{source or 'dispersion document'}: description must be a string")
    return DispersionSet(entries, desc, source, _digest(entries))


def load_dispersions(path: Path | str) -> DispersionSet:
    """Read and validate a dispersion file (``.json`` or ``.toml``).

    Raises
    ------
    DispersionError
        Unreadable, too large, malformed or invalid file (the message names the file).
    """
    path = Path(path)
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise DispersionError(f"dispersion file {path}: {exc}") from exc
    if size > MAX_FILE_BYTES:
        raise DispersionError(f"dispersion file {path}: {size} bytes exceeds {MAX_FILE_BYTES}")
    try:
        text = path.read_text(encoding="utf-8")
        if path.suffix.lower() == ".toml":
            doc = tomllib.loads(text)
        elif path.suffix.lower() == ".json":
            doc = json.loads(text, parse_constant=_reject_constant)
        else:
            raise DispersionError(f"dispersion file {path}: expected a .json or .toml file")
    except (UnicodeDecodeError, json.JSONDecodeError, tomllib.TOMLDecodeError, RecursionError) as exc:
        raise DispersionError(f"dispersion file {path}: cannot parse: {exc}") from exc
    return dispersion_set_from_dict(doc, str(path))


def _reject_constant(name: str):
    raise DispersionError(f"non-standard JSON constant {name} (NaN/Infinity are not allowed)")
