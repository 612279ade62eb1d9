"""``python -m orchestrator {build,run,jacobi,compare,campaign,compare3d}``: the command line.

``build``
    Build the FMUs into ``build/`` (orchestrator/build.py) and pack the
    scenarios ``ssp/*.ssd`` into ``build/<name>.ssp`` with them.
``run FILE``
    Run one scenario (``.ssp`` archive or ``.ssd`` file) on the schedule its
    master annotation selects (orchestrator/master/run.py): ``fixed`` (any
    system, startTime to stopTime, ``--step-size``, ``--algorithm``; the default
    without the annotation) or ``staged-ascent`` (``--steps-per-stage``). For an ``.ssd``, each component's FMU is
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

Exit codes (the same for ``run``, ``jacobi`` and, where they apply, the other commands):

===  =====================================================================
0    success: the run reached its cut-off within the scenario's tolerances
1    the run failed (an FMU refused or failed a step, a NaN, no cut-off...):
     ``summary.json`` says why (status ``failed``)
2    a broken or unsupported scenario, or a usage error (an unknown option,
     ``--set`` of an input, a limit on work exceeded, a damaged or busy
     campaign store)
3    missed target: the cut-off was reached but a terminal error lies outside
     the tolerances (status ``missed_target``, ``verdict`` in the summary)
4    timeout: ``--max-wall-time`` or ``--max-step-wall-time`` exceeded
     (status ``timeout``; the rows so far are kept)
5    a result file or folder could not be written (full disk, read-only,
     not a folder): the message names it
130  stopped by SIGINT (Ctrl-C), 143 by SIGTERM: status ``failed``, failure
     kind ``interrupted`` / ``terminated``, temp folders removed
===  =====================================================================

Errors are printed as one line on stderr, without a traceback. From its first
moment a run's ``summary.json`` says ``running`` (a previous summary is removed
first); it is replaced atomically at the end, so a summary that still says
``running`` belongs to a run that was killed. Temp folders of runs killed with
SIGKILL are swept at the next start.
"""
from __future__ import annotations

import argparse
import importlib
import math
import os
import shutil
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any, Optional, Sequence

#: Exit codes (module docstring).
EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_MISSED_TARGET, EXIT_TIMEOUT, EXIT_IO = 0, 1, 2, 3, 4, 5
EXIT_SIGINT, EXIT_SIGTERM = 130, 143


#: The exit codes as the command-line help shows them.
EXIT_CODES_HELP = """exit codes:
  0    the cut-off was reached within the scenario's tolerances (status ok)
  1    the run failed (an FMU refused or failed a step, a NaN, no cut-off): summary.json says why
  2    a broken or unsupported scenario, or a refused option (usage, --set of an input, a limit on
       work exceeded; campaign: a damaged store or a folder in use by another campaign)
  3    missed target: cut-off reached, a terminal error outside its tolerance (status missed_target)
  4    timeout: --max-wall-time or --max-step-wall-time exceeded (status timeout, rows kept)
  5    a result file or folder could not be written (full disk, read-only): the message names it
  130  SIGINT, 143 SIGTERM: status failed, kind interrupted / terminated, temp folders removed"""


def exit_code(status: str, failure_kind: Optional[str] = None) -> int:
    """The exit code of a run's status (and failure kind)."""
    if status == "ok":
        return EXIT_OK
    if status == "missed_target":
        return EXIT_MISSED_TARGET
    if status == "timeout":
        return EXIT_TIMEOUT
    return {"io": EXIT_IO, "interrupted": EXIT_SIGINT, "terminated": EXIT_SIGTERM}.get(failure_kind or "",
                                                                                     EXIT_FAILED)


def positive_seconds(text: str) -> float:
    """argparse type: a finite number of seconds > 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds") from None
    if not (math.isfinite(v) and v > 0.0):
        raise argparse.ArgumentTypeError(f"{text!r}: expected a number of seconds > 0")
    return v


#: Optional subcommands: name -> (module, help). A module provides add_arguments(parser) and main(args) -> int.
OPTIONAL_COMMANDS = {
    "compare": ("orchestrator.comparison", "the report's comparison (Tables 7.1, 7.2, 8.1, 8.2)"),
    "campaign": ("orchestrator.campaign", "dispersion campaigns"),
    "compare3d": ("orchestrator.comparison.compare_3d",
                  "the 3-D comparison over the rotating Earth (issue 14: zeroth, first, first_pulse, shooting)"),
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
    parser.add_argument("--max-wall-time", type=positive_seconds, default=None, metavar="S",
                        help="stop the run after S s of wall time (status timeout, exit 4; rows kept)")
    parser.add_argument("--max-step-wall-time", type=positive_seconds, default=None, metavar="S",
                        help="abandon a doStep that does not return within S s (a hung FMU: status timeout, "
                             "exit 4)")
    if jacobi:
        parser.add_argument("--step-size", type=float, default=0.5, help="constant step, s (default 0.5)")
        parser.add_argument("--stop-time", type=float, default=None,
                            help="give up at this time, s (default: the scenario's stopTime, else 600)")
    else:
        parser.add_argument("--step-size", type=float, default=None,
                            help="fixed schedule: communication step, s (default: the master annotation's "
                                 "stepSize, else the FMUs' smallest DefaultExperiment stepSize, else "
                                 "(stopTime - startTime) / 500)")
        parser.add_argument("--stop-time", type=float, default=None,
                            help="fixed schedule: stop time, s (default: the SSD's DefaultExperiment stopTime)")
        parser.add_argument("--algorithm", choices=("gauss-seidel", "jacobi"), default=None,
                            help="fixed schedule: stepping algorithm (default: the annotation's, gauss-seidel)")
        parser.add_argument("--steps-per-stage", type=int, default=None,
                            help="communication steps in each stage (default: the scenario's, 400)")
        parser.add_argument("--steps-stage1", type=int, default=None, help="steps in stage 1")
        parser.add_argument("--steps-stage2", type=int, default=None, help="steps in stage 2")
        parser.add_argument("--max-extra-steps", type=int, default=None,
                            help="steps allowed after the planned ones while the engine burns (default 50)")
        parser.add_argument("--tolerances", default=None, metavar="NAME=TOL[,NAME=TOL]",
                            help="staged-ascent schedule: the verdict's tolerances, e.g. 'h_ft=16 V_ft_s=0.1 "
                                 "gamma_deg=0.016' (replaces the master annotation's tolerances and the defaults "
                                 "of orchestrator/master/verdict.py; for a coarse --steps-per-stage)")


def _print_result(result: Any, out: Path) -> None:
    s = result
    print(f"{s.status}: {s.message}")
    if s.status in ("ok", "missed_target") and "fixed" not in s.steps:
        te = s.terminal_error
        fmt = lambda v, f: "n/a" if v is None else format(v, f)  # noqa: E731
        if set(te) <= {"h_ft", "V_ft_s", "gamma_deg"}:
            errors = (f"h {fmt(te.get('h_ft'), '.3f')} ft, V {fmt(te.get('V_ft_s'), '.4f')} ft/s, "
                      f"gamma {fmt(te.get('gamma_deg'), '.5f')} deg")
        else:  # a plant with other names: errors in the units of the controller's targets
            errors = ", ".join(f"{k} {fmt(v, '.6g')}" for k, v in te.items()) + " (in the targets' units)"
        print(f"  final time {s.final_time_s:.3f} s, final weight {s.final_weight_lb:.1f} lb; terminal error {errors}")
    steps = s.steps
    if "fixed" in steps:
        print(f"  steps: {steps['fixed']} ({s.master}); {s.rows} rows; wall {s.wall_time_s:.2f} s (doStep: "
              + ", ".join(f"{n} {t:.3f} s" for n, t in s.step_time_s.items()) + ")")
    else:
        print(f"  steps: stage 1 {steps['stage1']}, stage 2 {steps['stage2']}, extra {steps['extra']}; "
              f"{s.rows} rows; wall {s.wall_time_s:.2f} s (controller {s.guidance_time_s:.2f} s, "
              f"plant {s.plant_time_s:.2f} s)")
    print(f"  results in {out}")


def _check_steps(args: argparse.Namespace) -> None:
    """Refuse step counts outside the limits (one line naming the option)."""
    from orchestrator.master.settings import MAX_EXTRA_STEPS, MAX_STEPS_PER_STAGE

    for flag, v, lo, hi in (("--steps-per-stage", args.steps_per_stage, 1, MAX_STEPS_PER_STAGE),
                            ("--steps-stage1", args.steps_stage1, 1, MAX_STEPS_PER_STAGE),
                            ("--steps-stage2", args.steps_stage2, 1, MAX_STEPS_PER_STAGE),
                            ("--max-extra-steps", args.max_extra_steps, 0, MAX_EXTRA_STEPS)):
        if v is not None and not lo <= v <= hi:
            raise ValueError(f"{flag} = {v}: expected {lo} to {hi}")


def run_main(args: argparse.Namespace, jacobi: bool = False) -> int:
    """``run``/``jacobi``: read, check, run; return the exit code (module docstring)."""
    from orchestrator import master, ssp
    from orchestrator.master import recorder, runtemp
    from orchestrator.master.stopping import RunLimits, stop_on_signals

    work = None
    result = None
    try:
        with stop_on_signals() as stop:
            overrides = parse_set(args.overrides)
            if not jacobi:
                _check_steps(args)
            limits = RunLimits(args.max_wall_time, args.max_step_wall_time, stop)
            runtemp.sweep_dead()
            work = runtemp.make_temp_dir("orchestrator_run_")
            sc = master.load_scenario(args.scenario, work, args.fmu_dir)
            structure, mds = sc.structure, sc.model_descriptions
            typed = ssp.check_overrides(structure, mds, overrides)
            out = args.out or Path("results") / (structure.name + ("-jacobi" if jacobi else ""))
            if jacobi:
                result = master.run_jacobi(structure, mds, out, step_size_s=args.step_size,
                                           stop_time_s=args.stop_time, settings=sc.settings, overrides=typed,
                                           plot=not args.no_plot, limits=limits)
            elif sc.settings.schedule == "fixed":
                staged = [f for f, v in (("--steps-per-stage", args.steps_per_stage), ("--steps-stage1", args.steps_stage1),
                                         ("--steps-stage2", args.steps_stage2),
                                         ("--max-extra-steps", args.max_extra_steps),
                                         ("--tolerances", args.tolerances)) if v is not None]
                if staged:
                    raise ValueError(f"{staged[0]} applies to the staged-ascent schedule; this scenario runs on "
                                     "the fixed schedule (use --step-size)")
                result = master.run_fixed(structure, mds, out, settings=sc.settings, step_size_s=args.step_size,
                                          stop_time_s=args.stop_time, algorithm=args.algorithm, overrides=typed,
                                          plot=not args.no_plot, limits=limits)
            else:
                fixed_only = [f for f, v in (("--step-size", args.step_size), ("--stop-time", args.stop_time),
                                             ("--algorithm", args.algorithm)) if v is not None]
                if fixed_only:
                    raise ValueError(f"{fixed_only[0]} applies to the fixed schedule; this scenario runs on the "
                                     "staged-ascent schedule (its master annotation), whose steps are set by "
                                     "--steps-per-stage")
                settings = sc.settings
                n1 = args.steps_stage1 or args.steps_per_stage
                n2 = args.steps_stage2 or args.steps_per_stage
                settings = replace(settings, steps_stage1=n1 or settings.steps_stage1,
                                   steps_stage2=n2 or settings.steps_stage2,
                                   max_extra_steps=settings.max_extra_steps if args.max_extra_steps is None
                                   else args.max_extra_steps)
                if args.tolerances is not None:
                    from orchestrator.master.verdict import parse_tolerances

                    settings = replace(settings, tolerances=parse_tolerances(args.tolerances))
                if getattr(args, "branches", None) or getattr(args, "branch_at", None) is not None:
                    return _run_branches(args, structure, mds, out, settings, typed)
                result = master.run_gauss_seidel(structure, mds, out, settings=settings, overrides=typed,
                                                 plot=not args.no_plot, limits=limits)
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return EXIT_SIGINT
    except recorder.OutputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_IO
    except (ssp.SSPError, master.MasterError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    finally:
        if work is not None:
            shutil.rmtree(work, ignore_errors=True)
    _print_result(result, out)
    code = exit_code(result.status, (result.failure or {}).get("kind"))
    if result.status != "ok":
        what = {"missed_target": "target missed", "timeout": "timeout"}.get(result.status, "run failed")
        print(f"error: {what}: {result.message}", file=sys.stderr)
    if result.abandoned:  # a hung doStep still runs in its thread: do not wait for it at exit
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code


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
    codes = []
    for i, r in enumerate(results):
        print(f"branch {i} ({args.branches[i]}): {r.status}: t_f = {r.final_time_s:.4f} s, "
              f"weight = {r.final_weight_lb:,.1f} lb, errors {r.terminal_error}  -> {out / f'branch_{i}'}")
        codes.append(exit_code(r.status, (r.failure or {}).get("kind")))
    return branches_exit_code(codes)


def branches_exit_code(codes: Sequence[int]) -> int:
    """The exit code of several branches: the worst, a failure before a timeout before a missed target.

    0 only when every branch is ``ok``; a failed branch (1, 5, 130, 143: the first such) wins over a
    timeout (4), which wins over a missed target (3).
    """
    failed = [c for c in codes if c not in (EXIT_OK, EXIT_MISSED_TARGET, EXIT_TIMEOUT)]
    if failed:
        return failed[0]
    for c in (EXIT_TIMEOUT, EXIT_MISSED_TARGET):
        if c in codes:
            return c
    return EXIT_OK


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
                                     description="FMI co-simulation of the ALS launch guidance (NASA CR-4568)",
                                     epilog=EXIT_CODES_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("build", help="build the FMUs and pack the .ssp scenarios into build/")
    build.add_arguments(p)
    p.set_defaults(func=build.main)
    p = sub.add_parser("run", help="run a scenario (.ssp or .ssd) on its schedule (fixed or staged-ascent)",
                       epilog=EXIT_CODES_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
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
