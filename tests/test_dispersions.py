"""Dispersion files and draws (orchestrator/campaign/dispersions.py).

References: numpy's SeedSequence.spawn (the per-run stream), scipy.stats laws (the
distributions, by Kolmogorov-Smirnov and exact moments), VehicleData's field metadata
(units of the default file), numpy's deg2rad (unit conversion).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, HealthCheck, strategies as st
from scipy import stats

from fmus.vehicle.model import VehicleData
from orchestrator.campaign.dispersions import (DispersionError, dispersion_from_dict, dispersion_set_from_dict,
                                      load_dispersions, run_generator)

REPO = Path(__file__).resolve().parent.parent
DEFAULT = REPO / "ssp" / "dispersions" / "default.json"

#: Initial-state parameter units (ssp/initial_state.ssv).
INITIAL_STATE_UNITS = {"h0_ft": "ft", "V0_ft_s": "ft/s", "gamma0_deg": "deg", "weight0_lb": "lb"}


def _set(**params):
    return dispersion_set_from_dict({"parameters": params})


def test_run_stream_is_seedsequence_spawn_child_independent_of_run_count():
    """Run i's stream equals SeedSequence(S).spawn(n)[i] for any n > i (numpy's definition)."""
    for n in (8, 50):
        children = np.random.SeedSequence(12345).spawn(n)
        for i in (0, 3, 7):
            ref = np.random.Generator(np.random.PCG64(children[i])).random(5)
            np.testing.assert_array_equal(run_generator(12345, i).random(5), ref)


def test_draw_depends_only_on_seed_and_run_id():
    d = load_dispersions(DEFAULT)
    a = [d.draw(7, i) for i in range(10)]
    b = [d.draw(7, i) for i in reversed(range(10))][::-1]  # other order, other "worker"
    assert a == b
    assert d.draw(7, 3) != d.draw(7, 4)
    assert d.draw(7, 3) != d.draw(8, 3)


def test_normal_draws_follow_scipy_norm_ks():
    d = _set(x={"distribution": "normal", "mean": 10.0, "sigma": 2.0, "unit": "ft"})
    xs = np.array([d.draw(1, i)["x"] for i in range(2000)])
    assert stats.kstest(xs, stats.norm(10.0, 2.0).cdf).pvalue > 1e-3
    assert stats.kstest(xs, stats.norm(10.5, 2.0).cdf).pvalue < 1e-3  # the test can fail


def test_truncnormal_draws_follow_scipy_truncnorm_moments_and_bounds():
    mean, sigma, low, high = 1.0, 0.5, 0.4, 2.5
    d = _set(x={"distribution": "truncnormal", "mean": mean, "sigma": sigma, "low": low, "high": high,
                "unit": "s"})
    xs = np.array([d.draw(2, i)["x"] for i in range(3000)])
    ref = stats.truncnorm((low - mean) / sigma, (high - mean) / sigma, loc=mean, scale=sigma)
    assert xs.min() >= low and xs.max() <= high
    assert stats.kstest(xs, ref.cdf).pvalue > 1e-3
    assert abs(xs.mean() - ref.mean()) < 4 * ref.std() / math.sqrt(xs.size)


def test_uniform_draws_follow_scipy_uniform_ks():
    d = _set(x={"distribution": "uniform", "low": -3.0, "high": 5.0, "unit": "ft2"})
    xs = np.array([d.draw(3, i)["x"] for i in range(2000)])
    assert stats.kstest(xs, stats.uniform(-3.0, 8.0).cdf).pvalue > 1e-3


def test_relative_dispersion_scales_nominal():
    d = _set(isp_s={"distribution": "uniform", "low": -0.01, "high": 0.01, "unit": "1", "relative": True})
    v = d.draw(0, 0, nominal={"isp_s": 430.0})["isp_s"]
    assert 430.0 * 0.99 <= v <= 430.0 * 1.01
    with pytest.raises(DispersionError, match="nominal"):
        d.draw(0, 0)


def test_default_file_names_and_units_match_vehicle_data_and_initial_state():
    """Every dispersed name is a real FMU parameter in its declared unit (VehicleData metadata)."""
    d = load_dispersions(DEFAULT)
    units = {name: unit for name, _, unit, _ in VehicleData.field_specs()} | INITIAL_STATE_UNITS
    want = {"h0_ft", "V0_ft_s", "gamma0_deg", "weight0_lb", "thrust_vac_per_engine_lbf", "isp_s",
            "rho_s_slug_ft3", "s_ref_ft2"}
    assert set(d.names()) == want
    for disp in d.dispersions:
        assert disp.unit == units[disp.name], disp.name
        assert disp.description
    # The means are the report's nominal values (VehicleData defaults, ERRATA 1).
    nominal = VehicleData()
    means = {x.name: x.mean if x.distribution != "uniform" else 0.5 * (x.low + x.high) for x in d.dispersions}
    for name in ("thrust_vac_per_engine_lbf", "isp_s", "rho_s_slug_ft3", "s_ref_ft2"):
        assert means[name] == pytest.approx(getattr(nominal, name), rel=1e-3), name
    assert means["h0_ft"] == 9406.0 and means["V0_ft_s"] == 660.0  # ERRATA 1 (swapped in the text)


def test_toml_and_json_files_agree(tmp_path):
    (tmp_path / "d.toml").write_text(
        'description = "t"\n[parameters.isp_s]\ndistribution = "normal"\nmean = 430.0\nsigma = 1.0\n'
        'unit = "s"\napply_to = ["vehicle"]\n')
    (tmp_path / "d.json").write_text(json.dumps({"description": "t", "parameters": {"isp_s": {
        "distribution": "normal", "mean": 430.0, "sigma": 1.0, "unit": "s", "apply_to": ["vehicle"]}}}))
    a, b = load_dispersions(tmp_path / "d.toml"), load_dispersions(tmp_path / "d.json")
    assert a.digest == b.digest
    assert a.draw(5, 9) == b.draw(5, 9)


@pytest.mark.parametrize("spec, match", [
    ({"distribution": "gauss", "mean": 1, "sigma": 1, "unit": "ft"}, "distribution"),
    ({"distribution": "normal", "mean": 1, "sigma": -1, "unit": "ft"}, "sigma"),
    ({"distribution": "normal", "mean": 1, "unit": "ft"}, "sigma"),
    ({"distribution": "normal", "mean": 1, "sigma": 1}, "unit"),
    ({"distribution": "normal", "mean": 1, "sigma": 1, "unit": "furlong"}, "unit"),
    ({"distribution": "normal", "mean": "1", "sigma": 1, "unit": "ft"}, "not a number"),
    ({"distribution": "normal", "mean": True, "sigma": 1, "unit": "ft"}, "not a number"),
    ({"distribution": "normal", "mean": math.inf, "sigma": 1, "unit": "ft"}, "finite"),
    ({"distribution": "normal", "mean": 1, "sigma": 1, "low": 0, "unit": "ft"}, "truncnormal"),
    ({"distribution": "truncnormal", "mean": 1, "sigma": 1, "unit": "ft"}, "low and/or high"),
    ({"distribution": "truncnormal", "mean": 1, "sigma": 1, "low": 2, "high": 1, "unit": "ft"}, "low"),
    ({"distribution": "truncnormal", "mean": 0, "sigma": 1, "low": 20, "unit": "ft"}, "8 sigma"),
    ({"distribution": "uniform", "low": 1, "high": 1, "unit": "ft"}, "low < high"),
    ({"distribution": "uniform", "mean": 1, "sigma": 1, "unit": "ft"}, "low/high"),
    ({"distribution": "uniform", "low": 0, "high": 1, "unit": "ft", "colour": "red"}, "unknown keys"),
    ({"distribution": "uniform", "low": 0, "high": 1, "unit": "ft", "relative": True}, "relative"),
    ({"distribution": "uniform", "low": 0, "high": 1, "unit": "ft", "apply_to": [3]}, "apply_to"),
])
def test_invalid_entries_are_refused_naming_the_entry(spec, match):
    with pytest.raises(DispersionError, match=match) as info:
        dispersion_from_dict("isp_s", spec)
    assert "isp_s" in str(info.value)


@pytest.mark.parametrize("text, suffix", [
    ("{not json", ".json"), ('{"parameters": {}}', ".json"), ("[1, 2]", ".json"),
    ('{"parameters": {"x": {"distribution": "normal", "mean": NaN, "sigma": 1, "unit": "ft"}}}', ".json"),
    ("parameters = [", ".toml"), ("a: 1", ".yaml"), ("\xff\xfe", ".json"),
])
def test_malformed_files_raise_dispersion_error(tmp_path, text, suffix):
    p = tmp_path / ("d" + suffix)
    p.write_bytes(text.encode("latin-1"))
    with pytest.raises(DispersionError):
        load_dispersions(p)


def test_missing_and_oversized_files_raise_dispersion_error(tmp_path):
    with pytest.raises(DispersionError, match="No such file"):
        load_dispersions(tmp_path / "absent.json")
    big = tmp_path / "big.json"
    big.write_text(" " * 1_000_001 + "{}")
    with pytest.raises(DispersionError, match="exceeds"):
        load_dispersions(big)


_json_values = st.recursive(
    st.none() | st.booleans() | st.floats(allow_nan=True) | st.integers() | st.text(max_size=8),
    lambda children: st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=8), children, max_size=4),
    max_leaves=12)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(doc=st.dictionaries(st.sampled_from(["description", "parameters", "extra"]),
                           st.dictionaries(st.sampled_from(["isp_s", "h0_ft", "1bad"]),
                                           st.dictionaries(st.sampled_from(
                                               ["distribution", "mean", "sigma", "low", "high", "unit",
                                                "relative", "apply_to"]),
                                               st.sampled_from(["normal", "uniform", "truncnormal", "ft", "s"])
                                               | _json_values, max_size=8) | _json_values, max_size=3)
                           | _json_values, max_size=3))
def test_property_arbitrary_documents_give_a_set_or_a_dispersion_error(doc):
    """Any parsed document is either valid (and then draws finite values) or a DispersionError."""
    try:
        d = dispersion_set_from_dict(doc)
    except DispersionError as exc:
        assert str(exc)
        return
    for v in d.draw(0, 0, nominal={n: 1.0 for n in d.names()}).values():
        assert math.isfinite(v)


def test_dispersed_values_take_the_ssp_unit_path_of_the_fmu(built_fmus):
    """Issue 10: a dispersed value is converted like an SSV value (ssp.resolve.convert_parameter, the FMU's units).

    Independent reference: the conversion factors written by hand (1 rad = 180/pi deg, 1 m = 1/0.3048 ft).
    """
    from fmpy import read_model_description

    from orchestrator.campaign.runners import _to_variable_unit

    md = read_model_description(str(built_fmus["Vehicle"]))
    assert _to_variable_unit(0.5, "rad", "deg", "gamma0_deg", "vehicle", md) == pytest.approx(0.5 * 180.0 / np.pi,
                                                                                               rel=1e-15)
    assert _to_variable_unit(2.0, "deg", "deg", "gamma0_deg", "vehicle", md) == 2.0
    assert _to_variable_unit(100.0, "ft", "ft", "h0_ft", "vehicle", md) == 100.0
    with pytest.raises(ValueError, match="h0_ft"):
        _to_variable_unit(1.0, "s", "ft", "h0_ft", "vehicle", md)
    with pytest.raises(ValueError, match="h0_ft"):
        _to_variable_unit(1.0, "furlong", "ft", "h0_ft", "vehicle", md)
