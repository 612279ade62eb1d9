"""No import cycles in the fmus package (CONTRIBUTING: small modules, no import cycles), function-level
imports included: a static check of the import graph (ast), so it cannot pass by import order."""
from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _graph(package: str) -> dict[str, set[str]]:
    base = ROOT / package
    files = {".".join(p.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__"): p
             for p in base.rglob("*.py")}
    graph = {}
    for name, path in files.items():
        deps = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == package:
                deps.add(node.module)
                deps.update(f"{node.module}.{a.name}" for a in node.names)
            elif isinstance(node, ast.Import):
                deps.update(a.name for a in node.names)
        graph[name] = {d for d in deps if d in files and d != name}
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    color, stack, found = {}, [], []

    def visit(u):
        color[u] = 1
        stack.append(u)
        for v in sorted(graph[u]):
            if color.get(v) == 1:
                found.append(stack[stack.index(v):] + [v])
            elif not color.get(v):
                visit(v)
        color[u] = 2
        stack.pop()

    for m in sorted(graph):
        if not color.get(m):
            visit(m)
    return found


def test_fmus_has_no_import_cycle():
    graph = _graph("fmus")
    assert "fmus.guidance.law" in graph and "fmus.guidance.orders" in graph["fmus.guidance.law"]
    assert _cycles(graph) == []


def test_the_cycle_detector_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == [["a", "b", "c", "a"]]


#: Packages that take 0.1-0.5 s each to import: loaded only by the functions that use them, so that a
#: process that loads our FMUs or starts a run, a campaign worker or a compare worker does not pay
#: for them at start-up (issue 12: start-up cost).
HEAVY_PACKAGES = ("scipy", "matplotlib", "dask", "distributed", "pandas", "numba")

#: Modules a fresh process loads to host our FMUs or to run the master (``run``, the campaign and the
#: comparison's workers).
START_UP_MODULES = ("fmus.vehicle.slave", "fmus.guidance.slave", "fmus.openloop.slave",
                    "fmus.vehicle.vehicle_fmu", "fmus.guidance.guidance_fmu", "fmus.openloop.openloop_fmu",
                    "orchestrator.cli", "orchestrator.master.run", "orchestrator.master.session",
                    "orchestrator.comparison.runs", "orchestrator.campaign.executor",
                    "orchestrator.campaign.runners", "orchestrator.campaign.dispersions")


def test_start_up_modules_import_no_heavy_package():
    """A fresh interpreter that imports the FMUs' slaves and the master loads none of HEAVY_PACKAGES
    (scipy.optimize alone cost each such process about 0.4 s: the plant's cut-off root, the chapter 8
    orders' scipy.integrate through the order registry, the campaign's scipy.special)."""
    import subprocess
    import sys

    code = ("import sys\n" + "".join(f"import {m}\n" for m in START_UP_MODULES)
            + f"print(' '.join(sorted({{k.split('.')[0] for k in sys.modules}} & set({HEAVY_PACKAGES!r}))))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == [], f"imported at start-up: {out.stdout.strip()}"


def test_a_closed_loop_run_process_imports_no_heavy_package(built_fmus, tmp_path):
    """``python -m orchestrator run`` of the default closed loop (both FMUs loaded, flown to the cut-off, whose
    root is found by fmus.vehicle.roots): ``-X importtime`` lists none of HEAVY_PACKAGES. 20 steps per stage:
    the verdict may miss the target (exit 3); the flight still reaches the cut-off."""
    import subprocess
    import sys

    fmu_dir = built_fmus["Vehicle"].parent
    proc = subprocess.run([sys.executable, "-X", "importtime", "-m", "orchestrator", "run",
                           str(ROOT / "ssp" / "closed_loop.ssd"), "--fmu-dir", str(fmu_dir), "--steps-per-stage",
                           "20", "--no-plot", "--out", str(tmp_path / "out")], cwd=tmp_path, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode in (0, 3), proc.stdout + proc.stderr[-3000:]
    assert "engine cut-off" in proc.stdout, proc.stdout
    imported = {line.rsplit("|", 1)[-1].strip().split(".")[0] for line in proc.stderr.splitlines()
                if line.startswith("import time:")}
    assert "numpy" in imported  # the listing is there
    assert imported.isdisjoint(HEAVY_PACKAGES), sorted(imported & set(HEAVY_PACKAGES))
