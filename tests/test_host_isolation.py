"""Our FMUs in any host process (issue 16; docs/design-notes.md item 7; orchestrator/build.py isolate_fmu).

Every test runs its FMUs in a *fresh* interpreter where the project is not
importable, as a foreign host sees them:

- ``foreign_python``: a virtual environment whose site-packages holds only
  links to numpy, scipy, fmpy and fmpy's imports (no ``fmus``, no
  ``orchestrator``, no ``pythonfmu``); run with ``-I`` (no PYTHON* variables,
  no user site, no script folder on ``sys.path``), from a temporary folder.
- ``installed_python``: a virtual environment with a regular (non-editable)
  ``pip install`` of a copy of this repository's sources (no ``--no-deps``
  links other than to the already installed dependencies), used for the
  ``build``/``run`` commands from empty folders and through a ``.venv``
  symbolic link.

Built once per test session (links and one ``pip install --no-deps``).
"""
from __future__ import annotations

import concurrent.futures as cf
import importlib.metadata as metadata
import itertools
import json
import os
import re
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

from orchestrator import build

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="Linux host tests")

REPO = build.REPO_ROOT
#: Distributions the foreign host has: what ``fmpy.simulate_fmu`` and our FMUs import.
FOREIGN_DISTRIBUTIONS = ("numpy", "scipy", "fmpy", "lxml", "attrs")
#: ``--steps-per-stage`` of the closed loops run as whole processes (a few seconds each): 60 is the coarsest
#: grid on which the zeroth-order loop meets its verdict tolerances (64 ft, -0.19 deg; 40 steps: 106 ft, exit 3).
STEPS = "60"


# ----------------------------------------------------------------------
# Environments

def _venv(path: Path) -> tuple[Path, Path]:
    """A virtual environment without pip at ``path``: (its python, its site-packages)."""
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(path)], check=True)
    python = path / "bin" / "python"
    site = subprocess.run([str(python), "-I", "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          check=True, capture_output=True, text=True).stdout.strip()
    return python, Path(site)


def _link_distribution(name: str, site: Path) -> None:
    """Link every top-level entry of the installed distribution ``name`` into ``site``."""
    dist = metadata.distribution(name)
    for top in sorted({f.parts[0] for f in dist.files or () if f.parts and f.parts[0] != ".."}):
        src, dst = Path(dist.locate_file(top)), site / top
        if src.exists() and not dst.exists():
            dst.symlink_to(src)


def _own_top_levels() -> set[str]:
    """Top-level entries of this project's own (editable) installation, never linked."""
    try:
        dist = metadata.distribution("als-hjb-guidance")
    except metadata.PackageNotFoundError:
        return set()
    return {f.parts[0] for f in dist.files or () if f.parts and f.parts[0] != ".."}


def _importable(python: Path, names: tuple[str, ...], cwd: Path) -> dict[str, bool]:
    code = ("import importlib.util as u, json, sys; "
            f"print(json.dumps({{n: u.find_spec(n) is not None for n in {list(names)!r}}}))")
    out = subprocess.run([str(python), "-I", "-c", code], cwd=cwd, check=True, capture_output=True, text=True)
    return json.loads(out.stdout)


@pytest.fixture(scope="session")
def foreign_python(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A python that has numpy, scipy and fmpy but neither this project nor pythonfmu."""
    root = tmp_path_factory.mktemp("foreign")
    python, site = _venv(root / "venv")
    for name in FOREIGN_DISTRIBUTIONS:
        _link_distribution(name, site)
    seen = _importable(python, ("fmpy", "numpy", "scipy", "fmus", "orchestrator", "pythonfmu"), root)
    assert seen == {"fmpy": True, "numpy": True, "scipy": True,
                    "fmus": False, "orchestrator": False, "pythonfmu": False}, seen
    return python


@pytest.fixture(scope="session")
def installed_python(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A python with a regular (non-editable) install of a copy of this repository."""
    root = tmp_path_factory.mktemp("installed")
    python, site = _venv(root / "venv")
    here = Path(sysconfig.get_paths()["purelib"])
    own = _own_top_levels()
    for entry in here.iterdir():  # the dependencies, already installed here (not this project)
        if (entry.name in own or entry.name.startswith(("__editable__", "als_hjb_guidance"))
                or entry.suffix == ".pth" or entry.name == "__pycache__"):
            continue
        (site / entry.name).symlink_to(entry)
    src = root / "src"
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info", ".pytest_cache")
    for name in ("fmus", "orchestrator", "ssp"):
        shutil.copytree(REPO / name, src / name, ignore=ignore)
    for name in ("pyproject.toml", "setup.py", "README.md"):
        shutil.copy2(REPO / name, src / name)
    proc = subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "--quiet",
                           "--no-deps", "--no-warn-script-location", str(src)],
                          capture_output=True, text=True, cwd=root)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    where = subprocess.run([str(python), "-I", "-c", "import fmus, orchestrator; print(fmus.__file__); "
                            "print(orchestrator.__file__)"], cwd=root, capture_output=True, text=True, check=True)
    for line in where.stdout.split():
        assert Path(line).is_relative_to(site), line  # the installed copy, not the checkout
    return python


@pytest.fixture(scope="session")
def installed_build(installed_python: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """``python -m orchestrator build`` of the regular install, run in an empty folder: (folder, output)."""
    folder = tmp_path_factory.mktemp("empty")
    assert not any(folder.iterdir())
    proc = subprocess.run([str(installed_python), "-m", "orchestrator", "build"], cwd=folder,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return folder, proc.stdout


def _run_script(python: Path, script: str, args: list[str], cwd: Path, timeout: float = 300) -> dict:
    """Run ``script`` with ``python -I`` in ``cwd``; its last stdout line is JSON; exit code 0 required."""
    path = cwd / "host_script.py"
    path.write_text(script)
    proc = subprocess.run([str(python), "-I", str(path), *args], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout)
    assert proc.returncode == 0, f"exit code {proc.returncode}\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return json.loads(proc.stdout.strip().splitlines()[-1])


# ----------------------------------------------------------------------
# One FMU after another in one foreign process

SIMULATE = {
    "Vehicle": dict(start_time=35.0, stop_time=60.0, output_interval=0.5, start_values={"alpha_deg": 3.0}),
    "Guidance": dict(start_time=35.0, stop_time=40.0, output_interval=0.5),
    "OpenLoop": dict(start_time=35.0, stop_time=40.0, output_interval=0.5),
}

SEQUENCE_SCRIPT = r'''
import json, os, shutil, sys, tempfile
from fmpy import extract, simulate_fmu

plan = json.loads(sys.argv[1])
path_before = list(sys.path)
out = {}
for i, (name, fmu, kwargs) in enumerate(plan):
    unzipdir = tempfile.mkdtemp(prefix=f"unpack_{i}_")
    extract(fmu, unzipdir)
    res = simulate_fmu(unzipdir, **kwargs)
    shutil.rmtree(unzipdir)
    assert not os.path.exists(unzipdir)
    # Every output but wall times (update_time_s) must not depend on what ran before in the process.
    out[f"{i}:{name}"] = {n: [repr(float(v)) for v in res[n]] for n in res.dtype.names if "update_time" not in n}
out["_host"] = {"sys_path_unchanged": sys.path == path_before,
                "host_names_imported": sorted(m for m in sys.modules if m.split(".")[0] in ("fmus", "pythonfmu")),
                "code_modules": sorted(m for m in sys.modules if m.startswith(("vehicle_fmu", "guidance_fmu",
                                                                             "openloop_fmu")))}
print(json.dumps(out))
'''


SNIPPET = r'''
import json, sys
from fmpy import simulate_fmu
a = simulate_fmu(sys.argv[1], start_time=35, stop_time=40, output_interval=0.5,
                 start_values={'cache_dir': sys.argv[3]})
b = simulate_fmu(sys.argv[2], start_time=35, stop_time=60, output_interval=0.5, start_values={'alpha_deg': 3.0})
print(json.dumps([len(a), len(b), float(b['h_ft'][-1])]))
'''


def test_every_ordered_pair_and_triple_of_our_fmus_in_a_foreign_host(foreign_python, built_fmus, tmp_path):
    names = ("Vehicle", "Guidance", "OpenLoop")
    # The 6 orders of the 3 FMUs: each triple once, each ordered pair once as the first two of a process.
    orders = list(itertools.permutations(names))
    # The open loop solves the shooting optimum once (warm-up process) and loads it in the 6 runs: the load
    # is a lazy import (fmus_<tag>.openloop.io) from an FMU whose first unpack folder is long deleted.
    # The warm-up is the snippet (fmpy unpacks each FMU to its own temporary folder and deletes it).
    cache = tmp_path / "shooting_cache"
    kwargs = dict(SIMULATE, OpenLoop=dict(SIMULATE["OpenLoop"], start_values={"cache_dir": str(cache)}))
    warm = tmp_path / "warm_up"
    warm.mkdir()
    n_a, n_b, h = _run_script(foreign_python, SNIPPET, [str(built_fmus["OpenLoop"]), str(built_fmus["Vehicle"]),
                                                        str(cache)], warm)
    assert (n_a, n_b) == (11, 51) and h > 9406.0
    assert list(cache.glob("*.json")), "the open loop stored no solution"

    def one(order):
        cwd = tmp_path / "_".join(order)
        cwd.mkdir()
        plan = [(n, str(built_fmus[n]), kwargs[n]) for n in order]
        return order, _run_script(foreign_python, SEQUENCE_SCRIPT, [json.dumps(plan)], cwd)

    with cf.ThreadPoolExecutor(2) as pool:
        results = list(pool.map(one, orders))
    by_fmu: dict[str, list[dict]] = {n: [] for n in names}
    for order, out in results:
        host = out.pop("_host")
        assert host["sys_path_unchanged"], order
        assert host["host_names_imported"] == [], (order, host)  # never the host's fmus or pythonfmu
        assert len(host["code_modules"]) == 3, (order, host)  # three FMUs, three copies of the code
        for key, series in out.items():
            by_fmu[key.split(":")[1]].append(series)
    for name, runs in by_fmu.items():
        assert len(runs) == 6
        assert all(r == runs[0] for r in runs[1:]), f"{name} gives different results in another position"
    vehicle = by_fmu["Vehicle"][0]
    h = [float(x) for x in vehicle["h_ft"]]
    assert float(vehicle["time"][-1]) == 60.0 and h[0] == 9406.0 and h[-1] > 2 * h[0]  # it flew
    for name in ("Guidance", "OpenLoop"):
        alpha = [float(x) for x in by_fmu[name][0]["alpha_deg"]]
        assert len(alpha) == 11 and all(abs(a) < 30.0 for a in alpha), (name, alpha)


# ----------------------------------------------------------------------
# Two Vehicle FMUs built from different code, in one process

def _vehicle_variant(root: Path, label: str) -> Path:
    """A copy of the fmus package whose Vehicle has another description and reports it (String output)."""
    pkg = root / "fmus"
    shutil.copytree(REPO / "fmus", pkg, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    table = pkg / "vehicle" / "slave.py"
    text = table.read_text()
    text, n1 = re.subn(r'DESCRIPTION = \("', f'DESCRIPTION = ("[{label}] ', text, count=1)
    text, n2 = re.subn(r"(\nVARIABLES = \(\n)",
                       r'\1    output("code_description", "", "the description of the code that runs (test)", '
                       r'type=str, exact=DESCRIPTION),\n', text, count=1)
    assert n1 == n2 == 1, "fmus/vehicle/slave.py changed: update this test's patch"
    table.write_text(text)
    return pkg / "vehicle" / "vehicle_fmu.py"


TWO_VEHICLES_SCRIPT = r'''
import ctypes, gc, json, shutil, struct, sys, tempfile
from pathlib import Path
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

def local_symbol_value(path, name):
    """st_value of a symbol of an ELF64 file's .symtab (local symbols are not in .dynsym)."""
    data = Path(path).read_bytes()
    shoff, = struct.unpack_from("<Q", data, 0x28)
    shentsize, shnum = struct.unpack_from("<HH", data, 0x3A)
    secs = [struct.unpack_from("<IIQQQQIIQQ", data, shoff + i * shentsize) for i in range(shnum)]
    for s in secs:
        if s[1] == 2:  # SHT_SYMTAB
            strtab = secs[s[6]][4]
            for off in range(s[4], s[4] + s[5], 24):
                st_name, _, _, _, st_value, _ = struct.unpack_from("<IBBHQQ", data, off)
                if data[strtab + st_name:data.index(b"\0", strtab + st_name)].decode() == name:
                    return st_value
    raise KeyError(name)

def load_base(path):
    real = str(Path(path).resolve())
    for line in open("/proc/self/maps"):
        f = line.split()
        if len(f) >= 6 and f[5] == real and int(f[2], 16) == 0:
            return int(f[0].split("-")[0], 16)
    raise LookupError(real)

class Instance:
    def __init__(self, fmu, name):
        self.md = read_model_description(fmu)
        self.dir = tempfile.mkdtemp(prefix=name + "_")
        extract(fmu, self.dir)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.s = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir,
                           modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.s.instantiate()
        lib = Path(self.dir) / "binaries" / "linux64" / (self.md.coSimulation.modelIdentifier + ".so")
        # pythonfmu's static std::shared_ptr<PyState>: empty after our slave settled (fmus/common/host.py).
        self.py_state = ctypes.string_at(load_base(lib) + local_symbol_value(lib, "_ZN12_GLOBAL__N_17pyStateE"),
                                         16).hex()
        self.s.setupExperiment(startTime=35.0)
        self.s.enterInitializationMode()
        self.s.exitInitializationMode()
    def description(self):
        return self.s.getString([self.vr["code_description"]])[0].decode()
    def fly(self, n):
        self.s.setReal([self.vr["alpha_deg"]], [3.0])
        for k in range(n):
            self.s.doStep(currentCommunicationPoint=35.0 + 0.5 * k, communicationStepSize=0.5)
        return self.s.getReal([self.vr["h_ft"]])[0]
    def free(self):
        self.s.terminate()
        self.s.freeInstance()
        shutil.rmtree(self.dir)

a_fmu, b_fmu = sys.argv[1:3]
out = {}
a, b = Instance(a_fmu, "a"), Instance(b_fmu, "b")          # both alive at once
out["together"] = [a.description(), b.description(), a.fly(10), b.fly(10)]
out["py_state"] = [a.py_state, b.py_state]
a.free(); b.free()
b2 = Instance(b_fmu, "b2"); out["b_after"] = [b2.description(), b2.fly(10)]; b2.free()  # folders deleted between
a2 = Instance(a_fmu, "a2"); out["a_after"] = [a2.description(), a2.fly(10)]; a2.free()
# pythonfmu's findClass drops one reference of the slave module's dict per instantiation; host.py gives it back.
refs = {}
for m in [m for m in sys.modules if m.startswith("vehicle_fmu_")]:
    d = vars(sys.modules[m])
    refs[m] = [sys.getrefcount(d) - 1, len(gc.get_referrers(d))]
out["refs"] = refs
print(json.dumps(out))
'''


def test_two_vehicle_fmus_built_from_different_code_each_run_their_own(foreign_python, tmp_path):
    fmus = {}
    for label in ("variant A", "variant B"):
        script = _vehicle_variant(tmp_path / label.replace(" ", "_"), label)
        fmus[label] = build.build_fmu(script, tmp_path / ("out_" + label.replace(" ", "_")))
    modules = {label: build.fmu_code_module(f) for label, f in fmus.items()}
    assert len(set(modules.values())) == 2, modules
    out = _run_script(foreign_python, TWO_VEHICLES_SCRIPT, [str(fmus["variant A"]), str(fmus["variant B"])],
                      tmp_path)
    desc_a, desc_b, h_a, h_b = out["together"]
    assert desc_a.startswith("[variant A] ALS vehicle") and desc_b.startswith("[variant B] ALS vehicle")
    assert h_a == h_b > 9406.0  # same physics in both copies
    assert out["b_after"] == [desc_b, h_b] and out["a_after"] == [desc_a, h_a]
    assert out["py_state"] == ["0" * 32, "0" * 32]
    assert sorted(out["refs"]) == sorted(modules.values())
    for module, (refcount, referrers) in out["refs"].items():
        assert refcount >= referrers, (module, refcount, referrers)


# ----------------------------------------------------------------------
# A regular install, from an empty folder, and repeated runs exiting 0

def test_regular_install_builds_and_runs_the_default_scenario_from_an_empty_folder(installed_python,
                                                                                     installed_build):
    folder, output = installed_build
    for name in ("Vehicle.fmu", "Guidance.fmu", "OpenLoop.fmu", "closed_loop.ssp", "open_loop.ssp"):
        assert (folder / "build" / name).is_file(), output
    for scenario in ("build/closed_loop.ssp", "ssp/closed_loop.ssd"):  # the archive; the README's SSD path
        out = folder / ("r_" + scenario.replace("/", "_"))
        proc = subprocess.run([str(installed_python), "-m", "orchestrator", "run", scenario, "--steps-per-stage",
                               STEPS, "--no-plot", "--out", str(out)], cwd=folder, capture_output=True, text=True,
                              timeout=300)
        assert proc.returncode == 0, proc.stdout + proc.stderr
        summary = json.loads((out / "summary.json").read_text())
        assert summary["status"] == "ok", summary["message"]
        assert all(re.fullmatch(r"[a-z]+_fmu_[0-9a-f]{12}", f["code"]) for f in summary["fmus"].values())
    check = ("from orchestrator import ssp; from orchestrator.campaign.config import DEFAULT_DISPERSIONS; "
             "from orchestrator.comparison.runs import CLOSED_LOOP_SSD; "
             "print(ssp.SSP_DIR, DEFAULT_DISPERSIONS.is_file(), CLOSED_LOOP_SSD.is_file())")
    proc = subprocess.run([str(installed_python), "-I", "-c", check], cwd=folder, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    ssp_dir, dispersions, closed = proc.stdout.split()
    assert Path(ssp_dir).parts[-2:] == ("orchestrator", "scenarios") and dispersions == closed == "True"


#: Runs per folder. The crash this guards against (issue 16: pythonfmu 0.7.0's exit-time use-after-free)
#: ended 6 of 8 runs in the worst folder; at even a 30 % rate, 15 clean runs in each of two folders
#: miss it with probability 0.7^30 < 1e-4.
REPEATED_RUNS = 15


def _repeated_runs(python: Path, cwd: Path, archive: Path) -> list[str]:
    failures = []
    for i in range(REPEATED_RUNS):
        proc = subprocess.run([str(python), "-m", "orchestrator", "run", str(archive), "--steps-per-stage", STEPS,
                               "--no-plot", "--out", str(cwd / "r")], cwd=cwd, capture_output=True, text=True,
                              timeout=300)
        if proc.returncode != 0 or "ok: engine cut-off" not in proc.stdout:
            failures.append(f"run {i}: exit code {proc.returncode}: {proc.stderr[-300:]}")
    return failures


@pytest.mark.slow
def test_repeated_closed_loop_runs_exit_0_installed_and_through_a_symlinked_venv(installed_python, installed_build,
                                                                                tmp_path):
    folder, _ = installed_build
    archive = folder / "build" / "closed_loop.ssp"
    other = tmp_path / "another_folder"
    other.mkdir()
    project = tmp_path / "project"
    project.mkdir()
    (project / ".venv").symlink_to(installed_python.parent.parent, target_is_directory=True)
    linked = project / ".venv" / "bin" / "python"
    with cf.ThreadPoolExecutor(2) as pool:
        direct = pool.submit(_repeated_runs, installed_python, other, archive)
        via_link = pool.submit(_repeated_runs, linked, project, archive)
        failures = {"regular install": direct.result(), "venv through a symbolic link": via_link.result()}
    assert failures == {"regular install": [], "venv through a symbolic link": []}, failures
