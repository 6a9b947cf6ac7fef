"""``walkqp-bench``: benchmark QP solvers on the window QPs of a walking MPC.

Builds the per-window QPs of linear MPC walking pattern generation (Dimitrov,
Wieber, Ferreau, Diehl, ICRA 2008) for a scenario, feeds them in order to
every backend of a solver set (the home-grown hot-started active-set solver
and the installed QP solvers, cold, warm and hot), and writes one row per
window and solver, a summary, reports and figures.

Exit status (``--help`` has the table): 0 the run completed, failed rows
included (they are results, each with its reason); 1 with ``--strict``, some
row failed or a rollout ended early; 2 bad input (unknown or malformed
scenario, solver set, setting or flag value, an output folder that cannot be
written), nothing written; 3 an output file could not be written during the
run (disk full...): the message names the file, and the rows finished so far
are kept in the scenario's journal ``windows.partial.csv`` (``--resume``
continues from it); 4 the run completed but a backend's own times were far
below the harness clock, so its timings cannot be trusted.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from walkqp.bench.defaults import (
    GIVE_UP_AFTER,
    REPEAT_BUDGET_S,
    default_jobs,
    give_up_count,
    limit_seconds,
    scenario_time_limit,
    time_limit_text,
)
from walkqp.bench.preflight import positive_int

EXIT_OK, EXIT_FAILURES, EXIT_BAD_INPUT, EXIT_WRITE_FAILED = 0, 1, 2, 3
#: the harness cannot trust this run's timings (a backend's own clock far below the harness's)
EXIT_UNTRUSTED_CLOCK = 4
SUBCOMMANDS = ("run", "list", "export", "report", "scale", "sweep", "realtime")


def _err(msg: str) -> None:
    print(f"walkqp-bench: {msg}", file=sys.stderr)


def cmd_export(args: argparse.Namespace) -> int:
    from walkqp.bench.export import export_rollout
    from walkqp.bench.files import OutputWriteError
    from walkqp.bench.preflight import InputError, check_output_folder
    from walkqp.mpc.closedloop import rollout
    from walkqp.mpc.scenario import ScenarioError, load_scenario

    try:
        sc = load_scenario(args.scenario)
        check_output_folder(args.out)
    except (ScenarioError, InputError) as exc:
        _err(str(exc))
        return EXIT_BAD_INPUT
    ro = rollout(sc)
    try:
        paths = export_rollout(ro, args.out)
    except OutputWriteError as exc:
        _err(str(exc))
        return EXIT_WRITE_FAILED
    build = np.median(ro.build_times) * 1e6 if ro.build_times else float("nan")
    print(
        f"{sc.name}: {len(ro.windows)} windows, status {ro.status}; median window build {build:.0f} us"
    )
    for p in paths:
        print(f"  wrote {p}")
    if not ro.ok:
        _err(
            f"{sc.name}: the rollout ended early ({ro.status}) at {ro.message}; the windows before it were exported"
        )
        return EXIT_FAILURES
    return EXIT_OK


QUICK = {"windows": "120:150", "repeat": 1}


def cmd_run(args: argparse.Namespace) -> int:
    from walkqp.bench.environment import pin_threads, write_environment
    from walkqp.bench.files import OutputWriteError
    from walkqp.bench.plan import RunConfig, expand
    from walkqp.bench.preflight import (
        InputError,
        check_callables,
        check_output_folder,
        check_scenarios_distinct,
        check_windows,
        parse_windows,
    )
    from walkqp.bench.runner import run_scenario
    from walkqp.bench.solversets import PROFILES, SolverSetError, load_solver_set
    from walkqp.mpc.scenario import ScenarioError, builtin_scenarios, load_scenario
    from walkqp.studies.baseline import scenario_baseline

    # everything is checked before anything runs or is written (exit 2)
    names: list[str] = []
    for s in args.scenario or ["nominal"]:
        names += builtin_scenarios() if s == "all" else [s]
    try:
        scenarios = [load_scenario(n) for n in names]
        sset = load_solver_set(args.solvers)
        check_callables(sset)
    except (ScenarioError, SolverSetError) as exc:
        _err(str(exc))
        return EXIT_BAD_INPUT
    settings = list(sset.settings)
    if args.settings is not None:
        settings = list(dict.fromkeys(s.strip() for s in args.settings.split(",") if s.strip()))
        bad = [s for s in settings if s not in PROFILES]
        if bad or not settings:
            what = f"unknown settings profile {bad[0]!r}" if bad else "no profile given"
            _err(f"--settings {args.settings!r}: {what} (valid: {', '.join(PROFILES)})")
            return EXIT_BAD_INPUT
    settings.sort(key=lambda s: PROFILES.index(s))  # high_accuracy leads
    try:
        check_scenarios_distinct(scenarios)
        windows = None
        if args.windows is not None and args.mode == "closed-loop":
            raise InputError(
                f"--windows {args.windows}: not used by --mode closed-loop "
                "(each backend drives the whole rollout); leave it out"
            )
        if args.windows is not None:
            windows = parse_windows(args.windows)
            check_windows(windows, scenarios, f"--windows {args.windows}")
        elif args.quick:
            windows = _quick_windows(scenarios)
    except InputError as exc:
        _err(str(exc))
        return EXIT_BAD_INPUT
    from walkqp.backends.budget import BudgetError, parse_budgets

    try:
        budgets = parse_budgets(args.budget) if args.budget else []
    except BudgetError as exc:
        _err(f"--budget: {exc}")
        return EXIT_BAD_INPUT
    if budgets and args.mode != "closed-loop":
        _err(
            "--budget applies to --mode closed-loop (a budget acts on what the controller applies)"
        )
        return EXIT_BAD_INPUT
    cfg = RunConfig(
        budgets=tuple(budgets),
        settings=tuple(settings),
        repeat=args.repeat if args.repeat is not None else (QUICK["repeat"] if args.quick else 5),
        windows=windows,
        mode=args.mode,
        time_limit=scenario_time_limit(args.time_limit, scenarios[0]),
        resume=args.resume,
        progress=not args.no_progress,
        jobs=args.jobs if args.jobs is not None else default_jobs(),
        timed=sset.timed,
        rounds=args.rounds if args.rounds is not None else (1 if args.quick else sset.rounds),
        give_up_after=args.give_up_after,
        repeat_budget_s=args.repeat_budget,
    )
    try:
        expand(sset, settings)
        check_output_folder(args.out)  # last: the only check that creates something
    except InputError as exc:
        _err(str(exc))
        return EXIT_BAD_INPUT
    except (KeyError, ValueError) as exc:
        _err(str(exc.args[0] if exc.args else exc))
        return EXIT_BAD_INPUT
    out = Path(args.out)
    pins = pin_threads()
    failed = untrusted = False
    t0 = time.perf_counter()
    phase, done = "start", []
    limits = {sc.name: scenario_time_limit(args.time_limit, sc) for sc in scenarios}
    try:
        budget = cfg.repeat_budget_s if math.isfinite(cfg.repeat_budget_s) else None
        env_cfg = replace(cfg, time_limit=_limits_record(limits), repeat_budget_s=budget)
        write_environment(out, env_cfg, sset)
        for sc in scenarios:
            phase = sc.name
            t1 = time.perf_counter()
            scfg = replace(cfg, time_limit=limits[sc.name])
            df, summary, messages = run_scenario(
                sc, sset, scfg, out, on_reference=scenario_baseline
            )
            _record_wall_time(out / sc.name, time.perf_counter() - t1, scfg)
            for m in messages:
                print(m if m.startswith("info: ") else f"note: {m}", file=sys.stderr)
            f, u = run_verdict(df, messages)
            failed, untrusted = failed or f, untrusted or u
            print(
                f"\n{sc.name}: {df['window'].nunique()} windows x {len(summary)} combinations in "
                f"{time.perf_counter() - t1:.1f} s (time limit {time_limit_text(limits[sc.name])})"
                f" -> {out / sc.name}"
            )
            print(_summary_text(summary))
            print(_headline_text(df))
            done.append(sc.name)
        phase = "report"
        report = None
        if not args.no_report:
            try:
                from walkqp.report import write_report

                write_report(out, [sc.name for sc in scenarios], jobs=cfg.jobs)
                report = out / "README.md"
            except ImportError:
                pass
    except OutputWriteError as exc:
        return _write_failed(exc, out, phase, done)
    finally:
        pins.unregister() if hasattr(pins, "unregister") else None
    where = f"report: {report}" if report is not None else f"tables in {out}"
    print(f"done in {time.perf_counter() - t0:.1f} s; {where}")
    return exit_code(failed, untrusted, args.strict)


def run_verdict(df: Any, messages: Sequence[str]) -> tuple[bool, bool]:
    """``(failed, untrusted)`` of one scenario's run.

    ``failed``: some row has ``success`` False, or a note says something
    failed (a rollout ended early; a note of a skipped backend or an
    ``info:`` note does not count).  ``untrusted``: some row's ``time_flag``
    is set (a backend's own times far below the harness clock).
    """
    ok = df["success"].astype(bool) if len(df) else []
    failed = bool(len(df)) and not bool(ok.all())
    failed = failed or any(not m.startswith(("skipped", "info: ")) for m in messages)
    flag = df["time_flag"] if "time_flag" in df else []
    untrusted = bool(len(df)) and bool((flag.notna() & (flag.astype(str) != "")).any())
    return failed, untrusted


def exit_code(failed: bool, untrusted: bool, strict: bool) -> int:
    """The exit status of a completed run (:data:`EPILOG`).

    :data:`EXIT_UNTRUSTED_CLOCK` when the harness cannot trust the run's
    timings, else :data:`EXIT_FAILURES` for failures under ``--strict``,
    else :data:`EXIT_OK`: failed rows are results, as in qpbenchmark.
    """
    if untrusted:
        return EXIT_UNTRUSTED_CLOCK
    return EXIT_FAILURES if (strict and failed) else EXIT_OK


def _limits_record(limits: dict[str, float]) -> Any:
    """``environment.json``'s time limit: seconds (None for no limit), or one per scenario."""
    values = {(v if math.isfinite(v) else None) for v in limits.values()}
    if len(values) == 1:
        return values.pop()
    return {k: (v if math.isfinite(v) else None) for k, v in limits.items()}


def _record_wall_time(folder: Path, seconds: float, cfg: Any) -> None:
    """``run_time.json`` beside a scenario's tables: its wall time and how it ran."""
    import json

    from walkqp.bench.files import write_text

    write_text(
        folder / "run_time.json",
        json.dumps(
            {"wall_s": round(seconds, 1), "jobs": cfg.jobs, "rounds": cfg.rounds,
             "time_limit_s": cfg.time_limit if math.isfinite(cfg.time_limit) else None,
             "give_up_after": cfg.give_up_after},
            indent=2,
        ) + "\n",
    )  # fmt: skip


def _quick_windows(scenarios) -> list[int]:
    """``--quick``'s windows (:data:`QUICK`), those every scenario records; else its first 30.

    Refused (:class:`walkqp.bench.preflight.InputError`) only when a scenario
    records no window at all.
    """
    from walkqp.bench.preflight import InputError, parse_windows

    wanted = parse_windows(QUICK["windows"], "--quick")
    n = min(sc.run.windows for sc in scenarios)
    kept = [i for i in wanted if i < n]
    if not kept:
        kept = list(range(min(n, len(wanted))))
    if not kept:
        raise InputError("--quick: a scenario records no window")
    return kept


def _write_failed(exc: OSError, out: Path, phase: str, done: list[str]) -> int:
    """Exit status 3: say which file could not be written, and what is kept.

    ``phase`` is ``"start"`` (environment.json), a scenario name (its tables)
    or ``"report"``; ``done`` the scenarios whose tables are complete.
    """
    path = getattr(exc, "path", None) or exc.filename
    msg = f"cannot write {path or 'the output'}: {exc.strerror or exc}"
    if phase == "start":
        msg += "; nothing was run"
    elif phase == "report":
        msg += f"; every table is written, only the report is missing (walkqp-bench report {out})"
    else:
        journal = out / phase / "windows.partial.csv"
        if journal.exists():
            msg += f"; the rows of {phase} finished so far are kept in {journal} (free space, then rerun with --resume)"
        else:
            msg += f"; no row of {phase} had finished"
    if done and phase != "report":
        msg += f"; the tables of {', '.join(done)} are complete"
    _err(msg)
    return EXIT_WRITE_FAILED


def _summary_text(summary) -> str:
    """A concise table: the fastest first, ratios to the fastest successful entry.

    A number that does not exist (no successful window) prints as ``-``.
    """
    if summary.empty:
        return "  (no rows)"
    s = summary.sort_values(
        ["settings", "time_median_s"],
        key=lambda c: c.map({"high_accuracy": 0, "default": 1}) if c.name == "settings" else c,
    )
    lines = [
        f"  {'backend':<10} {'variant':<7} {'settings':<13} {'form':<10} {'success':>7} {'median':>10} {'p95':>10} {'x fastest':>9}"
    ]
    for prof, g in s.groupby("settings", sort=False):
        # ratios to the fastest real solver: walkqp oracle and floor start from the known answer
        real = (g["success_rate"] > 0) & ~(
            (g["backend"] == "walkqp") & g["variant"].isin(("oracle", "floor"))
        )
        best = g.loc[real, "time_median_s"].min()
        for _, r in g.iterrows():
            ratio = r["time_median_s"] / best if best and best == best else math.nan
            lines.append(
                f"  {r['backend']:<10} {r['variant']:<7} {prof:<13} {r.get('formulation', 'condensed'):<10} "
                f"{r['success_rate']:>7.1%} {_us(r['time_median_s']):>10} {_us(r['time_p95_s']):>10} "
                f"{_num(ratio, '.1f'):>9}"
            )
    return "\n".join(lines)


def _num(value: Any, spec: str) -> str:
    """``format(value, spec)``, or ``-`` for a missing (NaN, None) or infinite number."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        return "-"
    return format(v, spec) if math.isfinite(v) else "-"


def _us(seconds: Any) -> str:
    """Seconds as ``"123us"``, ``-`` when missing."""
    text = _num(float(seconds) * 1e6 if seconds is not None else math.nan, ".0f")
    return text if text == "-" else f"{text}us"


def _headline_text(windows) -> str:
    """The closing headline of a scenario (:func:`walkqp.report.headline.headline`)."""
    try:
        from walkqp.report.headline import headline
    except ImportError:
        return ""
    return "\n".join(headline(windows))


def cmd_report(args: argparse.Namespace) -> int:
    from walkqp.bench.files import OutputWriteError
    from walkqp.report import write_report

    folder = Path(args.dir)
    if not folder.is_dir():
        _err(f"{folder}: no such results folder")
        return EXIT_BAD_INPUT
    try:
        paths = write_report(folder, args.scenario, jobs=default_jobs())
    except OutputWriteError as exc:
        _err(f"{exc}; the tables are untouched")
        return EXIT_WRITE_FAILED
    print(f"wrote {len(paths)} files under {folder}")
    return EXIT_OK


def cmd_scale(args: argparse.Namespace) -> int:
    from walkqp.bench.files import OutputWriteError
    from walkqp.bench.preflight import (
        InputError,
        check_callables,
        check_output_folder,
        remove_created,
    )
    from walkqp.bench.solversets import SolverSetError, load_solver_set
    from walkqp.studies.scaling import main_scale

    try:
        check_callables(load_solver_set(args.solvers))
        Ns = [int(v) for v in args.n.split(",")]
        created = check_output_folder(args.out)
    except (SolverSetError, InputError) as exc:
        _err(str(exc))
        return EXIT_BAD_INPUT
    except ValueError:
        _err(f"--n: expected comma-separated integers, got {args.n!r}")
        return EXIT_BAD_INPUT
    settings = [s.strip() for s in args.settings.split(",")] if args.settings else None
    try:
        code = main_scale(Ns, args.solvers, settings, args.repeat, Path(args.out), args.windows)
        if code == EXIT_BAD_INPUT:  # refused by the study's own checks: leave nothing behind
            remove_created(created)
        return _completed(code, args.strict)
    except OutputWriteError as exc:
        _err(str(exc))
        return EXIT_WRITE_FAILED


def cmd_sweep(args: argparse.Namespace) -> int:
    from walkqp.studies.sweep_run import main as sweep_main

    code = sweep_main(
        args.sweep,
        workers=args.workers,
        scheduler=args.scheduler,
        out=args.out,
        resume=args.resume,
        quick=args.quick,
        progress=not args.no_progress,
    )
    return _completed(code, args.strict)


def _completed(code: int, strict: bool) -> int:
    """A study's status: its "some result failed" (1) is 0 unless ``--strict``, as for a run."""
    return EXIT_OK if (code == EXIT_FAILURES and not strict) else code


def cmd_realtime(args: argparse.Namespace) -> int:
    from pathlib import Path

    from walkqp.studies.realtime import main_realtime

    return main_realtime(Path(args.out), quick=args.quick, jobs=args.jobs, scheduler=args.scheduler)


def cmd_list(args: argparse.Namespace) -> int:
    from walkqp.mpc.scenario import builtin_scenarios

    print("scenarios:", ", ".join(builtin_scenarios()))
    from walkqp.bench.solversets import builtin_solver_sets

    print("solver sets:", ", ".join(builtin_solver_sets()))
    from walkqp import backends
    from walkqp.backends.info import format_table

    ok, skipped = backends.list_backends()
    print("backends (installed variants, native iteration/time budgets, license, what hot reuses):")
    print("\n".join("  " + line for line in format_table().splitlines()))
    for b, v, why in skipped:
        print(f"  skipped {b} ({v}): {why}")
    return EXIT_OK


EPILOG = """\
most common commands:
  walkqp-bench --scenario perturbed                # one scenario, the default solver set
  walkqp-bench --scenario all --solvers paper      # every built-in scenario, the paper's solvers
  walkqp-bench --quick --scenario all --solvers quick   # what CI runs (30 windows, one repeat)

'run' is the default command: 'walkqp-bench run --help' lists its options.

exit status:
  0  the run completed; every row is written, failed rows included: they are results, as
     in qpbenchmark (each says why in its 'reason'; the notes on stderr count them by rule)
  1  --strict only: some row failed, or a rollout ended early (scale and sweep: the same
     with --strict); 'realtime': walkqp applied a ZMP-violating control (a bug, always
     checked); 'export': the reference rollout ended early
  2  bad input (scenario, solver set, settings profile, flag value, output folder):
     nothing written
  3  an output file could not be written during the run (disk full...): the message
     names the file; the finished rows are kept in <out>/<scenario>/windows.partial.csv
     and --resume continues from them
  4  the run completed but its timings cannot be trusted: a backend's own times were far
     below the harness clock (its rows carry time_flag; the notes name it)
"""


def build_parser() -> argparse.ArgumentParser:
    about = "\n\n".join(__doc__.split("\n\n")[:2]).replace("``", "")
    p = argparse.ArgumentParser(
        prog="walkqp-bench",
        description=about,
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = p.add_subparsers(dest="command")
    r = sub.add_parser(
        "run",
        help="benchmark backends on scenarios (the default command)",
        description=about,
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    r.add_argument(
        "--scenario",
        action="append",
        help="built-in name, path to a TOML file, or 'all' (repeatable; default nominal)",
    )
    r.add_argument(
        "--solvers", default="default", help="solver set: built-in name or path (default: default)"
    )
    r.add_argument(
        "--settings", help="comma-separated settings profiles (default: the solver set's)"
    )
    r.add_argument(
        "--repeat", type=positive_int, help="solves per window and backend (default 5; quick 1)"
    )
    r.add_argument(
        "--repeat-budget",
        type=limit_seconds,
        default=REPEAT_BUDGET_S,
        metavar="SECONDS",
        help="stop repeating a window once its solves add up to more than this "
        f"(default {REPEAT_BUDGET_S:g}; 'none': every repeat)",
    )
    r.add_argument("--windows", help="subset of recorded windows, e.g. 0:100 or 120,132")
    r.add_argument("--out", default="results", help="output folder (default results)")
    r.add_argument(
        "--quick",
        action="store_true",
        help=f"windows {QUICK['windows']} (those the scenario records; else its first 30), one repeat",
    )
    r.add_argument("--mode", choices=("replay", "closed-loop"), default="replay")
    r.add_argument(
        "--time-limit",
        type=limit_seconds,
        default=None,
        metavar="SECONDS",
        help="per-solve time limit in seconds, by the adapter's or the harness's clock, whichever "
        "is slower (default: the scenario's control period, 0.02 s for the constant and variable "
        "schemes, 0.005 s for fast sampling; 'none': no limit)",
    )
    r.add_argument(
        "--give-up-after",
        type=give_up_count,
        default=GIVE_UP_AFTER,
        metavar="K",
        help="replay: a combination over the time limit on each of its first K windows is not "
        "solved on the others; their rows are recorded with status 'skipped' "
        f"(default {GIVE_UP_AFTER}; 0: never)",
    )
    r.add_argument(
        "--rounds",
        type=positive_int,
        help="rounds of the solver set's timed backends, pinned, in a new order each round "
        "(default: the solver set's rounds; quick 1)",
    )
    r.add_argument(
        "--budget",
        action="append",
        help="closed loop: per-step solver budget, iterations:K or time:SECONDS or none, "
        "repeatable or a list (iterations:1,2,3,5,10,inf); each combination runs once per budget",
    )
    r.add_argument("--resume", action="store_true", help="continue an interrupted run in --out")
    r.add_argument(
        "--jobs",
        type=positive_int,
        default=None,
        help="backends run at once (their combinations each in a worker process; replay mode; "
        f"default: one per available core, here {default_jobs()})",
    )
    r.add_argument(
        "--strict",
        action="store_true",
        help="exit 1 when some row failed or a rollout ended early (default: a completed run "
        "exits 0, failed rows are results)",
    )
    r.add_argument("--no-progress", action="store_true", help="no progress bar")
    r.add_argument("--no-report", action="store_true", help="tables only, no report and figures")
    r.set_defaults(func=cmd_run)
    e = sub.add_parser("export", help="export the reference rollout of a scenario")
    e.add_argument("--scenario", required=True, help="built-in name or path to a TOML file")
    e.add_argument("--out", required=True, help="output folder")
    e.set_defaults(func=cmd_export)
    rep = sub.add_parser(
        "report", help="rebuild reports and figures from the tables in a results folder"
    )
    rep.add_argument("dir", help="results folder")
    rep.add_argument("--scenario", action="append", help="only these scenarios (repeatable)")
    rep.set_defaults(func=cmd_report)
    sc = sub.add_parser(
        "scale", help="median solve time against the horizon length N (constant 20 ms sampling)"
    )
    sc.add_argument("--n", default="16,25,50,75,100,150,200,300", help="comma-separated N values")
    sc.add_argument("--solvers", default="quick", help="solver set (default quick)")
    sc.add_argument(
        "--settings", help="comma-separated settings profiles (default: the solver set's)"
    )
    sc.add_argument("--repeat", type=positive_int, default=3)
    sc.add_argument("--windows", type=positive_int, default=40, help="windows per N")
    sc.add_argument("--out", default="results")
    sc.add_argument(
        "--strict",
        action="store_true",
        help="exit 1 when some entry failed a window or a reference walk ended early",
    )
    sc.set_defaults(func=cmd_scale)
    sw = sub.add_parser(
        "sweep", help="a sweep file's cells x backend groups on Dask (walkqp.studies.sweep_run)"
    )
    sw.add_argument("sweep", help="sweep file: built-in name (sweeps/) or path")
    where = sw.add_mutually_exclusive_group()
    where.add_argument(
        "--workers", type=int, help="local cluster worker processes (default: one per core)"
    )
    where.add_argument(
        "--scheduler", help="address of an existing Dask scheduler, e.g. tcp://host:8786"
    )
    sw.add_argument("--out", default="results", help="output folder; rows go to OUT/sweep/NAME/")
    sw.add_argument("--resume", action="store_true", help="skip the tasks whose file exists")
    sw.add_argument(
        "--quick", action="store_true", help="the sweep's [quick] subset (what CI runs)"
    )
    sw.add_argument("--no-progress", action="store_true", help="no progress bar")
    sw.add_argument(
        "--strict", action="store_true", help="exit 1 when some task or backend row failed"
    )
    sw.set_defaults(func=cmd_sweep)
    rt = sub.add_parser(
        "realtime",
        help="closed loop under iteration budgets 1, 2, 3, 5, 10, unlimited: what each solver "
        "hands the controller when its budget ends",
    )
    rt.add_argument("--out", default="results/realtime")
    rt.add_argument("--quick", action="store_true", help="CI: 10 windows, budgets 1 and unlimited")
    rt.add_argument(
        "--jobs",
        type=positive_int,
        default=2,
        help="worker processes of the local Dask cluster (default 2)",
    )
    rt.add_argument(
        "--scheduler", help="address of an existing Dask scheduler instead, e.g. tcp://host:8786"
    )
    rt.set_defaults(func=cmd_realtime)
    sub.add_parser("list", help="scenarios, solver sets and installed backends").set_defaults(
        func=cmd_list
    )
    return p


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in SUBCOMMANDS and argv[0] not in ("-h", "--help"):
        argv = ["run", *argv]
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help (0) or a malformed flag (2, argparse's message printed)
        return exc.code if isinstance(exc.code, int) else EXIT_BAD_INPUT
    t0 = time.perf_counter()
    code = args.func(args)
    if getattr(args, "verbose_time", False):
        print(f"done in {time.perf_counter() - t0:.1f} s")
    return code


if __name__ == "__main__":
    raise SystemExit(main())
