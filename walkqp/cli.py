"""``walkqp-bench``: the command line.

Exit status: 0 everything ran and every row succeeded; 1 the run finished but
something failed on the way (a rollout ended early, a backend failed on some
window); 2 bad input (unknown or malformed scenario, solver set or setting),
nothing written.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence

import numpy as np

EXIT_OK, EXIT_FAILURES, EXIT_BAD_INPUT = 0, 1, 2
SUBCOMMANDS = ("run", "list", "export", "report", "scale", "realtime")


def _err(msg: str) -> None:
    print(f"walkqp-bench: {msg}", file=sys.stderr)


def cmd_export(args: argparse.Namespace) -> int:
    from walkqp.bench.export import export_rollout
    from walkqp.mpc.closedloop import rollout
    from walkqp.mpc.scenario import ScenarioError, load_scenario

    try:
        sc = load_scenario(args.scenario)
    except ScenarioError as exc:
        _err(str(exc))
        return EXIT_BAD_INPUT
    ro = rollout(sc)
    paths = export_rollout(ro, args.out)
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


def _parse_windows(text: str | None) -> list[int] | None:
    """``"0:100"``, ``"120,132,140"`` or ``"0:10,132"`` -> window indices."""
    if not text:
        return None
    out: list[int] = []
    for part in text.split(","):
        if ":" in part:
            a, b = part.split(":", 1)
            out += list(range(int(a), int(b)))
        else:
            out.append(int(part))
    return out


QUICK = {"windows": "120:150", "repeat": 1}


def cmd_run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from walkqp.bench.environment import pin_threads, write_environment
    from walkqp.bench.plan import RunConfig, expand
    from walkqp.bench.runner import run_scenario
    from walkqp.bench.solversets import PROFILES, SolverSetError, load_solver_set
    from walkqp.mpc.scenario import ScenarioError, builtin_scenarios, load_scenario
    from walkqp.studies.baseline import scenario_baseline

    names: list[str] = []
    for s in args.scenario or ["nominal"]:
        names += builtin_scenarios() if s == "all" else [s]
    try:
        scenarios = [load_scenario(n) for n in names]
        sset = load_solver_set(args.solvers)
    except (ScenarioError, SolverSetError) as exc:
        _err(str(exc))
        return EXIT_BAD_INPUT
    settings = list(sset.settings)
    if args.settings:
        settings = [s.strip() for s in args.settings.split(",") if s.strip()]
        bad = [s for s in settings if s not in PROFILES]
        if bad:
            _err(f"unknown settings profile {bad[0]!r} (valid: {', '.join(PROFILES)})")
            return EXIT_BAD_INPUT
    settings.sort(key=lambda s: PROFILES.index(s))  # high_accuracy leads
    try:
        windows = _parse_windows(args.windows or (QUICK["windows"] if args.quick else None))
    except ValueError:
        _err(f"--windows: cannot parse {args.windows!r} (use e.g. 0:100 or 120,132)")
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
        time_limit=args.time_limit,
        resume=args.resume,
        progress=not args.no_progress,
        jobs=max(1, args.jobs),
    )
    try:
        expand(sset, settings)
    except (KeyError, ValueError) as exc:
        _err(str(exc.args[0] if exc.args else exc))
        return EXIT_BAD_INPUT
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    pins = pin_threads()
    code = EXIT_OK
    t0 = time.perf_counter()
    try:
        write_environment(out, cfg, sset)
        for sc in scenarios:
            t1 = time.perf_counter()
            df, summary, messages = run_scenario(sc, sset, cfg, out, on_reference=scenario_baseline)
            for m in messages:
                print(m if m.startswith("info: ") else f"note: {m}", file=sys.stderr)
            if any(not m.startswith(("skipped", "info: ")) for m in messages):
                code = EXIT_FAILURES
            print(
                f"\n{sc.name}: {df['window'].nunique()} windows x {len(summary)} combinations in {time.perf_counter() - t1:.1f} s -> {out / sc.name}"
            )
            print(_summary_text(summary))
    finally:
        pins.unregister() if hasattr(pins, "unregister") else None
    if not args.no_report:
        try:
            from walkqp.report import write_report

            write_report(out, [sc.name for sc in scenarios])
        except ImportError:
            pass
    print(f"done in {time.perf_counter() - t0:.1f} s")
    return code


def _summary_text(summary) -> str:
    """A concise table: the fastest first, ratios to the fastest successful entry."""
    if summary.empty:
        return "  (no rows)"
    s = summary.sort_values(
        ["settings", "time_median_s"],
        key=lambda c: c.map({"high_accuracy": 0, "default": 1}) if c.name == "settings" else c,
    )
    lines = [
        f"  {'backend':<10} {'variant':<7} {'settings':<13} {'success':>7} {'median':>10} {'p95':>10} {'x fastest':>9}"
    ]
    for prof, g in s.groupby("settings", sort=False):
        # ratios to the fastest real solver: walkqp oracle and floor start from the known answer
        real = (g["success_rate"] > 0) & ~(
            (g["backend"] == "walkqp") & g["variant"].isin(("oracle", "floor"))
        )
        best = g.loc[real, "time_median_s"].min()
        for _, r in g.iterrows():
            ratio = r["time_median_s"] / best if best and best == best else float("nan")
            lines.append(
                f"  {r['backend']:<10} {r['variant']:<7} {prof:<13} {r['success_rate']:>7.1%} {r['time_median_s'] * 1e6:>8.0f}us {r['time_p95_s'] * 1e6:>8.0f}us {ratio:>9.1f}"
            )
    return "\n".join(lines)


def cmd_report(args: argparse.Namespace) -> int:
    from pathlib import Path

    from walkqp.report import write_report

    folder = Path(args.dir)
    if not folder.is_dir():
        _err(f"{folder}: no such results folder")
        return EXIT_BAD_INPUT
    paths = write_report(folder, args.scenario)
    print(f"wrote {len(paths)} files under {folder}")
    return EXIT_OK


def cmd_scale(args: argparse.Namespace) -> int:
    from pathlib import Path

    from walkqp.bench.solversets import SolverSetError, load_solver_set
    from walkqp.studies.scaling import main_scale

    try:
        load_solver_set(args.solvers)
        Ns = [int(v) for v in args.n.split(",")]
    except SolverSetError as exc:
        _err(str(exc))
        return EXIT_BAD_INPUT
    except ValueError:
        _err(f"--n: expected comma-separated integers, got {args.n!r}")
        return EXIT_BAD_INPUT
    settings = [s.strip() for s in args.settings.split(",")] if args.settings else None
    return main_scale(Ns, args.solvers, settings, args.repeat, Path(args.out), args.windows)


def cmd_realtime(args: argparse.Namespace) -> int:
    from pathlib import Path

    from walkqp.studies.realtime import main_realtime

    return main_realtime(Path(args.out), quick=args.quick, jobs=args.jobs)


def cmd_list(args: argparse.Namespace) -> int:
    from walkqp.mpc.scenario import builtin_scenarios

    print("scenarios:", ", ".join(builtin_scenarios()))
    from walkqp.bench.solversets import builtin_solver_sets

    print("solver sets:", ", ".join(builtin_solver_sets()))
    from walkqp import backends

    ok, skipped = backends.list_backends()
    print("backends (variants):")
    names: dict[str, list[str]] = {}
    for b, v in ok:
        names.setdefault(b, []).append(v)
    for b, vs in names.items():
        print(f"  {b}: {', '.join(vs)}")
    for b, v, why in skipped:
        print(f"  skipped {b} ({v}): {why}")
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="walkqp-bench", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="command")
    r = sub.add_parser("run", help="benchmark backends on scenarios (the default command)")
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
    r.add_argument("--repeat", type=int, help="solves per window and backend (default 5; quick 1)")
    r.add_argument("--windows", help="subset of recorded windows, e.g. 0:100 or 120,132")
    r.add_argument("--out", default="results", help="output folder (default results)")
    r.add_argument("--quick", action="store_true", help=f"windows {QUICK['windows']}, one repeat")
    r.add_argument("--mode", choices=("replay", "closed-loop"), default="replay")
    r.add_argument(
        "--time-limit", type=float, default=1.0, help="per-solve time limit in seconds (default 1)"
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
        type=int,
        default=1,
        help="backends run at once (their combinations each in a worker process; default 1; replay mode)",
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
    sc.add_argument("--repeat", type=int, default=3)
    sc.add_argument("--windows", type=int, default=40, help="windows per N")
    sc.add_argument("--out", default="results")
    sc.set_defaults(func=cmd_scale)
    rt = sub.add_parser(
        "realtime",
        help="closed loop under iteration budgets 1, 2, 3, 5, 10, unlimited: what each solver "
        "hands the controller when its budget ends",
    )
    rt.add_argument("--out", default="results/realtime")
    rt.add_argument("--quick", action="store_true", help="CI: 10 windows, budgets 1 and unlimited")
    rt.add_argument("--jobs", type=int, default=2, help="processes (default 2)")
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
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    code = args.func(args)
    if getattr(args, "verbose_time", False):
        print(f"done in {time.perf_counter() - t0:.1f} s")
    return code


if __name__ == "__main__":
    raise SystemExit(main())
