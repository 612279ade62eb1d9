"""Hardening against bad input and faults (issue #7).

Each protection has a test that fails without it (how it fails is said in the test's
docstring: found by disabling the protection, or by reasoning where disabling it would
do harm, e.g. write outside the temporary folder):

* SSP archives (orchestrator.ssp.safe_extract): ``..``, absolute paths, backslashes,
  drive letters, links, too many entries, an unpacked size over the limit;
* XML (orchestrator.ssp.parse_xml and the FMU model descriptions): DOCTYPE/entities
  refused, so an XML bomb ("billion laughs") and external entities (local file, network)
  are refused, fast;
* property-based: malformed SSD/SSV files and dispersion documents give a clear error
  (SSPError / DispersionError), never another exception or a hang.

FMU faults mid-run, guidance failures and bad parameter values run the master on real
FMUs and are in the second half of the file.
"""
from __future__ import annotations

import stat
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from orchestrator import ssp
from orchestrator.ssp import SSPError, parse_xml, read_ssd, read_ssv, safe_extract

REPO = Path(__file__).resolve().parent.parent
SSP_DIR = REPO / "ssp"


# ----------------------------------------------------------------------
# Archives

def _zip(path: Path, entries: list[tuple[zipfile.ZipInfo | str, bytes]]) -> Path:
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        for info, data in entries:
            z.writestr(info, data)
    return path


def _symlink_info(name: str) -> zipfile.ZipInfo:
    info = zipfile.ZipInfo(name)
    info.create_system = 3  # unix
    info.external_attr = (stat.S_IFLNK | 0o777) << 16
    return info


def test_archive_with_parent_traversal_is_refused_and_writes_nothing_outside(tmp_path):
    """Without the '..' check the entry would be written to tmp_path/evil.txt (zip slip)."""
    arc = _zip(tmp_path / "a.ssp", [("resources/../../evil.txt", b"x")])
    with pytest.raises(SSPError, match=r"'\.\.'"):
        safe_extract(arc, tmp_path / "out")
    assert not (tmp_path / "evil.txt").exists()


@pytest.mark.parametrize("name", ["/tmp/abs_evil.txt", "C:/evil.txt", "resources\\..\\evil.txt"])
def test_archive_with_absolute_drive_or_backslash_path_is_refused(tmp_path, name):
    """Without the check an absolute entry names a file outside the extraction folder."""
    arc = _zip(tmp_path / "a.ssp", [(name, b"x")])
    with pytest.raises(SSPError, match="absolute path or backslash"):
        safe_extract(arc, tmp_path / "out")


def test_archive_with_symlink_entry_is_refused(tmp_path):
    """A link entry (S_IFLNK) would let a later entry write through it; refused as a link."""
    arc = _zip(tmp_path / "a.ssp", [(_symlink_info("resources/link"), b"/etc")])
    with pytest.raises(SSPError, match="links"):
        safe_extract(arc, tmp_path / "out")
    assert not (tmp_path / "out" / "resources" / "link").exists()


def test_archive_over_size_limit_is_refused_fast(tmp_path):
    """A zip bomb: 64 MiB of zeros in ~64 kB; refused by the size limit before unpacking."""
    arc = _zip(tmp_path / "bomb.ssp", [("resources/zeros.bin", bytes(64 << 20))])
    assert arc.stat().st_size < 1 << 20
    t0 = time.perf_counter()
    with pytest.raises(SSPError, match="exceeds the limit"):
        safe_extract(arc, tmp_path / "out", max_bytes=8 << 20)
    assert time.perf_counter() - t0 < 2.0
    assert not (tmp_path / "out" / "resources" / "zeros.bin").exists()


def test_archive_with_too_many_entries_is_refused(tmp_path):
    arc = _zip(tmp_path / "many.ssp", [(f"f{i}.txt", b"") for i in range(50)])
    with pytest.raises(SSPError, match="more than the limit"):
        safe_extract(arc, tmp_path / "out", max_entries=20)


def _reg(name: str) -> zipfile.ZipInfo:
    info = zipfile.ZipInfo(name)
    info.create_system = 3
    info.external_attr = (stat.S_IFREG | 0o644) << 16
    return info


@pytest.mark.filterwarnings("ignore:Duplicate name")
@pytest.mark.parametrize("names", [["."], ["a", "a/b"], ["a/b", "a"], ["SystemStructure.ssd", "SystemStructure.ssd"]])
def test_archive_with_clashing_or_duplicate_entries_is_an_ssp_error(tmp_path, names):
    """Found by the property test below: these raised IsADirectoryError/FileExistsError
    (an unclear crash), and a duplicate name silently replaced the first entry."""
    arc = _zip(tmp_path / "c.ssp", [(_reg(n), b"d") for n in names])
    with pytest.raises(SSPError):
        safe_extract(arc, tmp_path / "out")


def test_archive_with_corrupt_entry_data_is_an_ssp_error(tmp_path):
    """A flipped byte in the compressed data: zipfile's CRC/zlib error becomes an SSPError."""
    arc = _zip(tmp_path / "crc.ssp", [(_reg("resources/a.txt"), b"hello world " * 100)])
    data = bytearray(arc.read_bytes())
    start = 30 + len("resources/a.txt")  # local header + name: the compressed data follows
    data[start + 5] ^= 0xFF
    arc.write_bytes(bytes(data))
    with pytest.raises(SSPError, match="corrupt|not a valid zip"):
        safe_extract(arc, tmp_path / "out")


def test_archive_not_a_zip_is_a_clear_error(tmp_path):
    p = tmp_path / "x.ssp"
    p.write_bytes(b"PK\x03\x04 this is not a zip")
    with pytest.raises(SSPError, match="not a valid zip"):
        safe_extract(p, tmp_path / "out")


def test_good_archive_unpacks(tmp_path):
    """The protections do not refuse a normal archive (so the refusals above are specific)."""
    arc = _zip(tmp_path / "ok.ssp", [("SystemStructure.ssd", b"<x/>"), ("resources/a/b.txt", b"hello")])
    out = safe_extract(arc, tmp_path / "out")
    assert (out / "resources" / "a" / "b.txt").read_bytes() == b"hello"


# ----------------------------------------------------------------------
# XML

def _billion_laughs(root: str = "ssd:SystemStructureDescription", levels: int = 10) -> bytes:
    ents = '<!ENTITY lol0 "lollollollollollollollollollol">\n' + "".join(
        f'<!ENTITY lol{i} "' + f"&lol{i - 1};" * 10 + '">\n' for i in range(1, levels))
    return (f'<?xml version="1.0"?>\n<!DOCTYPE {root.split(":")[-1]} [\n{ents}]>\n'
            f'<{root} xmlns:ssd="{ssp.NS["ssd"]}" version="1.0" name="&lol{levels - 1};">'
            f'<ssd:System name="s"/></{root}>').encode()


def test_xml_bomb_ssd_is_refused_fast(tmp_path):
    """Billion laughs (10^10 'lol's): refused, in well under a second, memory untouched.

    Fully expanded it is 30 GB. Our protection (no DOCTYPE at all) must be what refuses
    it: the message says so. Without it, the secure parser's resolve_entities=False, and
    under that libxml2's own amplification limit (2.14: "Maximum entity amplification
    factor exceeded", also with huge_tree) are the remaining guards.
    """
    p = tmp_path / "bomb.ssd"
    p.write_bytes(_billion_laughs())
    t0 = time.perf_counter()
    with pytest.raises(SSPError, match="DOCTYPE"):
        read_ssd(p)
    assert time.perf_counter() - t0 < 1.0


def test_xml_bomb_ssv_is_refused_fast(tmp_path):
    p = tmp_path / "bomb.ssv"
    p.write_bytes(_billion_laughs("ssv:ParameterSet").replace(ssp.NS["ssd"].encode(), ssp.NS["ssv"].encode()))
    t0 = time.perf_counter()
    with pytest.raises(SSPError, match="DOCTYPE"):
        read_ssv(p)
    assert time.perf_counter() - t0 < 1.0


def test_external_entity_local_file_is_not_read(tmp_path):
    """XXE: the secret must appear neither in the parsed document nor in the error."""
    secret = tmp_path / "secret.txt"
    secret.write_text("TOP-SECRET-4568")
    p = tmp_path / "xxe.ssd"
    p.write_text(f'<?xml version="1.0"?>\n<!DOCTYPE x [<!ENTITY s SYSTEM "{secret.as_uri()}">]>\n'
                 f'<ssd:SystemStructureDescription xmlns:ssd="{ssp.NS["ssd"]}" version="1.0" name="&s;">'
                 '<ssd:System name="s"/></ssd:SystemStructureDescription>')
    with pytest.raises(SSPError, match="DOCTYPE") as info:
        read_ssd(p)
    assert "TOP-SECRET" not in str(info.value)
    # Second layer: the secure parser itself does not load the external entity.
    from lxml import etree
    try:
        root = etree_fromstring(p.read_bytes(), ssp.secure_parser())
    except etree.XMLSyntaxError as exc:
        assert "external entity" in str(exc)
    else:
        assert "TOP-SECRET" not in (root.get("name") or "")


def _bomb_model_description() -> bytes:
    ents = '<!ENTITY a0 "lollollollollollollollollollol">' + "".join(
        f'<!ENTITY a{i} "' + f"&a{i - 1};" * 10 + '">' for i in range(1, 10))
    return (f'<?xml version="1.0"?><!DOCTYPE fmiModelDescription [{ents}]>'
            '<fmiModelDescription fmiVersion="2.0" modelName="&a9;" guid="{0}">'
            '<CoSimulation modelIdentifier="m"/><ModelVariables/><ModelStructure/></fmiModelDescription>').encode()


@pytest.mark.skipif(not (SSP_DIR / "closed_loop.ssd").is_file(), reason="ssp/closed_loop.ssd not present")
def test_fmu_with_xml_bomb_model_description_is_refused_before_fmpy_parses_it(tmp_path):
    """fmpy reads modelDescription.xml with lxml's default parser (entities expanded):
    our pre-check refuses the DOCTYPE first (the message says so). Without it the refusal
    would depend on libxml2's amplification limit (absent before libxml2 2.11)."""
    for f in list(SSP_DIR.glob("*.ssv")) + [SSP_DIR / "closed_loop.ssd"]:
        (tmp_path / f.name).write_bytes(f.read_bytes())
    (tmp_path / "resources").mkdir()
    for name in ("Vehicle.fmu", "Guidance.fmu"):
        _zip(tmp_path / "resources" / name, [(_reg("modelDescription.xml"), _bomb_model_description())])
    t0 = time.perf_counter()
    with pytest.raises(SSPError, match="DOCTYPE") as info:
        ssp.read_scenario(tmp_path / "closed_loop.ssd", tmp_path / "work", fmu_dirs=[])
    assert "modelDescription.xml" in str(info.value)
    assert time.perf_counter() - t0 < 2.0


def test_utf16_encoded_doctype_is_refused_too(tmp_path):
    """The pre-parse check also sees a DOCTYPE in a UTF-16 document (which lxml decodes)."""
    p = tmp_path / "u16.ssd"
    p.write_bytes(_billion_laughs().decode().replace('version="1.0"?>', 'version="1.0" encoding="UTF-16"?>', 1)
                  .encode("utf-16"))
    with pytest.raises(SSPError, match="DOCTYPE"):
        read_ssd(p)


def test_external_dtd_over_network_is_not_fetched(tmp_path):
    """A DOCTYPE naming a remote DTD: refused without any network access (fast, offline)."""
    p = tmp_path / "net.ssd"
    p.write_text('<?xml version="1.0"?>\n<!DOCTYPE x SYSTEM "http://198.51.100.1/evil.dtd">\n'
                 f'<ssd:SystemStructureDescription xmlns:ssd="{ssp.NS["ssd"]}" version="1.0" name="n">'
                 '<ssd:System name="s"/></ssd:SystemStructureDescription>')
    t0 = time.perf_counter()
    with pytest.raises(SSPError, match="DOCTYPE|DTD"):
        read_ssd(p)
    assert time.perf_counter() - t0 < 1.0  # a network fetch of a TEST-NET address would hang


def test_secure_parser_settings():
    """The parser itself has entity resolution, DTD loading and network access off."""
    parser = ssp.secure_parser()
    doc = etree_fromstring(b'<!DOCTYPE a [<!ENTITY e "expanded">]><a>&e;</a>', parser)
    assert "expanded" not in (doc.text or "")


def etree_fromstring(data: bytes, parser):
    from lxml import etree
    return etree.fromstring(data, parser)


# ----------------------------------------------------------------------
# Property-based: malformed SSD / SSV files

_VALID_SSD = (SSP_DIR / "closed_loop.ssd").read_bytes() if (SSP_DIR / "closed_loop.ssd").is_file() else b""
_VALID_SSV = (SSP_DIR / "targets.ssv").read_bytes() if (SSP_DIR / "targets.ssv").is_file() else b""


def _mutate(data: bytes, edits) -> bytes:
    b = bytearray(data)
    for kind, pos, payload in edits:
        if not b:
            break
        i = pos % len(b)
        if kind == "delete":
            del b[i:i + 1 + len(payload)]
        elif kind == "insert":
            b[i:i] = payload
        else:
            b[i:i + len(payload)] = payload
    return bytes(b)


_edits = st.lists(st.tuples(st.sampled_from(["delete", "insert", "replace"]), st.integers(0, 1 << 20),
                            st.sampled_from([b"<", b">", b'"', b"/", b"&", b"&lol;", b"NaN", b"-1e999",
                                             b"..", b"\x00", b"\xff", b"ssd:", b"name", b"=", b" "])
                            | st.binary(max_size=6)), min_size=1, max_size=4)


@pytest.mark.skipif(not _VALID_SSD, reason="ssp/closed_loop.ssd not present")
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])
@given(edits=_edits)
def test_property_mutated_ssd_gives_ssp_error_or_a_structure(tmp_path, edits):
    """A byte-mutated SSD either still reads or raises SSPError: no other exception, fast."""
    d = tmp_path / "case"
    d.mkdir(exist_ok=True)
    for f in SSP_DIR.glob("*.ssv"):
        (d / f.name).write_bytes(f.read_bytes())
    p = d / "closed_loop.ssd"
    p.write_bytes(_mutate(_VALID_SSD, edits))
    t0 = time.perf_counter()
    try:
        s = read_ssd(p)
    except SSPError as exc:
        assert str(exc).startswith(str(p)) and "\n" not in str(exc)
    else:
        assert s.components
    assert time.perf_counter() - t0 < 5.0


@pytest.mark.skipif(not _VALID_SSV, reason="ssp/targets.ssv not present")
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])
@given(edits=_edits)
def test_property_mutated_ssv_gives_ssp_error_or_values(tmp_path, edits):
    p = tmp_path / "targets.ssv"
    p.write_bytes(_mutate(_VALID_SSV, edits))
    try:
        values, _ = read_ssv(p)
    except SSPError as exc:
        assert str(exc).startswith(str(p))
    else:
        assert all(v.name for v in values)


@pytest.mark.filterwarnings("ignore:Duplicate name")
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])
@given(entries=st.lists(st.tuples(st.text(alphabet=st.sampled_from(list("ab./\\:")) , min_size=1, max_size=12),
                                  st.binary(max_size=64)), min_size=1, max_size=5))
def test_property_random_archives_unpack_inside_or_raise_ssp_error(tmp_path, entries):
    """Any archive: every file written lies inside the destination, or SSPError."""
    case = Path(tempfile.mkdtemp(dir=tmp_path))
    arc = case / "r.ssp"
    try:
        with zipfile.ZipFile(arc, "w") as z:
            for name, data in entries:
                info = zipfile.ZipInfo(name)
                info.create_system = 3
                info.external_attr = (stat.S_IFREG | 0o644) << 16
                z.writestr(info, data)
    except (ValueError, OSError):
        return
    before = {p for p in tmp_path.rglob("*")}
    try:
        out = safe_extract(arc, case / "out")
    except SSPError:
        pass
    else:
        assert out == case / "out"
    for p in tmp_path.rglob("*"):
        if p not in before:
            assert case in p.parents or p == case, p


# ----------------------------------------------------------------------
# FMU faults mid-run: the master stops cleanly, keeps the rows, writes a failed summary,
# and the CLI exits non-zero. Test-only controller: tests/fmus/command_fmu.py.

from tests.conftest_master import command_ssd, make_scenario, test_fmus  # noqa: E402,F401

import json  # noqa: E402
import math  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402


def _cli_run(ssd: Path, out: Path, *extra: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "orchestrator", "run", str(ssd), "--out", str(out),
                           "--no-plot", *extra], capture_output=True, text=True, timeout=timeout, cwd=REPO)


def _csv_rows(path: Path) -> int:
    lines = [ln for ln in path.read_text().splitlines() if ln and not ln.startswith("#")]
    return len(lines) - 1  # minus the header


@pytest.mark.parametrize("mode, kind_words", [
    ("discard", ("injected failure", "discard")),
    ("exception", ("injected exception",)),
    ("nan", ("nan",)),
])
def test_controller_fault_mid_run_cli_exits_nonzero_keeps_rows_and_failed_summary(
        built_fmus, test_fmus, tmp_path, mode, kind_words):  # noqa: F811
    """Fault at the 7th doStep: 7 communication points (t0 + 6 steps) stay in the CSV.

    Without the protection the CLI would crash with a traceback (exception/fatal), or
    fly on with alpha = NaN (the vehicle would discard one step later, blaming itself).
    """
    fmus = {"Vehicle": built_fmus["Vehicle"], "Command": test_fmus["Command"]}
    ssd = make_scenario(tmp_path / "case", fmus, command_ssd(
        command_params={"fail_at_step": 7, "fail_mode": mode, "alpha_command_deg": 1.0},
        master_attrs='stepsStage1="20" stepsStage2="20"'))
    out = tmp_path / "out"
    proc = _cli_run(ssd, out)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed"
    assert summary["failure"]["component"] == "command"
    text = (summary["message"] + " " + json.dumps(summary["failure"])).lower()
    assert all(w.lower() in text for w in kind_words), text
    assert _csv_rows(out / "trajectory.csv") == 7


def test_plant_refusing_a_step_stops_the_run_with_the_plants_reason(built_fmus, test_fmus, tmp_path):  # noqa: F811
    """An impossible command (alpha = 500 deg) makes the vehicle discard: failed, named, exit 1."""
    fmus = {"Vehicle": built_fmus["Vehicle"], "Command": test_fmus["Command"]}
    ssd = make_scenario(tmp_path / "case", fmus, command_ssd(
        command_params={"alpha_command_deg": 500.0}, master_attrs='stepsStage1="10" stepsStage2="10"'))
    proc = _cli_run(ssd, tmp_path / "out")
    assert proc.returncode == 1
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["status"] == "failed" and summary["failure"]["component"] == "vehicle"
    assert "alpha_deg" in summary["message"] and "500" in summary["message"]
    assert _csv_rows(tmp_path / "out" / "trajectory.csv") == 1  # only t0


# ----------------------------------------------------------------------
# Property-based: bad parameter values give a clear failed summary, never a crash or hang

_BAD_FLOATS = st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -0.0, -1.0, 1e-300, 1e300, -1e300, 5e-324])
_VEHICLE_PARAMS = ["h0_ft", "V0_ft_s", "gamma0_deg", "weight0_lb", "isp_s", "thrust_vac_per_engine_lbf",
                   "rho_s_slug_ft3", "s_ref_ft2", "t_stage_s", "cutoff_velocity_ft_s", "g_s_ft_s2", "h_s_ft",
                   "isp_scale"]


@pytest.fixture(scope="module")
def command_scenario(built_fmus, test_fmus, tmp_path_factory):  # noqa: F811
    from orchestrator import ssp as ssp_mod

    fmus = {"Vehicle": built_fmus["Vehicle"], "Command": test_fmus["Command"]}
    folder = tmp_path_factory.mktemp("bad_params")
    ssd = make_scenario(folder / "case", fmus, command_ssd(
        master_attrs='stepsStage1="5" stepsStage2="5" maxExtraSteps="5"'))
    return ssp_mod.read_scenario(ssd, folder / "work")


@pytest.mark.filterwarnings("ignore:Generating overly large repr")
@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])
@given(values=st.dictionaries(st.sampled_from(_VEHICLE_PARAMS), _BAD_FLOATS | st.floats(-1e6, 1e7),
                              min_size=1, max_size=3))
def test_property_bad_vehicle_parameters_fail_cleanly_naming_the_parameter(command_scenario, tmp_path, values):
    """Any values: the master returns (no exception), within seconds; ok, or failed with a reason.

    A failure at initialization says so and what was expected (it names the parameter,
    or for a denormal g_s_ft_s2 the derived quantity, m0_slug = inf, that it broke).
    """
    from orchestrator import master

    structure, mds = command_scenario
    t0 = time.perf_counter()
    result = master.run_gauss_seidel(structure, mds, Path(tempfile.mkdtemp(dir=tmp_path)),
                                     overrides={"vehicle": values}, plot=False)
    assert time.perf_counter() - t0 < 30.0
    assert result.status in ("ok", "missed_target", "failed")
    if result.status == "failed":
        assert result.message and result.failure is not None
        if result.failure.get("kind") == "initialization":
            assert "initialization failed" in result.message and "expected" in result.message, result.message
    else:
        assert math.isfinite(result.final_time_s) and math.isfinite(result.final_weight_lb)


_GUIDANCE_PARAMS = {"h_f_ft": _BAD_FLOATS | st.floats(-1e6, 1e7), "V_f_ft_s": _BAD_FLOATS | st.floats(-1e5, 1e5),
                    "gamma_f_deg": _BAD_FLOATS | st.floats(-720, 720),
                    "freeze_time_to_go_s": _BAD_FLOATS | st.floats(-10, 1e4),
                    "order": st.sampled_from(["", "zeroth", "second", "FIRST", "first_pulse\x00", "z" * 300]),
                    "isp_s": _BAD_FLOATS, "isp_scale": _BAD_FLOATS | st.floats(-1.0, 3.0)}


@pytest.fixture(scope="module")
def closed_loop_scenario(built_fmus, tmp_path_factory):
    from orchestrator import ssp as ssp_mod

    fmus = {"Vehicle": built_fmus["Vehicle"], "Guidance": built_fmus["Guidance"]}
    folder = tmp_path_factory.mktemp("bad_guidance")
    text = (SSP_DIR / "closed_loop.ssd").read_text()
    text = text.replace('stepsStage1="400" stepsStage2="400"', 'stepsStage1="4" stepsStage2="4"')
    ssd = make_scenario(folder / "case", fmus, text, name="closed_loop.ssd")
    return ssp_mod.read_scenario(ssd, folder / "work")


@pytest.mark.filterwarnings("ignore:Generating overly large repr")
@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])
@given(values=st.fixed_dictionaries({}, optional=_GUIDANCE_PARAMS).filter(bool))
def test_property_bad_guidance_parameters_fail_cleanly(closed_loop_scenario, tmp_path, values):
    """Bad targets, orders or vehicle data for the guidance: a failed run with a reason, or a
    run that ends (ok) -- never an exception out of the master, never NaN alpha recorded."""
    from orchestrator import master
    from orchestrator.master import recorder

    structure, mds = closed_loop_scenario
    out = Path(tempfile.mkdtemp(dir=tmp_path))
    t0 = time.perf_counter()
    result = master.run_gauss_seidel(structure, mds, out, overrides={"guidance": values}, plot=False)
    assert time.perf_counter() - t0 < 60.0
    assert result.status in ("ok", "missed_target", "failed")
    if result.status == "failed":
        assert result.message and result.failure is not None
    header, data = recorder.read_csv(out / "trajectory.csv")
    col = next(i for i, h in enumerate(header) if h.startswith("guidance.alpha_deg "))
    assert np.all(np.isfinite(data[:, col]))
