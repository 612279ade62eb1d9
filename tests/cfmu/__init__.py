"""Small C FMUs for the test suite: FMUs that pythonfmu did not make (FMI 2.0 and 3.0 co-simulation).

:func:`build_c_fmu` compiles a model file (``N_REALS``, ``START``, ``model_init``,
``model_outputs``, ``model_step``: see ``fmi2_skeleton.c``) with the FMI 2.0 or 3.0 skeleton
of this folder and fmpy's FMI headers (``fmpy/c-code``) into ``binaries/linux64/<id>.so`` (FMI 3.0: ``x86_64-linux``),
writes the ``modelDescription.xml`` from a list of :class:`Var`, and zips the FMU. Every FMI
function the skeleton does not implement is a generated stub returning an error, so that
fmpy (which binds every function at load) can load it. Builds are cached by a hash of the
inputs. Models here: :data:`OSCILLATOR` (``oscillator.c``) and :data:`GAIN` (``gain.c``);
a test may bring its own model file (e.g. a fault-injection FMU).

Requires gcc; :func:`have_compiler` says whether it is there (tests skip otherwise).
"""
from __future__ import annotations

import hashlib
import inspect
import os
import platform
import shutil
import subprocess
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence
from xml.sax.saxutils import quoteattr

HERE = Path(__file__).resolve().parent


@dataclass(frozen=True)
class Var:
    """A Real (FMI 3.0: Float64) scalar variable of a C test FMU; its value reference is its index.

    ``unit`` goes on the variable; ``declared_type`` names a TypeDefinition of :data:`TYPES` instead.
    """

    name: str
    causality: str
    start: Optional[float] = None
    unit: Optional[str] = None
    declared_type: Optional[str] = None
    variability: Optional[str] = None
    description: str = ""


#: UnitDefinitions every C test FMU declares (name -> (base-unit exponents, factor)).
UNITS = {"rad": ({"rad": 1}, 1.0), "deg": ({"rad": 1}, 0.017453292519943295), "rad/s": ({"rad": 1, "s": -1}, 1.0),
         "rad/s2": ({"rad": 1, "s": -2}, 1.0), "1": ({}, 1.0)}
#: TypeDefinitions every C test FMU declares (name -> unit).
TYPES = {"Angle": "deg"}

OSCILLATOR = ("oscillator.c", (
    Var("theta", "output", unit="rad", description="angle"),
    Var("theta_dot", "output", unit="rad/s", description="angular rate"),
    Var("w", "parameter", 2.0, unit="rad/s", variability="fixed", description="natural frequency"),
    Var("theta0", "parameter", 0.5, unit="rad", variability="fixed", description="initial angle"),
    Var("torque", "input", 0.0, unit="rad/s2", description="angular acceleration input, held over a step"),
))
GAIN = ("gain.c", (
    Var("u", "input", 0.0, declared_type="Angle", description="input (unit from its declaredType)"),
    Var("y", "output", unit="deg", description="k u + bias"),
    Var("k", "parameter", 1.0, unit="1", variability="tunable", description="gain"),
    Var("bias", "parameter", 0.0, unit="deg", variability="tunable", description="bias"),
))


def have_compiler() -> bool:
    """True if gcc is on the PATH (and the platform is linux64, the binaries folder written)."""
    return shutil.which("gcc") is not None and platform.system() == "Linux" and platform.machine() in (
        "x86_64", "AMD64")


def fmi_headers() -> Path:
    """fmpy's FMI 2.0 / 3.0 C headers."""
    import fmpy

    return Path(fmpy.__file__).resolve().parent / "c-code"


def _stub_names(fmi_version: str, implemented: str) -> list[str]:
    """FMI functions fmpy binds at load that the skeleton does not define."""
    if fmi_version == "3.0":
        from fmpy.fmi3 import FMU3Slave as cls
        prefix = "fmi3"
    else:
        from fmpy.fmi2 import FMU2Slave as cls
        prefix = "fmi2"
    names = [n for n, _ in inspect.getmembers(cls) if n.startswith(prefix)]
    return [n for n in names if f" {n}(" not in implemented]


def _model_description(identifier: str, variables: Sequence[Var], fmi_version: str, guid: str,
                       description: str, default_step_s: Optional[float]) -> str:
    units = "\n".join(
        f'    <Unit name="{n}"><BaseUnit' + "".join(f' {k}="{v}"' for k, v in exps.items())
        + (f' factor="{f!r}"' if f != 1.0 else "") + "/></Unit>" for n, (exps, f) in UNITS.items())
    three = fmi_version == "3.0"
    real = "Float64" if three else "Real"
    types = "\n".join(f'    <{"Float64Type" if three else "SimpleType"} name="{n}"'
                      + (f' unit="{u}"/>' if three else f'><Real unit="{u}"/></SimpleType>')
                      for n, u in TYPES.items())
    rows, outputs = [], []
    if three:  # FMI 3.0 requires the independent variable
        rows.append('    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>')
    for i, v in enumerate(variables):
        attrs = f'name="{v.name}" valueReference="{i + 1 if three else i}" causality="{v.causality}"'
        if v.variability:
            attrs += f' variability="{v.variability}"'
        if v.description:
            attrs += f" description={quoteattr(v.description)}"
        if v.causality == "output":
            outputs.append(i + 1)
        typed = ""
        if v.unit:
            typed += f' unit="{v.unit}"'
        if v.declared_type:
            typed += f' declaredType="{v.declared_type}"'
        if v.start is not None:
            typed += f' start="{v.start!r}"'
        if three:
            rows.append(f"    <Float64 {attrs}{typed}/>")
        else:
            rows.append(f"    <ScalarVariable {attrs}><Real{typed}/></ScalarVariable>")
    de = f'  <DefaultExperiment stepSize="{default_step_s!r}"/>\n' if default_step_s else ""
    if three:
        structure = "\n".join(f'    <Output valueReference="{k}"/>' for k in outputs)
        return (f'<?xml version="1.0" encoding="UTF-8"?>\n<fmiModelDescription fmiVersion="3.0" '
                f'modelName="{identifier}" instantiationToken="{guid}" description={quoteattr(description)}>\n'
                f'  <CoSimulation modelIdentifier="{identifier}" canHandleVariableCommunicationStepSize="true"/>\n'
                f"  <UnitDefinitions>\n{units}\n  </UnitDefinitions>\n  <TypeDefinitions>\n{types}\n"
                f"  </TypeDefinitions>\n{de}  <ModelVariables>\n" + "\n".join(rows)
                + f"\n  </ModelVariables>\n  <ModelStructure>\n{structure}\n  </ModelStructure>\n"
                  "</fmiModelDescription>\n")
    structure = "\n".join(f'      <Unknown index="{k}"/>' for k in outputs)
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n<fmiModelDescription fmiVersion="2.0" modelName="{identifier}" '
            f'guid="{guid}" description={quoteattr(description)} variableNamingConvention="flat">\n'
            f'  <CoSimulation modelIdentifier="{identifier}" canHandleVariableCommunicationStepSize="true"/>\n'
            f"  <UnitDefinitions>\n{units}\n  </UnitDefinitions>\n  <TypeDefinitions>\n{types}\n"
            f"  </TypeDefinitions>\n{de}  <ModelVariables>\n" + "\n".join(rows)
            + f"\n  </ModelVariables>\n  <ModelStructure>\n    <Outputs>\n{structure}\n    </Outputs>\n"
              "  </ModelStructure>\n</fmiModelDescription>\n")


def build_c_fmu(model: tuple[str, Sequence[Var]], identifier: str, out_dir: Path, *, fmi_version: str = "2.0",
                description: str = "", default_step_s: Optional[float] = None,
                model_dir: Path = HERE) -> Path:
    """Compile ``model`` (file name in ``model_dir``, variables) into ``out_dir/<identifier>.fmu``.

    Returns
    -------
    Path
        The FMU (reused when a build of the same inputs is there).

    Raises
    ------
    RuntimeError
        If gcc fails (its output in the message).
    """
    source, variables = model
    if fmi_version not in ("2.0", "3.0"):
        raise ValueError(f"fmi_version {fmi_version!r}: expected 2.0 or 3.0")
    skeleton = HERE / ("fmi3_skeleton.c" if fmi_version == "3.0" else "fmi2_skeleton.c")
    model_text = (Path(model_dir) / source).read_text()
    md_template = _model_description(identifier, variables, fmi_version, "GUID", description or f"test FMU {source}",
                                     default_step_s)
    key = hashlib.sha256("\0".join([model_text, skeleton.read_text(), md_template, Path(__file__).read_text()]
                                    ).encode()).hexdigest()[:16]
    out_dir = Path(out_dir)
    fmu = out_dir / f"{identifier}.fmu"
    stamp = out_dir / f"{identifier}.fmu.key"
    if fmu.is_file() and stamp.is_file() and stamp.read_text() == key:
        return fmu
    work = out_dir / f"{identifier}_build"
    shutil.rmtree(work, ignore_errors=True)
    platform_dir = "x86_64-linux" if fmi_version == "3.0" else "linux64"  # FMI 3.0 / 2.0 platform tuples
    (work / "binaries" / platform_dir).mkdir(parents=True)
    unit = work / "unit.c"
    unit.write_text(f'#include "{(Path(model_dir) / source).resolve()}"\n#include "{skeleton}"\n')
    stubs = work / "stubs.c"
    implemented = skeleton.read_text()
    stubs.write_text("/* generated: FMI functions the skeleton does not implement (error status) */\n"
                     + "".join(f"int {n}(void) {{ return 3; }}\n" for n in _stub_names(fmi_version, implemented)))
    so = work / "binaries" / platform_dir / f"{identifier}.so"
    cmd = ["gcc", "-shared", "-fPIC", "-O2", "-Wall", "-I", str(fmi_headers()), str(unit), str(stubs),
           "-o", str(so), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    if proc.returncode != 0:
        raise RuntimeError(f"gcc failed for {identifier} ({source}, FMI {fmi_version}):\n{proc.stderr}")
    guid = "{" + key + "}"
    md = md_template.replace('"GUID"', f'"{guid}"')
    part = fmu.with_name(fmu.name + ".part")
    with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", md)
        z.write(so, f"binaries/{platform_dir}/{identifier}.so")
    os.replace(part, fmu)
    stamp.write_text(key)
    shutil.rmtree(work, ignore_errors=True)
    return fmu
