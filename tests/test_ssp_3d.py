"""ssp/closed_loop_3d.ssd: components, connections, the 3-D guidance parameters and the master's 3-D roles."""
from pathlib import Path

from orchestrator import master, ssp

REPO = Path(__file__).resolve().parents[1]


def test_closed_loop_3d_ssd_connections_and_3d_roles():
    s = ssp.read_ssd(REPO / "ssp" / "closed_loop_3d.ssd")
    conns = {(c.start_element, c.start_connector, c.end_element, c.end_connector) for c in s.connections}
    for v in ("h_ft", "V_ft_s", "gamma_deg", "weight_lb", "latitude_deg", "longitude_deg", "heading_deg"):
        assert ("vehicle", v, "guidance", v) in conns
    assert {("guidance", v, "vehicle", v) for v in ("alpha_deg", "bank_deg")} <= conns
    ms = master.parse_settings(s)
    assert ms.plant == "vehicle" and ms.controller == "guidance"
    assert dict(ms.targets)["inclination_deg"] == "inclination_f_deg"  # the guidance's plane target
    cut = dict(ms.cutoff_state_outputs)  # terminal V, gamma: the inertial values at the cut-off
    assert cut["V_ft_s"] == "V_inertial_at_cutoff_ft_s" and cut["gamma_deg"] == "gamma_inertial_at_cutoff_deg"
    assert cut["inclination_deg"] == "inclination_at_cutoff_deg"
    g = {p.name: p.value for p in s.component("guidance").parameters}
    assert g["model_3d"] is True and g["order"] == "zeroth"
