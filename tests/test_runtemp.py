"""Temp folders of dead runs are swept (orchestrator/master/runtemp.py), those of live ones never."""
from __future__ import annotations

import json
import subprocess
import sys

from orchestrator.master import runtemp


def test_folder_of_a_dead_process_is_swept_live_and_foreign_ones_kept(tmp_path):
    mine = runtemp.make_temp_dir(root=tmp_path)
    assert runtemp.owner_alive(mine) is True
    code = ("import sys; from pathlib import Path; from orchestrator.master import runtemp; "
            "print(runtemp.make_temp_dir('campaign_run_', root=Path(sys.argv[1])))")
    dead = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True, text=True,
                          check=True).stdout.strip()
    foreign = tmp_path / "orchestrator_nofile"
    foreign.mkdir()
    other_prefix = tmp_path / "pytest_x"
    other_prefix.mkdir()
    assert runtemp.owner_alive(dead) is False
    assert runtemp.sweep_dead(tmp_path) == [tmp_path / dead.rpartition("/")[2]]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([mine.name, foreign.name, other_prefix.name])


def test_reused_pid_with_another_start_time_counts_as_dead(tmp_path):
    d = runtemp.make_temp_dir(root=tmp_path)
    owner = json.loads((d / runtemp.OWNER_FILE).read_text())
    owner["start"] = "1"  # this pid, but a process started at another time
    (d / runtemp.OWNER_FILE).write_text(json.dumps(owner))
    assert runtemp.owner_alive(d) is False
