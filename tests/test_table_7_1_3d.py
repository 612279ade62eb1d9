"""Table 7.1 through the 3-D code path: the report's case is the exact special case of the 3-D plant.

The closed loop of ssp/closed_loop.ssd run by the CLI with the Vehicle's ``model_3d = true``
(equator, heading 90 deg, no Earth rate: the 3-D defaults) against the same run on the 2-D path,
and against the digits README.md's Table 7.1 prints (the published reference of this project).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest_master import REPO

#: README.md's Table 7.1 as printed: (t_f s, weight lb, gamma err deg, h err ft) and their formats.
PRINTED = {
    "zeroth": (("371.54", "322,720", "-0.2218", "36.93"), (".2f", ",.0f", ".4f", ".2f")),
    "first_pulse": (("369.60", "330,552", "0.00012", "-0.010"), (".2f", ",.0f", ".5f", ".3f")),
}


def _run(tmp_path: Path, fmu_dir: Path, order: str, three_d: bool) -> dict:
    out = tmp_path / f"{order}_{'3d' if three_d else '2d'}"
    args = ["run", REPO / "ssp" / "closed_loop.ssd", "--fmu-dir", fmu_dir, "--out", out, "--no-plot",
            "--set", f"guidance.order={order}"]
    if three_d:
        args += ["--set", "vehicle.model_3d=true"]
    p = subprocess.run([sys.executable, "-m", "orchestrator", *map(str, args)], cwd=tmp_path,
                       env=dict(os.environ, PYTHONDONTWRITEBYTECODE="1"), capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, p.stdout + p.stderr
    return json.loads((out / "summary.json").read_text())


@pytest.mark.parametrize("order", sorted(PRINTED))
def test_table_7_1_rows_through_the_3d_code_path(tmp_path, built_fmus, order):
    fmu_dir = Path(built_fmus["Vehicle"]).parent
    s2 = _run(tmp_path, fmu_dir, order, False)
    s3 = _run(tmp_path, fmu_dir, order, True)
    assert s3["scenario"]["parameters_applied"]["vehicle"]["model_3d"] in (True, "true", 1)
    values = (s3["final_time_s"], s3["final_weight_lb"], s3["terminal_error"]["gamma_deg"],
              s3["terminal_error"]["h_ft"])
    printed, formats = PRINTED[order]
    assert tuple(format(v, f) for v, f in zip(values, formats)) == printed
    # and every stored digit equals the 2-D path's
    for key in ("final_time_s", "final_weight_lb", "terminal_error", "terminal_state", "steps"):
        assert s3[key] == s2[key], key
