"""orchestrator.build: every FMU present builds, validates with fmpy, declares units and descriptions."""
from __future__ import annotations

import argparse
import os
import re
import time
import zipfile
from pathlib import Path
from xml.etree import ElementTree

import pytest

from orchestrator import build


def test_every_present_fmu_script_builds(built_fmus):
    assert not built_fmus.errors, "\n".join(f"{s}: {e}" for s, e in built_fmus.errors.items())
    assert len(built_fmus) == len(build.present_scripts())
    assert "Vehicle" in built_fmus


def test_fmpy_validate_finds_no_problems(built_fmus):
    from fmpy.validation import validate_fmu

    for name, fmu in built_fmus.items():
        assert validate_fmu(str(fmu)) == [], name


def test_every_variable_has_description_and_every_real_a_declared_unit(built_fmus):
    for name, fmu in built_fmus.items():
        with zipfile.ZipFile(fmu) as z:
            root = ElementTree.fromstring(z.read("modelDescription.xml"))
        declared = {u.get("name") for u in root.iter("Unit")}
        for sv in root.iter("ScalarVariable"):
            assert sv.get("description"), f"{name}: {sv.get('name')} has no description"
            real = sv.find("Real")
            if real is not None:
                assert real.get("unit") in declared, f"{name}: {sv.get('name')} unit {real.get('unit')!r}"


def test_vehicle_outputs_declare_no_direct_feedthrough(built_fmus):
    with zipfile.ZipFile(built_fmus["Vehicle"]) as z:
        root = ElementTree.fromstring(z.read("modelDescription.xml"))
    unknowns = root.findall("ModelStructure/Outputs/Unknown")
    outputs = [sv for sv in root.iter("ScalarVariable") if sv.get("causality") == "output"]
    assert len(unknowns) == len(outputs) == 20 + 12  # 2-D outputs + the 3-D option's (fmus/vehicle/fmu3d.py)
    assert all(u.get("dependencies") == "" for u in unknowns)


def test_fmu_ships_the_fmus_package_renamed_by_its_code_tag_without_pycache(built_fmus):
    for name, fmu in built_fmus.items():
        with zipfile.ZipFile(fmu) as z:
            names = z.namelist()
            module = z.read("resources/slavemodule.txt").decode()
            tag = module.rsplit("_", 1)[1]
            sources = {n: z.read(n).decode() for n in names if n.endswith(".py")}
        assert len(tag) == build.TAG_DIGITS and int(tag, 16) >= 0, module
        assert f"resources/{module}.py" in names, name
        assert f"resources/fmus_{tag}/vehicle/model.py" in names, name
        assert f"resources/fmus_{tag}/common/fmi.py" in names, name
        assert f"resources/pythonfmu_{tag}/fmi2slave.py" in names, name
        # Nothing of the host's names is left: no resources/fmus, no import of fmus or pythonfmu.
        assert not [n for n in names if n.startswith(("resources/fmus/", "resources/pythonfmu/"))], name
        for n, text in sources.items():
            assert not re.search(r"^\s*(from|import)\s+(fmus|pythonfmu)\b(?!_)", text, re.MULTILINE), n
        assert not [n for n in names if "__pycache__" in n or n.endswith(".pyc")], name


def test_fmus_built_from_different_code_get_different_tags(built_fmus):
    modules = {name: build.fmu_code_module(fmu) for name, fmu in built_fmus.items()}
    tags = [m.rsplit("_", 1)[1] for m in modules.values()]
    assert len(set(tags)) == len(tags), modules  # each script is part of what is hashed


def test_code_tag_depends_on_names_and_contents():
    base = [("resources/a.py", b"x = 1\n"), ("resources/b.py", b"")]
    assert build.code_tag(base) == build.code_tag(list(reversed(base)))
    assert build.code_tag(base) != build.code_tag([("resources/a.py", b"x = 2\n"), ("resources/b.py", b"")])
    assert build.code_tag(base) != build.code_tag([("resources/c.py", b"x = 1\n"), ("resources/b.py", b"")])


def test_import_rewriting_renames_from_imports_and_refuses_plain_imports():
    renames = {"fmus": "fmus_0123456789ab", "pythonfmu": "pythonfmu_0123456789ab"}
    src = ("from fmus.vehicle import model\nfrom pythonfmu import Fmi2Slave\n"
           "def f():\n    from fmus.guidance.law import (\n        GuidanceLaw)\n"
           "from fmus_other import x\nimport numpy\n")
    out = build._rewrite_imports(src, renames, "t.py")
    assert "from fmus_0123456789ab.vehicle import model" in out
    assert "from pythonfmu_0123456789ab import Fmi2Slave" in out
    assert "    from fmus_0123456789ab.guidance.law import (" in out
    assert "from fmus_other import x" in out and "import numpy" in out
    with pytest.raises(build.BuildError, match=r"t.py, line 2: import of 'fmus.vehicle.model'"):
        build._rewrite_imports("x = 1\nimport fmus.vehicle.model\n", renames, "t.py")


def test_rebuild_only_when_a_source_is_newer(tmp_path):
    script = build.REPO_ROOT / "fmus/vehicle/vehicle_fmu.py"
    first = build.build_fmu_result(script, tmp_path)
    assert first.rebuilt and first.fmu == tmp_path / "Vehicle.fmu"
    again = build.build_fmu_result(script, tmp_path)
    assert not again.rebuilt and again.fmu == first.fmu
    # An FMU older than its sources is rebuilt (age the FMU instead of touching the sources).
    old = time.time() - 10 * 365 * 86400
    os.utime(first.fmu, (old, old))
    assert build.build_fmu_result(script, tmp_path).rebuilt
    assert build.build_fmu_result(script, tmp_path, force=True).rebuilt


def test_build_all_and_cli_main(tmp_path, capsys):
    paths = build.build_all(tmp_path)
    assert [p.name for p in paths][0] == "Vehicle.fmu" and all(p.is_file() for p in paths)
    parser = argparse.ArgumentParser()
    build.add_arguments(parser)
    assert build.main(parser.parse_args(["-o", str(tmp_path)])) == 0
    out = capsys.readouterr().out
    assert "up to date" in out and "Vehicle.fmu" in out


def test_build_error_is_reported(tmp_path):
    with pytest.raises(build.BuildError, match="does not exist"):
        build.build_fmu(Path("fmus/nothing/nothing_fmu.py"), tmp_path)
    bad = tmp_path / "fmus"
    (bad / "x").mkdir(parents=True)
    (bad / "__init__.py").write_text("")
    (bad / "x" / "__init__.py").write_text("")
    (bad / "x" / "x_fmu.py").write_text("raise RuntimeError('broken script')\n")
    with pytest.raises(build.BuildError, match="broken script"):
        build.build_fmu(bad / "x" / "x_fmu.py", tmp_path / "out")


TINY = '''
from fmus.common.fmi import UnitSlave


class Tiny(UnitSlave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.x_ft = 1.0
        self.add_real("x_ft", "output", "ft", "x, grows by the step")

    def do_step(self, current_time, step_size):
        self.x_ft += step_size
        return True
'''


def test_unitslave_subclass_outside_the_package_builds_and_runs(tmp_path, fmu_instance):
    # pythonfmu 0.7.0 finds the slave class by inheritance (not by searching the text for
    # "class X(Fmi2Slave)"); a script outside fmus/ ships this repository's fmus package.
    script = tmp_path / "tiny_fmu.py"
    script.write_text(TINY)
    fmu = build.build_fmu(script, tmp_path / "out")
    assert fmu.name == "Tiny.fmu"
    tag = build.fmu_code_module(fmu).rsplit("_", 1)[1]
    with zipfile.ZipFile(fmu) as z:
        assert f"resources/fmus_{tag}/common/fmi.py" in z.namelist()
        assert f"resources/tiny_fmu_{tag}.py" in z.namelist()
    inst = fmu_instance(fmu, "tiny")
    inst.initialize(0.0)
    inst.do_step(0.0, 0.25)
    assert inst.get("x_ft") == 1.25
