"""A campaign worker's loaded scenarios and FMU instances, reused from run to run.

Loading a scenario (reading and unpacking the archive, the model descriptions) and
instantiating its FMUs (unpacking each FMU, loading its binary, importing its Python
code) costs a fixed amount per run that a dispersion campaign need not pay again: a
worker keeps, per scenario, the loaded scenario and one instance per component, and
hands the instances to the next run after ``fmi2Reset``/``fmi3Reset`` (the instance as
just instantiated, with its start values; the run then sets its parameters and
initializes as on fresh instances). tests/test_campaign_reuse.py checks that a reset
instance flies bit-identical to a fresh one, for every FMU in FMI 2.0 and 3.0.

An entry is keyed by the scenario's resolved path and the SHA-256 of its content and
the FMU folders; it is checked on every use against the size and modification time of
each FMU file it loaded (an ``.ssd``'s FMUs live beside it), and reloaded when anything
changed. The runner drops an entry after any run that did not finish (failed, timeout):
its instances are freed, except after an ``fmi2Fatal`` or an abandoned doStep, when no
FMI function may be called on them any more (they are left allocated, as a
:class:`~orchestrator.master.session.Session` leaves them).

This is orchestrator-side state of one worker process (one pool per process, held by
:mod:`orchestrator.campaign.runners`); the FMUs' own code keeps no module-level state.
"""
from __future__ import annotations

import shutil
from collections import OrderedDict
from pathlib import Path
from typing import Any, Optional, Sequence

from orchestrator.master.recorder import sha256_file

#: Scenarios kept per worker (least recently used dropped first): the campaign's controllers
#: use one scenario each at most (the closed loop, the open loop, LABEL=SCENARIO ones).
MAX_ENTRIES = 4


def _stat_sig(path: Path) -> tuple:
    st = Path(path).stat()
    return (st.st_size, st.st_mtime_ns)


class PoolEntry:
    """One loaded scenario and its instances (made on first use, reset on every later one).

    Attributes
    ----------
    key : tuple
        (resolved scenario path, content SHA-256, FMU folders).
    scenario : orchestrator.master.Scenario
        structure, model descriptions, settings.
    uses : int
        Runs that got these instances (1: fresh, more: reset).
    """

    def __init__(self, key: tuple, scenario_path: Path, fmu_dirs: Optional[Sequence[Path]]) -> None:
        from orchestrator import master
        from orchestrator.master import runtemp

        self.key = key
        self.workdir = Path(runtemp.make_temp_dir("campaign_run_"))  # swept by a later start if killed
        try:
            self.scenario = master.load_scenario(Path(scenario_path), self.workdir / "scenario",
                                                 list(fmu_dirs) if fmu_dirs else None)
            self._fmu_sigs = {c.name: _stat_sig(c.fmu) for c in self.scenario.structure.components}
        except BaseException:
            shutil.rmtree(self.workdir, ignore_errors=True)
            raise
        self.components: Optional[dict[str, Any]] = None
        self.log_sink: dict[str, list] = {}
        self.uses = 0

    def unchanged(self) -> bool:
        """True if every FMU file is as it was when loaded."""
        try:
            return all(_stat_sig(c.fmu) == self._fmu_sigs[c.name] for c in self.scenario.structure.components)
        except OSError:
            return False

    def instances(self) -> dict[str, Any]:
        """The instances for the next run: new ones on first use, else every one reset.

        Raises
        ------
        Exception
            An instantiation or a reset that fails (the caller drops the entry).
        """
        from orchestrator.master.instance import FmuComponent

        if self.components is None:
            made: dict[str, Any] = {}
            try:
                for c in self.scenario.structure.components:
                    made[c.name] = FmuComponent(c.name, c.fmu, self.scenario.model_descriptions[c.name],
                                                self.workdir / "instances", self.log_sink)
            except BaseException:
                for comp in made.values():
                    comp.free()
                raise
            self.components = made
        else:
            for comp in self.components.values():
                comp.reset()
        self.uses += 1
        return self.components

    def free(self, call_fmi: bool = True) -> None:
        """Free the instances (unless ``call_fmi`` is False: after fmi2Fatal or an abandoned doStep)
        and remove the unpacked files."""
        if self.components is not None and call_fmi:
            for comp in self.components.values():
                comp.free()
        self.components = None
        shutil.rmtree(self.workdir, ignore_errors=True)


class WorkerPool:
    """The loaded scenarios of one worker process, most recently used last."""

    def __init__(self, max_entries: int = MAX_ENTRIES) -> None:
        self.max_entries = max_entries
        self.entries: "OrderedDict[tuple, PoolEntry]" = OrderedDict()
        self.loads = 0

    @staticmethod
    def key(scenario_path: Path, fmu_dirs: Optional[Sequence[Path]]) -> tuple:
        p = Path(scenario_path).resolve()
        return (str(p), sha256_file(p), tuple(str(Path(d).resolve()) for d in fmu_dirs or ()))

    def get(self, scenario_path: Path, fmu_dirs: Optional[Sequence[Path]] = None) -> PoolEntry:
        """The entry of this scenario (loaded now if new or changed)."""
        key = self.key(scenario_path, fmu_dirs)
        entry = self.entries.get(key)
        if entry is not None and not entry.unchanged():
            self.drop(entry)
            entry = None
        if entry is None:
            entry = PoolEntry(key, scenario_path, fmu_dirs)
            self.loads += 1
            self.entries[key] = entry
            while len(self.entries) > self.max_entries:
                _, old = self.entries.popitem(last=False)
                old.free()
        self.entries.move_to_end(key)
        return entry

    def drop(self, entry: PoolEntry, call_fmi: bool = True) -> None:
        """Forget ``entry`` (after a run that did not finish): its instances are never used again."""
        if self.entries.get(entry.key) is entry:
            del self.entries[entry.key]
        entry.free(call_fmi)

    def clear(self) -> None:
        """Free every entry."""
        while self.entries:
            _, entry = self.entries.popitem()
            entry.free()
