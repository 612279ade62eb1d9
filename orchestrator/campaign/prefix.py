"""Campaigns that share a common prefix: the nominal flight to T flown once, every dispersed run from T on.

``python -m orchestrator campaign SCENARIO --runs N --common-prefix-to T ...``: a study of
dispersions (or retargetings) that happen at T -- a late wind, a thrust loss, a new target --
need not fly the common nominal part again for every run. Per controller, the client flies
the nominal scenario (the controller's ``order`` set, no dispersion) to the first
communication point at or after T with :func:`orchestrator.master.branch.fly_prefix` (the
machinery of ``run --branch-at T``), and saves in the campaign folder,
``prefix/<controller>/``:

* ``<component>.fmustate``: every FMU's state, serialized (``fmi2SerializeFMUstate`` /
  ``fmi3SerializeFMUState``; our FMUs declare ``canSerializeFMUstate``; the bytes carry the FMU
  code's fingerprint, so an FMU refuses a state of other code);
* ``master_state.pkl``: the master's own state there (time, schedule, status counters,
  outputs read, events applied; :class:`orchestrator.master.branch.SavedPoint`);
* ``trajectory.csv``: the prefix's rows (t0 to T);
* ``prefix.json``: the manifest, written last: T requested and reached, the SHA-256 of every
  file above, and the *identity* of the prefix: each FMU's SHA-256, every parameter value bound
  (SSV files and the controller choice), the connections and the master settings.

Each run (:func:`run_from_prefix`, in a worker, on its reused instances) initializes the
instances as the prefix did, deserializes the saved states into them, restores the master's
state, applies its draw at T and flies on to the cut-off (rows from T on; its summary's
``scenario.prefix`` names the prefix folder and T). A resumed campaign finds the manifest
and does not fly the prefix again; a manifest whose identity differs from the scenario's now
(another FMU build, other parameters, another T or step count) is refused with the key that
differs, and so is a file whose hash does not match (stale or foreign state).

What may be dispersed at T: inputs and tunable parameters only (FMI 2.0 forbids setting a
fixed parameter after initialization). :func:`check_dispersions` refuses anything else before
any run is dispatched, naming the dispersion, the component and the variable's variability.
"""
from __future__ import annotations

import hashlib
import json
import os
import pickle
import shutil
import time
from pathlib import Path
from typing import Any, Mapping, Optional

#: Layout version of a saved prefix (bump when the files or the master state change).
PREFIX_FORMAT = 1
MANIFEST = "prefix.json"
MASTER_STATE = "master_state.pkl"
CSV = "trajectory.csv"


class PrefixError(ValueError):
    """A common prefix that cannot be used (one line, naming the folder or the dispersion)."""


#: What a saved master state may name besides the orchestrator's own classes.
_MASTER_STATE_GLOBALS = frozenset({
    ("builtins", "complex"), ("builtins", "frozenset"), ("builtins", "set"), ("builtins", "slice"),
    ("builtins", "float"), ("builtins", "int"), ("builtins", "bool"), ("builtins", "tuple"),
    ("builtins", "list"), ("builtins", "dict"), ("builtins", "str"), ("builtins", "bytes"),
    ("collections", "OrderedDict"), ("copyreg", "_reconstructor"), ("builtins", "object"),
})


class _MasterStateUnpickler(pickle.Unpickler):
    """Resolves only the orchestrator's classes, numpy and plain builtins (a pickle runs what it names)."""

    def find_class(self, module: str, name: str) -> Any:
        if module.startswith("orchestrator.") or module == "numpy" or module.startswith("numpy.") \
                or (module, name) in _MASTER_STATE_GLOBALS:
            return super().find_class(module, name)
        raise PrefixError(f"{self.path}: the saved master state names {module}.{name}, which is not a class "
                          "of the orchestrator (a foreign or corrupt file)")


def load_master_state(blob: bytes, path: Path) -> Any:
    """The master state saved by a prefix flight (:class:`orchestrator.master.branch.SavedPoint`).

    Read with a restricted unpickler: a file that names anything but the orchestrator's classes,
    numpy and plain builtins is refused (PrefixError naming ``path``) before it can run code.
    """
    import io

    unpickler = _MasterStateUnpickler(io.BytesIO(blob))
    unpickler.path = path
    try:
        return unpickler.load()
    except PrefixError:
        raise
    except Exception as exc:  # noqa: BLE001 (truncated or damaged bytes)
        raise PrefixError(f"{path}: the saved master state cannot be read ({type(exc).__name__}: {exc})") from None


def prefix_folder(out_dir: Path, controller: str) -> Path:
    """Where the prefix of ``controller`` is saved in a campaign folder."""
    return Path(out_dir) / "prefix" / controller


def check_dispersions(dispersions, structure, model_descriptions: Mapping[str, Any], at_s: float) -> None:
    """Refuse a dispersion that cannot be applied at T: each must set inputs or tunable parameters only.

    Raises
    ------
    PrefixError
        One line naming the dispersion, the component, the variable's causality and variability,
        and the tunable parameters that could be dispersed instead.
    """
    comps = {c.name.lower(): c.name for c in structure.components}
    variables = {c.name: {v.name: v for v in model_descriptions[c.name].modelVariables}
                 for c in structure.components}
    for d in dispersions.dispersions:
        targets = [comps.get(t.lower(), t) for t in d.apply_to] or \
            [c for c, vs in variables.items() if d.name in vs]
        for c in targets:
            v = variables.get(c, {}).get(d.name)
            if v is None:
                continue  # master_overrides names the missing component or parameter
            if v.causality == "input" or (v.causality == "parameter" and v.variability == "tunable"):
                continue
            tunable = sorted(f"{cn}.{vn}" for cn, vs in variables.items() for vn, x in vs.items()
                             if x.causality == "parameter" and x.variability == "tunable")
            raise PrefixError(f"--common-prefix-to {at_s!r}: dispersion {d.name!r} sets {c}.{d.name}, a "
                              f"{v.variability} {v.causality}: a dispersion applied at T must be an input or a "
                              f"tunable parameter (tunable here: {', '.join(tunable) or 'none'})")


def _jsonable(x: Any) -> Any:
    if isinstance(x, float):
        return repr(x)  # exact
    if isinstance(x, Mapping):
        return {str(k): _jsonable(v) for k, v in sorted(x.items())}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    return x if isinstance(x, (int, str, bool)) or x is None else repr(x)


def prefix_identity(structure, fmus: Mapping[str, Mapping[str, Any]], settings,
                    init_overrides: Mapping[str, Mapping[str, Any]], at_s: float) -> dict:
    """What a saved prefix must match to be used: FMU builds, bound parameters, wiring, settings, T.

    ``fmus``: the ``fmus`` field of :func:`orchestrator.master.result.provenance` (SHA-256 per component).
    """
    from dataclasses import asdict, is_dataclass

    from orchestrator.ssp import effective_parameters

    params = {}
    for c in structure.components:
        p = {name: pv.value for name, pv in effective_parameters(c).items()}
        p.update(init_overrides.get(c.name, {}))
        params[c.name] = p
    ms = asdict(settings) if is_dataclass(settings) else dict(vars(settings))
    return {"format": PREFIX_FORMAT, "requested_at_s": repr(float(at_s)),
            "fmus": {n: f["sha256"] for n, f in sorted(fmus.items())},
            "parameters": _jsonable(params),
            "connections": [f"{c.start_element}.{c.start_connector}->{c.end_element}.{c.end_connector}"
                            f" x{c.factor!r}+{c.offset!r}" for c in structure.connections],
            "start_time_s": repr(structure.start_time_s), "master_settings": _jsonable(ms)}


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def read_manifest(folder: Path) -> Optional[dict]:
    """The manifest of a saved prefix, or None if there is none (never flown, or killed before the end)."""
    p = Path(folder) / MANIFEST
    if not p.is_file():
        return None
    try:
        m = json.loads(p.read_text())
    except (OSError, ValueError) as exc:
        raise PrefixError(f"saved prefix {folder}: {MANIFEST} is unreadable ({exc}); delete the folder to fly the "
                          "prefix again") from None
    if not isinstance(m, dict) or m.get("format") != PREFIX_FORMAT:
        raise PrefixError(f"saved prefix {folder}: layout {m.get('format') if isinstance(m, dict) else '?'!r}, "
                          f"this code reads layout {PREFIX_FORMAT}; delete the folder to fly the prefix again")
    return m


def _differs(saved: Mapping, want: Mapping, path: str = "") -> Optional[str]:
    """The first key (dotted) where two identities differ, with both values, or None."""
    for k in sorted(set(saved) | set(want)):
        a, b = saved.get(k), want.get(k)
        here = f"{path}.{k}" if path else k
        if isinstance(a, Mapping) and isinstance(b, Mapping):
            d = _differs(a, b, here)
            if d:
                return d
        elif a != b:
            return f"{here}: saved {a!r}, now {b!r}"
    return None


def check_identity(folder: Path, manifest: Mapping, want: Mapping) -> None:
    """Raise PrefixError unless the saved prefix was flown by this scenario, these FMUs and this T."""
    d = _differs(manifest.get("identity", {}), want)
    if d:
        raise PrefixError(f"saved prefix {folder} was flown by another scenario or FMU build ({d}); it is not "
                          "used: run the campaign in a new --out folder (or delete that prefix folder and the "
                          "runs stored from it)")


def _read_checked(folder: Path, manifest: Mapping, name: str) -> bytes:
    files = manifest.get("files", {})
    if name not in files:
        raise PrefixError(f"saved prefix {folder}: the manifest lists no file {name!r}")
    try:
        data = (Path(folder) / name).read_bytes()
    except OSError as exc:
        raise PrefixError(f"saved prefix {folder}: cannot read {name}: {exc}") from None
    if _sha256(data) != files[name]:
        raise PrefixError(f"saved prefix {folder}: {name} does not match its SHA-256 in {MANIFEST} "
                          "(changed or corrupt); delete the folder to fly the prefix again")
    return data


def fly_and_save(structure, model_descriptions, settings, init_overrides: Mapping[str, Mapping[str, Any]],
                 at_s: float, folder: Path) -> dict:
    """Fly the nominal scenario to ``at_s`` once and save everything a run needs to go on (module docstring).

    The files are written to ``<folder>.part`` and the folder renamed at the end: a killed prefix
    flight leaves no manifest, and the next invocation flies it again.

    Returns
    -------
    dict
        The manifest.

    Raises
    ------
    PrefixError
        The prefix failed or reached the cut-off before ``at_s``.
    """
    from orchestrator.master.result import RunResult, provenance

    folder = Path(folder)
    tmp = folder.with_name(folder.name + ".part")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    start = structure.start_time_s if structure.start_time_s is not None else 0.0
    prefix = RunResult(master="gauss-seidel")
    prefix.scenario, prefix.fmus, prefix.versions = provenance(structure, settings)
    wall0 = time.perf_counter()
    try:
        return _fly_and_save(structure, model_descriptions, settings, init_overrides, at_s, folder, tmp, start,
                             prefix, wall0)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _fly_and_save(structure, model_descriptions, settings, init_overrides, at_s, folder, tmp, start, prefix,
                  wall0) -> dict:
    from orchestrator.master.branch import fly_prefix
    from orchestrator.master.errors import MasterError, StepFailure
    from orchestrator.master.session import Session

    files: dict[str, str] = {}
    with Session(structure, model_descriptions, tmp, settings) as session:
        try:
            saved = fly_prefix(session, prefix, start, at_s, init_overrides)
        except (MasterError, StepFailure) as exc:
            raise PrefixError(f"--common-prefix-to {at_s!r}: the nominal prefix flight failed: {exc}") from None
        for n, c in session.components.items():
            state = c.get_state()
            try:
                data = c.serialize_state(state)
            finally:
                c.free_state(state)
            (tmp / f"{n}.fmustate").write_bytes(data)
            files[f"{n}.fmustate"] = _sha256(data)
    saved.point.schedule.notes = []  # the prefix's notes stay with the prefix
    blob = pickle.dumps(saved, protocol=pickle.HIGHEST_PROTOCOL)
    (tmp / MASTER_STATE).write_bytes(blob)
    files[MASTER_STATE] = _sha256(blob)
    files[CSV] = _sha256((tmp / CSV).read_bytes())
    manifest = {"format": PREFIX_FORMAT, "requested_at_s": float(at_s), "at_s": saved.point.t_s,
                "rows": prefix.rows, "wall_time_s": time.perf_counter() - wall0,
                "created_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                "scenario": structure.display, "notes": list(prefix.notes), "files": files,
                "identity": prefix_identity(structure, prefix.fmus, settings, init_overrides, at_s)}
    (tmp / MANIFEST).write_text(json.dumps(manifest, indent=1, default=str) + "\n")
    shutil.rmtree(folder, ignore_errors=True)
    os.replace(tmp, folder)
    return manifest


def run_settings(settings, spec: Mapping[str, Any]):
    """The master settings of a run: the scenario's, with ``steps_per_stage`` from the spec."""
    from dataclasses import replace

    n = spec.get("steps_per_stage")
    return replace(settings, steps_stage1=int(n), steps_stage2=int(n)) if n else settings


def run_from_prefix(folder: Path, structure, model_descriptions, out_dir: Path, *, settings,
                    init_overrides: Mapping[str, Mapping[str, Any]], changes: Mapping[str, Mapping[str, Any]],
                    limits=None, components: Optional[Mapping[str, Any]] = None, write_csv: bool = True):
    """One run from a saved prefix: its instances set to the saved states, ``changes`` applied at T.

    ``write_csv`` False (a campaign's scratch run): no ``trajectory.csv``, the rows counted only
    (:func:`orchestrator.master.run.run_gauss_seidel`'s ``write_csv``).

    Returns
    -------
    RunResult
        Also in ``out_dir/summary.json``; ``scenario.prefix`` = {folder, at_s, requested_at_s,
        changes, prefix_csv}. Rows from T on in ``out_dir/trajectory.csv``.

    Raises
    ------
    PrefixError
        No saved prefix, one of another scenario/FMU build, a file that does not match its hash, or
        an FMU that refuses its saved state (its log message quoted).
    """
    from orchestrator.master import recorder as rec
    from orchestrator.master.branch import check_branch, fly_branch
    from orchestrator.master.errors import MasterError, StepFailure
    from orchestrator.master.result import RunResult, provenance
    from orchestrator.master.session import Session
    from orchestrator.master.stopping import RunLimits

    wall0 = time.perf_counter()
    folder = Path(folder)
    manifest = read_manifest(folder)
    if manifest is None:
        raise PrefixError(f"no saved prefix in {folder} (no {MANIFEST}): fly it first (orchestrator.campaign.runners.ensure_prefixes)")
    r = RunResult(master="gauss-seidel")
    r.scenario, r.fmus, r.versions = provenance(structure, settings)
    check_identity(folder, manifest, prefix_identity(structure, r.fmus, settings, init_overrides,
                                                     manifest["requested_at_s"]))
    try:
        check_branch(model_descriptions, changes)
    except MasterError as exc:
        raise PrefixError(str(exc).replace("--branch", "--common-prefix-to", 1)) from None
    blobs = {c.name: _read_checked(folder, manifest, f"{c.name}.fmustate") for c in structure.components}
    saved = load_master_state(_read_checked(folder, manifest, MASTER_STATE), folder / MASTER_STATE)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    r.files = {"csv": str(out_dir / CSV), "summary": str(out_dir / "summary.json")}
    if not write_csv:  # (Session.open_recorder removes a stale CSV)
        del r.files["csv"]
    r.scenario["prefix"] = {"folder": str(folder), "at_s": manifest["at_s"],
                            "requested_at_s": manifest["requested_at_s"],
                            "changes": {c: dict(v) for c, v in changes.items()},
                            "prefix_csv": str(folder / CSV), "prefix_rows": manifest.get("rows"),
                            "prefix_wall_time_s": manifest.get("wall_time_s")}
    start = structure.start_time_s if structure.start_time_s is not None else 0.0
    limits = limits if limits is not None else RunLimits()
    limits.start()
    with Session(structure, model_descriptions, out_dir, settings, components=components) as session:
        session.limits = limits
        session.caller = limits.caller()
        session.bind_roles()
        try:
            session.initialize(start, init_overrides)  # as the prefix did; then its state replaces all of it
        except StepFailure as exc:
            raise PrefixError(f"saved prefix {folder}: initialization before the state is set failed: {exc}") \
                from None
        r.scenario["parameters_applied"] = session.applied
        for n, c in session.components.items():
            state = c.deserialize_state(blobs[n])
            try:
                c.set_state(state)
            finally:
                c.free_state(state)
            errs = [m for m in c.messages if m[0] >= 3]
            if errs:
                raise PrefixError(f"saved prefix {folder}: component {n!r} refused its saved state "
                                  f"{n}.fmustate: {errs[-1][2]}")
        r.setup_time_s = time.perf_counter() - wall0
        t_loop = time.perf_counter()
        fly_branch(session, saved, changes, r, start, "dispersion", write_csv=write_csv)
        r.loop_time_s = time.perf_counter() - t_loop
        r.step_time_s = {n: c.step_time_s for n, c in session.components.items()}
        r.guidance_time_s = sum(c.step_time_s for c in session.controllers)
        r.plant_time_s = session.plant.step_time_s
    r.wall_time_s = time.perf_counter() - wall0
    rec.write_summary(out_dir / "summary.json", r.summary())
    return r


def common_prefix_note(manifests: Mapping[str, Mapping]) -> dict:
    """The campaign summary's ``common_prefix`` entry."""
    return {c: {k: m.get(k) for k in ("requested_at_s", "at_s", "rows", "wall_time_s", "created_at", "flown_now")}
            for c, m in manifests.items()}

