"""``python -m orchestrator {build,run,jacobi,compare,campaign}``: the command line.

``build``
    Build the FMUs into ``build/`` (orchestrator/build.py) and pack the
    scenarios ``ssp/*.ssd`` into ``build/<name>.ssp`` with them.
``run FILE``
    Run one scenario (``.ssp`` archive or ``.ssd`` file) with the Gauss-Seidel
    master (orchestrator/master/run.py). For an ``.ssd``, each component's FMU is
    looked for at its ``source`` relative to the SSD (the archive layout
    ``resources/X.fmu``), then as ``X.fmu`` in each ``--fmu-dir`` (default:
    ``./build``, then ``<repository>/build``). Writes ``trajectory.csv``,
    ``summary.json`` and ``trajectories.png`` into ``--out`` (default
    ``results/<scenario name>``).
``jacobi FILE``
    The same scenario under a plain fixed-step Jacobi master
    (orchestrator/master/run.py), for checking the FMUs under another master.
``compare``, ``campaign``
    Registered when their packages (orchestrator/comparison,
    orchestrator/campaign) are present.

Exit codes: 0 success; 1 the run failed (the summary says why); 2 a broken or
unsupported scenario or a usage error. Errors are printed as one line on
stderr, without a traceback.
"""
from __future__ import annotations

import argparse
import importlib
import sys
import tempfile
from dataclasses import replace
from pathlib import Path
from typing import Any, Optional, Sequence

#: Optional subcommands: name -> (module, help). A module provides add_arguments(parser) and main(args) -> int.
OPTIONAL_COMMANDS = {
    "compare": ("orchestrator.comparison", "the report's comparison (Tables 7.1, 7.2, 8.1, 8.2)"),
    "campaign": ("orchestrator.campaign", "dispersion campaigns"),
}


def parse_set(items: Sequence[str]) -> dict[str, dict[str, str]]:
    """``["guidance.order=first", ...]`` -> ``{"guidance": {"order": "first"}}`` (values as text).

    Raises
    ------
    ValueError
        For an item that is not ``component.variable=value``.
    """
    out: dict[str, dict[str, str]] = {}
    for item in items:
        key, eq, value = item.partition("=")
        comp, dot, var = key.strip().partition(".")
        if not eq or not dot or not comp or not var:
            raise ValueError(f"--set {item!r}: expected component.variable=value")
        out.setdefault(comp, {})[var] = value.strip()
    return out


def add_run_arguments(parser: argparse.ArgumentParser, jacobi: bool = False) -> None:
    """Options of ``run`` (and ``jacobi``)."""
    parser.add_argument("scenario", type=Path, help="scenario: .ssp archive or .ssd file")
    parser.add_argument("--out", type=Path, default=None,
                        help="output folder (default: results/<scenario name>%s)" % ("-jacobi" if jacobi else ""))
    parser.add_argument("--fmu-dir", type=Path, action="append", default=None,
                        help="where the FMUs of an .ssd are (repeatable; default ./build, then <repo>/build)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="COMP.VAR=VALUE",
                        help="override a parameter after the scenario's bindings (repeatable)")
    parser.add_argument("--no-plot", action="store_true", help="do not write the PNG plot")
    if not jacobi:
        parser.add_argument("--branch-at", type=float, default=None, metavar="T",
                            help="fly to T s once, save every FMU's state, then fly each --branch from there "
                                 "(out/prefix, out/branch_<i>; orchestrator/master/branch.py)")
        parser.add_argument("--branch", dest="branches", action="append", default=[],
                            metavar="COMP.VAR=VALUE[,COMP.VAR=VALUE]",
                            help="one branch: inputs or tunable parameters set at the branch time (repeatable)")
    if jacobi:
        parser.add_argument("--step-size", type=float, default=0.5, help="constant step, s (default 0.5)")
        parser.add_argument("--stop-time", type=float, default=None,
                            help="give up at this time, s (default: the scenario's stopTime, else 600)")
    else:
        parser.add_argument("--steps-per-stage", type=int, default=None,
                            help="communication steps in each stage (default: the scenario's, 400)")
        parser.add_argument("--steps-stage1", type=int, default=None, help="steps in stage 1")
        parser.add_argument("--steps-stage2", type=int, default=None, help="steps in stage 2")
        parser.add_argument("--max-extra-steps", type=int, default=None,
                            help="steps allowed after the planned ones while the engine burns (default 50)")


def _print_result(result: Any, out: Path) -> None:
    s = result
    print(f"{s.status}: {s.message}")
    if s.status == "ok":
        te = s.terminal_error
        fmt = lambda v, f: "n/a" if v is None else format(v, f)  # noqa: E731
        print(f"  final time {s.final_time_s:.3f} s, final weight {s.final_weight_lb:.1f} lb; terminal error "
              f"h {fmt(te.get('h_ft'), '.3f')} ft, V {fmt(te.get('V_ft_s'), '.4f')} ft/s, "
              f"gamma {fmt(te.get('gamma_deg'), '.5f')} deg")
    steps = s.steps
    print(f"  steps: stage 1 {steps['stage1']}, stage 2 {steps['stage2']}, extra {steps['extra']}; "
          f"{s.rows} rows; wall {s.wall_time_s:.2f} s (controller {s.guidance_time_s:.2f} s, "
          f"plant {s.plant_time_s:.2f} s)")
    print(f"  results in {out}")


def run_main(args: argparse.Namespace, jacobi: bool = False) -> int:
    """``run``/``jacobi``: read, check, run; return the exit code."""
    from orchestrator import master, ssp

    try:
        overrides = parse_set(args.overrides)
        with tempfile.TemporaryDirectory(prefix="orchestrator_run_") as work:
            sc = master.load_scenario(args.scenario, Path(work), args.fmu_dir)
            structure, mds = sc.structure, sc.model_descriptions
            typed = ssp.check_overrides(structure, mds, overrides)
            out = args.out or Path("results") / (structure.name + ("-jacobi" if jacobi else ""))
            if jacobi:
                result = master.run_jacobi(structure, mds, out, step_size_s=args.step_size,
                                           stop_time_s=args.stop_time, settings=sc.settings, overrides=typed,
                                           plot=not args.no_plot)
            else:
                settings = sc.settings
                n1 = args.steps_stage1 or args.steps_per_stage
                n2 = args.steps_stage2 or args.steps_per_stage
                for flag, v in (("steps per stage", n1), ("steps per stage", n2),
                                ("--max-extra-steps", args.max_extra_steps)):
                    if v is not None and v < (0 if flag == "--max-extra-steps" else 1):
                        raise ValueError(f"{flag} = {v}: out of range")
                settings = replace(settings, steps_stage1=n1 or settings.steps_stage1,
                                   steps_stage2=n2 or settings.steps_stage2,
                                   max_extra_steps=settings.max_extra_steps if args.max_extra_steps is None
                                   else args.max_extra_steps)
                if getattr(args, "branches", None) or getattr(args, "branch_at", None) is not None:
                    return _run_branches(args, structure, mds, out, settings, typed)
                result = master.run_gauss_seidel(structure, mds, out, settings=settings, overrides=typed,
                                                 plot=not args.no_plot)
    except ssp.SSPError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except (master.MasterError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    _print_result(result, out)
    if result.status != "ok":
        print(f"error: run failed: {result.message}", file=sys.stderr)
        return 1
    return 0


def _run_branches(args: argparse.Namespace, structure, mds, out: Path, settings, typed) -> int:
    """``run --branch-at T --branch ...``: one flight to T, then every branch from the saved FMU states."""
    from orchestrator import ssp
    from orchestrator.master.branch import run_branches

    if args.branch_at is None or not args.branches:
        raise ValueError("--branch-at T and at least one --branch are needed together")
    branches = [ssp.check_overrides(structure, mds, parse_set([i for i in spec.split(",") if i.strip()]))
                for spec in args.branches]
    results = run_branches(structure, mds, out, branch_at_s=args.branch_at, branches=branches,
                           settings=settings, overrides=typed)
    status = 0
    for i, r in enumerate(results):
        print(f"branch {i} ({args.branches[i]}): {r.status}: t_f = {r.final_time_s:.4f} s, "
              f"weight = {r.final_weight_lb:,.1f} lb, errors {r.terminal_error}  -> {out / f'branch_{i}'}")
        if r.status != "ok":
            status = 1
    return status


def _unavailable(name: str, exc: Exception) -> int:
    print(f"error: the {name} command is unavailable: {exc}", file=sys.stderr)
    return 2


def build_parser(argv: Optional[Sequence[str]] = None) -> argparse.ArgumentParser:
    """The argument parser with every available subcommand.

    The optional commands' modules (heavy imports) are loaded only when
    ``argv`` selects them or asks for help (``argv`` None: load all).
    """
    first = next((a for a in argv if not a.startswith("-")), None) if argv is not None else None
    load_all = argv is None or first is None
    from orchestrator import build

    parser = argparse.ArgumentParser(prog="python -m orchestrator",
                                     description="FMI co-simulation of the ALS launch guidance (NASA CR-4568)")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("build", help="build the FMUs and pack the .ssp scenarios into build/")
    build.add_arguments(p)
    p.set_defaults(func=build.main)
    p = sub.add_parser("run", help="run a scenario (.ssp or .ssd) with the Gauss-Seidel master")
    add_run_arguments(p)
    p.set_defaults(func=run_main)
    p = sub.add_parser("jacobi", help="run a scenario with a plain fixed-step Jacobi master")
    add_run_arguments(p, jacobi=True)
    p.set_defaults(func=lambda a: run_main(a, jacobi=True))
    for name, (module, help_) in OPTIONAL_COMMANDS.items():
        if not (load_all or first == name):
            sub.add_parser(name, help=help_)
            continue
        try:
            mod = importlib.import_module(module)
        except ModuleNotFoundError as exc:
            if exc.name == module:
                continue
            p = sub.add_parser(name, help=f"{help_} (unavailable: {exc})")
            p.set_defaults(func=lambda a, e=exc, n=name: _unavailable(n, e))
            continue
        if not (hasattr(mod, "add_arguments") and hasattr(mod, "main")):
            continue
        p = sub.add_parser(name, help=help_)
        mod.add_arguments(p)
        p.set_defaults(func=mod.main)
    return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point; returns the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    raise SystemExit(main())
