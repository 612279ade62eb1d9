"""ssp/closed_loop_3d.ssd and the master settings' name:name pair lists (targets, cutoffStateOutputs)."""
from pathlib import Path

import pytest

from orchestrator import master, ssp
from tests.conftest_master import command_ssd

REPO = Path(__file__).resolve().parents[1]


def test_closed_loop_3d_ssd_connections_and_targets():
    s = ssp.read_ssd(REPO / "ssp" / "closed_loop_3d.ssd")
    conns = {(c.start_element, c.start_connector, c.end_element, c.end_connector) for c in s.connections}
    for v in ("h_ft", "V_ft_s", "gamma_deg", "weight_lb", "latitude_deg", "longitude_deg", "heading_deg"):
        assert ("vehicle", v, "guidance", v) in conns
    assert {("guidance", v, "vehicle", v) for v in ("alpha_deg", "bank_deg")} <= conns
    ms = master.parse_settings(s)
    assert dict(ms.targets) == {"h_ft": "h_f_ft", "V_inertial_ft_s": "V_f_ft_s",
                                "gamma_inertial_deg": "gamma_f_deg", "inclination_deg": "inclination_f_deg"}
    assert dict(ms.cutoff_state_outputs)["inclination_deg"] == "inclination_at_cutoff_deg"
    g = {p.name: p.value for p in s.component("guidance").parameters}
    assert g["model_3d"] is True and g["order"] == "zeroth"


def test_malformed_pair_list_is_refused_naming_the_attribute(tmp_path):
    for f in (REPO / "ssp").glob("*.ssv"):
        (tmp_path / f.name).write_text(f.read_text())
    p = tmp_path / "x.ssd"
    p.write_text(command_ssd(master_attrs='targets="h_ft h_f_ft"'))
    with pytest.raises(ssp.SSPError, match="targets must be comma-separated name:name pairs"):
        master.parse_settings(ssp.read_ssd(p))
