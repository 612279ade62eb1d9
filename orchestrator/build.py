"""Build the project's FMUs with pythonfmu (``python -m orchestrator build``).

Each FMU script (``fmus/<part>/<part>_fmu.py``) is built as

    pythonfmu build -f <script> <staged copy of fmus> -d <out_dir>

in a subprocess of the current interpreter (so that a build neither
pollutes this process's ``sys.path``/``sys.modules`` nor sees stale imported
modules). The ``fmus`` package is staged into a temporary folder first,
without ``__pycache__``, ``*.pyc``, ``*.fmu`` or test caches, and shipped in
the FMU's ``resources`` folder, where the pythonfmu loader imports it.

Isolation (:func:`isolate_fmu`, applied to every FMU built here): pythonfmu
runs every FMU in the host's interpreter, where ``sys.modules`` is shared, so
the packages an FMU ships (``fmus``, pythonfmu's own copy) and its slave
module (``resources/slavemodule.txt``) are renamed inside the FMU to
``<name>_<tag>``, ``tag`` the first 12 hex digits of the SHA-256 of
everything under ``resources/``; imports of those packages are rewritten. Two
FMUs built from different code so never share a module, and no FMU imports
the host's ``fmus`` or ``pythonfmu`` (docs/design-notes.md item 7).

Rebuild policy: an FMU is rebuilt only when it does not exist or when any file
of the ``fmus`` package (which every FMU ships whole) or the script is newer
than the FMU; ``force=True`` (``--force``) always rebuilds. An existing FMU
is recognised by its ``resources/slavemodule.txt`` (the script's module name and tag),
so the model identifier (the slave's class name, e.g. ``Vehicle``) need not be
known before building.

Failures raise :class:`BuildError` carrying pythonfmu's output; nothing fails
silently.
"""
from __future__ import annotations

import argparse
import ast
import hashlib
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import zipfile
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Optional, Sequence

#: The repository root (the folder holding the ``fmus`` package).
REPO_ROOT = Path(__file__).resolve().parent.parent

#: FMU scripts, relative to the repository root, in build order.
FMU_SCRIPTS: tuple[str, ...] = (
    "fmus/vehicle/vehicle_fmu.py",
    "fmus/guidance/guidance_fmu.py",
    "fmus/openloop/openloop_fmu.py",
    "ssp/examples/user_plant_fmu.py",  # an example of a user's own plant (ssp/user_plant.ssd)
)

#: FMI 3.0 FMU scripts (pythonfmu3), built into ``<out_dir>/fmi3`` by :func:`build_all_fmi3`.
FMU3_SCRIPTS: tuple[str, ...] = (
    "fmus/vehicle/vehicle_fmu3.py",
    "fmus/guidance/guidance_fmu3.py",
    "fmus/openloop/openloop_fmu3.py",
)

#: Subfolder of the build folder for the FMI 3.0 FMUs and their SSP archives.
FMI3_SUBDIR = "fmi3"

_IGNORE = shutil.ignore_patterns("__pycache__", "*.pyc", "*.pyo", "*.fmu", ".pytest_cache",
                                 ".hypothesis", "*.egg-info")


#: Top-level packages an FMU may ship in ``resources/`` that :func:`isolate_fmu` renames.
ISOLATED_PACKAGES: tuple[str, ...] = ("fmus", "pythonfmu", "pythonfmu3")

#: Digits of the content tag.
TAG_DIGITS = 12


class BuildError(RuntimeError):
    """An FMU could not be built; the message carries pythonfmu's output."""


@dataclass(frozen=True)
class BuildResult:
    """Outcome of building one FMU.

    Attributes
    ----------
    script : Path
        The FMU script.
    fmu : Path
        The FMU file.
    rebuilt : bool
        False when the FMU was up to date and left as it was.
    wall_time_s : float
        Wall time of the build, s.
    """

    script: Path
    fmu: Path
    rebuilt: bool
    wall_time_s: float


# ----------------------------------------------------------------------
def present_scripts(repo: Path = REPO_ROOT) -> list[Path]:
    """The FMU scripts of :data:`FMU_SCRIPTS` that exist in ``repo``."""
    return [repo / s for s in FMU_SCRIPTS if (repo / s).is_file()]


def _package_dir(script: Path) -> Path:
    """The ``fmus`` package folder to ship with ``script``.

    The ``fmus`` package above the script if there is one (a script of the
    package), else this repository's ``fmus`` (e.g. a test-only FMU script
    kept outside the package).
    """
    script = script.resolve()
    for parent in script.parents:
        if parent.name == "fmus" and (parent / "__init__.py").is_file():
            return parent
    return REPO_ROOT / "fmus"


def _newest_mtime(paths: Iterable[Path]) -> float:
    newest = 0.0
    for root in paths:
        if root.is_file():
            newest = max(newest, root.stat().st_mtime)
            continue
        for dirpath, dirnames, filenames in os.walk(root):
            dirnames[:] = [d for d in dirnames if d not in ("__pycache__", ".pytest_cache", ".hypothesis")]
            for f in filenames:
                if f.endswith((".pyc", ".pyo", ".fmu")):
                    continue
                newest = max(newest, (Path(dirpath) / f).stat().st_mtime)
    return newest


def existing_fmu(script: Path, out_dir: Path) -> Optional[Path]:
    """The FMU in ``out_dir`` built from ``script`` (by its slavemodule.txt), or None."""
    out_dir = Path(out_dir)
    if not out_dir.is_dir():
        return None
    built_as = re.compile(re.escape(Path(script).stem) + rf"(_[0-9a-f]{{{TAG_DIGITS}}})?")
    for fmu in sorted(out_dir.glob("*.fmu")):
        module = fmu_code_module(fmu)
        if module is not None and built_as.fullmatch(module):
            return fmu
    return None


def builder_options(script: Path) -> list[str]:
    """Command-line options of the pythonfmu(3) build for ``script``.

    A script that says ``FMU_STATE_CAPABLE = True`` (its slave mixes in
    :class:`fmus.common.slave.SlaveCore`) gets ``--handle-state --serialize-state``:
    the builder writes ``canGetAndSetFMUstate``/``canSerializeFMUstate`` from
    these options, whatever the slave's model description says.
    """
    text = Path(script).read_text(encoding="utf-8")
    if re.search(r"^FMU_STATE_CAPABLE\s*=\s*True\b", text, re.M):
        return ["--handle-state", "--serialize-state"]
    return []


def code_tag(entries: Iterable[tuple[str, bytes]]) -> str:
    """The content tag of an FMU's code: SHA-256 of its ``resources/`` entries (name and bytes), 12 hex digits."""
    h = hashlib.sha256()
    for name, data in sorted(entries):
        h.update(name.encode("utf-8") + b"\0" + len(data).to_bytes(8, "little") + data)
    return h.hexdigest()[:TAG_DIGITS]


def _import_statements(tree: ast.AST) -> Iterable[ast.AST]:
    """Every ``import``/``from ... import`` statement of ``tree``, in :func:`ast.walk`'s (breadth-first) order.

    Statements sit only in the bodies of modules, statements, exception handlers and match cases, never
    inside expressions; so only those nodes are descended into (what made the whole-tree walk cost
    about half of every FMU build: every expression node of every shipped file, for every FMU).
    """
    todo = deque([tree])
    while todo:
        node = todo.popleft()
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
            continue
        todo.extend(c for c in ast.iter_child_nodes(node)
                    if isinstance(c, (ast.stmt, ast.excepthandler, ast.match_case)))


def _rewrite_imports(source: str, renames: dict[str, str], where: str) -> str:
    """``source`` with absolute imports of the packages in ``renames`` renamed.

    Only ``from X... import`` statements are rewritten (``import X.y`` would
    bind a different name); any import of a renamed package left over is a
    :class:`BuildError` naming the file and line.
    """
    names = "|".join(re.escape(n) for n in renames)
    pattern = re.compile(rf"^(\s*from\s+)({names})(?=[.\s])", re.MULTILINE)
    out = pattern.sub(lambda m: m.group(1) + renames[m.group(2)], source)
    try:
        tree = ast.parse(out)
    except SyntaxError as exc:
        raise BuildError(f"{where}: cannot parse after renaming the imports: {exc}") from exc
    for node in _import_statements(tree):
        if isinstance(node, ast.Import):
            mods = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            mods = [node.module]
        else:
            continue
        for mod in mods:
            if mod.split(".")[0] in renames:
                raise BuildError(f"{where}, line {node.lineno}: import of {mod!r} cannot be renamed for "
                                 f"isolation; write it as 'from {mod} import ...'")
    return out


def isolate_fmu(fmu: Path, packages: Sequence[str] = ISOLATED_PACKAGES) -> str:
    """Rename the code an FMU ships so that it cannot collide with other code in a host process.

    In ``resources/``, each top-level package of ``packages`` present and the
    slave module named in ``slavemodule.txt`` get the suffix ``_<tag>``
    (:func:`code_tag` of the ``resources/`` entries before renaming), imports
    of them in every ``.py`` file are rewritten, and ``slavemodule.txt`` names
    the renamed module. Everything else (model description, binaries,
    documentation) is copied unchanged. Works for FMI 2.0 (pythonfmu) and
    FMI 3.0 (pythonfmu3) FMUs alike. Rewrites ``fmu`` in place.

    Returns
    -------
    str
        The tag.

    Raises
    ------
    BuildError
        If the FMU has no ``resources/slavemodule.txt``, is already isolated,
        or has an import that cannot be renamed.
    """
    fmu = Path(fmu)
    with zipfile.ZipFile(fmu) as z:
        infos = z.infolist()
        data = {i.filename: z.read(i) for i in infos if not i.is_dir()}
    try:
        module = data["resources/slavemodule.txt"].decode("utf-8").strip()
    except KeyError as exc:
        raise BuildError(f"{fmu}: no resources/slavemodule.txt (not a pythonfmu FMU?)") from exc
    if re.search(rf"_[0-9a-f]{{{TAG_DIGITS}}}$", module):
        raise BuildError(f"{fmu}: already isolated (slave module {module!r})")
    tag = code_tag((n, b) for n, b in data.items() if n.startswith("resources/"))
    present = [p for p in packages if f"resources/{p}/__init__.py" in data]
    renames = {p: f"{p}_{tag}" for p in present + [module]}
    out: dict[str, bytes] = {}
    for name, blob in data.items():
        new_name = name
        if name.startswith("resources/"):
            rel = name[len("resources/"):]
            first, sep, rest = rel.partition("/")
            if sep and first in present:
                new_name = f"resources/{renames[first]}/{rest}"
            elif not sep and rel == f"{module}.py":
                new_name = f"resources/{renames[module]}.py"
            if name.endswith(".py"):
                blob = _rewrite_imports(blob.decode("utf-8"), renames, f"{fmu.name}!{name}").encode("utf-8")
        if name == "resources/slavemodule.txt":
            blob = renames[module].encode("utf-8")
        out[new_name] = blob
    tmp = fmu.with_name(fmu.name + ".isolating")
    with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as z:
        for name in sorted(out, key=lambda n: (n != "modelDescription.xml", n)):
            z.writestr(name, out[name])
    os.replace(tmp, fmu)
    return tag


def fmu_code_module(fmu: Path) -> Optional[str]:
    """The slave module an FMU names in ``resources/slavemodule.txt`` (``<script>_<tag>`` once isolated)."""
    try:
        with zipfile.ZipFile(fmu) as z:
            return z.read("resources/slavemodule.txt").decode("utf-8").strip()
    except (KeyError, zipfile.BadZipFile, OSError):
        return None


def build_fmu_result(script: Path, out_dir: Path, *, force: bool = False,
                     timeout_s: float = 300.0, builder: str = "pythonfmu") -> BuildResult:
    """Build one FMU from ``script`` into ``out_dir`` (see the module docstring).

    Parameters
    ----------
    script : Path
        An FMU script (inside the ``fmus`` package, or anywhere: then this
        repository's ``fmus`` package is shipped with it).
    out_dir : Path
        Destination folder (created if missing).
    force : bool, optional
        Rebuild even if the FMU is newer than every source file.
    timeout_s : float, optional
        Time limit of the pythonfmu subprocess, s.
    builder : str, optional
        The builder module: ``pythonfmu`` (FMI 2.0) or ``pythonfmu3`` (FMI 3.0).

    Returns
    -------
    BuildResult

    Raises
    ------
    BuildError
        If the script is missing or pythonfmu fails (its output is in the message).
    """
    t0 = time.perf_counter()
    script = Path(script).resolve()
    out_dir = Path(out_dir).resolve()
    if not script.is_file():
        raise BuildError(f"FMU script {script} does not exist")
    package = _package_dir(script)
    old = existing_fmu(script, out_dir)
    if old is not None and not force and old.stat().st_mtime >= _newest_mtime([package, script]):
        return BuildResult(script, old, False, time.perf_counter() - t0)
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="fmubuild_") as tmp:
        staged = Path(tmp) / "fmus"
        shutil.copytree(package, staged, ignore=_IGNORE)
        dest = Path(tmp) / "out"
        dest.mkdir()
        cmd = [sys.executable, "-m", builder, "build", "-f", str(script), str(staged), "-d", str(dest),
               *builder_options(script)]
        env = dict(os.environ)
        # The script imports ``fmus``: make the package importable at build time
        # even without an installed project, and keep bytecode out of the sources.
        env["PYTHONPATH"] = os.pathsep.join([str(package.parent)] + (
            [env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
        env["PYTHONDONTWRITEBYTECODE"] = "1"
        try:
            proc = subprocess.run(cmd, cwd=tmp, env=env, capture_output=True, text=True, timeout=timeout_s)
        except subprocess.TimeoutExpired as exc:
            raise BuildError(f"pythonfmu build of {script} timed out after {timeout_s} s") from exc
        built = sorted(dest.glob("*.fmu"))
        if proc.returncode != 0 or len(built) != 1:
            raise BuildError(
                f"pythonfmu build of {script} failed (exit code {proc.returncode}, "
                f"{len(built)} FMU files):\n{proc.stdout}\n{proc.stderr}")
        isolate_fmu(built[0])
        target = out_dir / built[0].name
        if old is not None and old != target:
            old.unlink()
        # Move into place (os.replace is atomic on one file system; copy first across them).
        tmp_target = out_dir / (built[0].name + ".part")
        shutil.copy2(built[0], tmp_target)
        os.replace(tmp_target, target)
    return BuildResult(script, target, True, time.perf_counter() - t0)


def build_fmu(script: Path, out_dir: Path, *, force: bool = False) -> Path:
    """Build one FMU from ``script`` into ``out_dir``; return the FMU's path.

    See :func:`build_fmu_result` (same parameters) for the policy and errors.
    """
    return build_fmu_result(script, out_dir, force=force).fmu


def build_fmu3_result(script: Path, out_dir: Path, *, force: bool = False) -> BuildResult:
    """Build one FMI 3.0 FMU from ``script`` with pythonfmu3 into ``out_dir``.

    The same staging and packing of the ``fmus`` package as :func:`build_fmu_result`
    (whose policy and errors apply), with pythonfmu3 as the builder.
    """
    return build_fmu_result(script, out_dir, force=force, builder="pythonfmu3")


def build_all_fmi3(out_dir: Path = Path("build"), *, force: bool = False,
                   repo: Path = REPO_ROOT) -> list[Path]:
    """Build every FMI 3.0 script of :data:`FMU3_SCRIPTS` present in ``repo`` into ``out_dir/fmi3``."""
    scripts = [repo / s for s in FMU3_SCRIPTS if (repo / s).is_file()]
    return [build_fmu3_result(s, Path(out_dir) / FMI3_SUBDIR, force=force).fmu for s in scripts]


def build_all(out_dir: Path = Path("build"), *, force: bool = False,
              repo: Path = REPO_ROOT) -> list[Path]:
    """Build every FMU script of :data:`FMU_SCRIPTS` present in ``repo``.

    Returns
    -------
    list of Path
        The FMUs, in the order of :data:`FMU_SCRIPTS` (missing scripts skipped).

    Raises
    ------
    BuildError
        On the first failing build.
    """
    return [build_fmu(s, out_dir, force=force) for s in present_scripts(repo)]


# ----------------------------------------------------------------------
# CLI: ``python -m orchestrator build`` (orchestrator/cli.py calls these)

def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``build`` subcommand's options to ``parser``."""
    parser.add_argument("-o", "--out-dir", type=Path, default=Path("build"),
                        help="folder for the FMUs (default: build)")
    parser.add_argument("--force", action="store_true",
                        help="rebuild even when the FMUs are newer than their sources")
    parser.add_argument("scripts", nargs="*", type=Path,
                        help="FMU scripts to build (default: every one present of "
                             + ", ".join(FMU_SCRIPTS) + ", and the FMI 3.0 ones into <out-dir>/"
                             + FMI3_SUBDIR + ")")
    parser.add_argument("--no-fmi3", action="store_true",
                        help="skip the FMI 3.0 FMUs (pythonfmu3) and their SSP archives")


def main(args: argparse.Namespace) -> int:
    """Run the ``build`` subcommand; print what was built; return an exit code."""
    scripts = [Path(s) for s in args.scripts] or present_scripts()
    if not scripts:
        print("no FMU script found", file=sys.stderr)
        return 1
    status = 0
    for script in scripts:
        try:
            r = build_fmu_result(script, args.out_dir, force=args.force)
        except BuildError as exc:
            print(f"FAILED {script}: {exc}", file=sys.stderr)
            status = 1
            continue
        what = "built" if r.rebuilt else "up to date"
        print(f"{what:10s} {r.fmu}  (from {script}, {r.wall_time_s:.1f} s)")
    # Pack the scenarios ssp/*.ssd into <out_dir>/<name>.ssp with these FMUs (orchestrator/ssp).
    from orchestrator import ssp

    try:
        packed, skipped = ssp.pack_all(args.out_dir)
    except ssp.SSPError as exc:
        print(f"FAILED packing the scenarios: {exc}", file=sys.stderr)
        return 1
    for p in packed:
        print(f"{'packed':10s} {p}")
    for line in skipped:
        print(f"{'skipped':10s} {line}")
    if not args.scripts and not getattr(args, "no_fmi3", False):
        status = max(status, _build_fmi3(args))
    return status


def _build_fmi3(args: argparse.Namespace) -> int:
    """The FMI 3.0 FMUs into ``<out_dir>/fmi3`` and the scenarios packed with them there."""
    from orchestrator import ssp

    status = 0
    out3 = Path(args.out_dir) / FMI3_SUBDIR
    for script in [REPO_ROOT / s for s in FMU3_SCRIPTS if (REPO_ROOT / s).is_file()]:
        try:
            r = build_fmu3_result(script, out3, force=args.force)
        except BuildError as exc:
            print(f"FAILED {script}: {exc}", file=sys.stderr)
            status = 1
            continue
        what = "built" if r.rebuilt else "up to date"
        print(f"{what:10s} {r.fmu}  (FMI 3.0, from {script}, {r.wall_time_s:.1f} s)")
    try:
        packed, skipped = ssp.pack_all(out3, fmi_versions=("3.0",))
    except ssp.SSPError as exc:
        print(f"FAILED packing the scenarios with the FMI 3.0 FMUs: {exc}", file=sys.stderr)
        return 1
    for p in packed:
        print(f"{'packed':10s} {p}  (FMI 3.0)")
    for line in skipped:
        print(f"{'skipped':10s} {line}")
    return status


def _cli(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m orchestrator.build", description=__doc__.splitlines()[0])
    add_arguments(parser)
    return main(parser.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(_cli())
