"""The report of a results folder: figures, one ``report.md`` per scenario, the paper's claims.

:func:`write_report` reads the tables the runner wrote into ``out_dir``::

    out_dir/environment.json
    out_dir/<scenario>/{windows,summary,reference,trajectory,footsteps}.csv, scenario.toml

and writes

- ``out_dir/<scenario>/report.md`` and ``out_dir/<scenario>/figures/*.png``;
- ``out_dir/paper/report.md`` (the paper's claims next to this run's numbers,
  :func:`claims`) and ``out_dir/paper/fig{1,2,3,4}_*.png``;
- ``out_dir/README.md``, the index, and ``out_dir/entry_cost.csv`` (what each entry
  cost, :mod:`walkqp.report.cost`).

Every file is written atomically.  Nothing here raises on a partial run (a
quick run with only some scenarios, a table missing, a backend absent): what
cannot be computed is skipped and the report says so.  Fig. 1 is the only
figure that runs the core: two short reference rollouts (nominal, perturbed)
up to the paper's window 132.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from walkqp.bench.files import write_csv, write_text
from walkqp.report.cost import cost_lines, entry_costs
from walkqp.report.markdown import _fmt, header_lines, md_table, ranked_summary
from walkqp.report.paper import _paper_report
from walkqp.report.scenario import _scenario_report
from walkqp.report.tables import (
    BUILTIN,
    HIGH,
    PAPER_DIR,
    discover_scenarios,
    load_tables,
    read_environment,
    summarize_windows,
)

# ====================================================================== index


def _backend_section(env: dict[str, Any]) -> list[str]:
    """The run's backend table (``environment.json["backends"]``), if recorded."""
    from walkqp.backends.info import markdown_table

    rows = env.get("backends")
    if not isinstance(rows, list) or not rows:
        return []
    try:
        table = markdown_table(rows)
    except (KeyError, TypeError, AttributeError):
        return []
    return ["## Backends", "", "Installed when the run started; budgets are the solvers' own "
            "options (a backend without a time budget is stopped from outside).", "",
            *table, ""]  # fmt: skip


def _readme(
    out_dir: Path,
    present: list[str],
    requested_missing: list[str],
    env: dict[str, Any],
    env_problem: str,
) -> list[Path]:
    """``README.md``, the index of the run, and ``entry_cost.csv`` (:mod:`walkqp.report.cost`)."""
    lines = ["# Results", "", *header_lines(env, env_problem), "## Scenarios", ""]
    body = []
    walls: list[float | None] = []
    windows: dict[str, Any] = {}
    for name in present:
        st = load_tables(out_dir, name)
        windows[name] = st.windows
        rep = out_dir / name / "report.md"
        link = f"[{name}]({name}/report.md)" if rep.is_file() else f"{name} (no report written)"
        n = (
            len(st.reference)
            if st.reference is not None
            else (st.windows["window"].nunique() if st.windows is not None else 0)
        )
        best = "-"
        summ = (
            st.summary
            if st.summary is not None
            else (summarize_windows(st.windows) if st.windows is not None else None)
        )
        if summ is not None and len(summ) and (summ["settings"] == HIGH).any():
            s, _ = ranked_summary(summ, HIGH)
            ok = s[s["ratio"].notna() & ~s["variant"].isin(("oracle", "floor"))]
            if len(ok):
                r = ok.iloc[0]  # the fastest real solver (oracle and floor know the answer)
                best = f"{r['backend']}/{r['variant']} ({_fmt(r['time_median_s'], 'ms')} ms)"
        desc = str(st.scenario.get("description", ""))
        desc = desc if len(desc) <= 120 else desc[:117].rstrip() + "..."
        wall = _wall_time(out_dir / name)
        walls.append(wall)
        body.append([link, n, best, "-" if wall is None else f"{wall:.0f} s", desc])
    if body:
        lines += [
            md_table(
                [
                    "scenario",
                    "windows",
                    f"fastest solver on {HIGH} (median)",
                    "wall time",
                    "description",
                ],
                body,
                "lrlrl",
            ),
            "",
        ]
        if walls and all(w is not None for w in walls):
            total = sum(walls)
            lines += [
                f"Wall time of the scenarios' runs (`run_time.json`, measured by `walkqp-bench`): "
                f"{total:.0f} s = {int(total // 60)} min {total % 60:.0f} s in all, reports and figures not included.",
                "",
            ]
    else:
        lines += ["*No scenario folder in this run.*", ""]
    absent = [n for n in BUILTIN if n not in present]
    if absent:
        lines += [
            f"Built-in scenarios not in this run: {', '.join(absent)} (the claims and figures that need them are skipped and say so).",
            "",
        ]
    if requested_missing:
        lines += [
            f"Requested but absent from the results folder: {', '.join(requested_missing)}.",
            "",
        ]
    written = []
    costs = entry_costs(windows)
    if len(costs):
        written.append(write_csv(out_dir / "entry_cost.csv", costs))
        lines += cost_lines(costs, [n for n, w in windows.items() if w is not None])
    lines += _backend_section(env)
    lines += ["## The paper", "", f"[The paper's claims and Figs. 1-4]({PAPER_DIR}/report.md)", ""]
    figs = sorted((out_dir / PAPER_DIR).glob("fig*.png"))
    lines += [f"- [{p.stem}]({PAPER_DIR}/{p.name})" for p in figs]
    lines += _studies(out_dir)
    return [*written, write_text(out_dir / "README.md", "\n".join(lines).rstrip() + "\n")]


def _wall_time(folder: Path) -> float | None:
    """The scenario run's wall time in s (``run_time.json``), None when absent or unreadable."""
    import json

    try:
        return float(json.loads((folder / "run_time.json").read_text())["wall_s"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _studies(out_dir: Path) -> list[str]:
    """Links to the studies kept beside the replay results, when present.

    ``closed-loop/`` (``walkqp-bench --mode closed-loop --out DIR/closed-loop``,
    ``make closed-loop``), ``scale/`` (``walkqp-bench scale``, ``make scale``) and
    ``sweep/NAME/`` (``walkqp-bench sweep``, ``make sweep``).
    """
    out: list[str] = []
    cl = out_dir / "closed-loop"
    if (cl / "README.md").is_file():
        out += [
            "",
            "## Closed loop per backend",
            "",
            "Each backend drives its own rollout: [closed-loop results](closed-loop/README.md)",
        ]
        out += [
            f"- [{d.name}: rollouts.csv](closed-loop/{d.name}/rollouts.csv)"
            for d in sorted(cl.iterdir())
            if (d / "rollouts.csv").is_file()
        ]
    rt = out_dir / "realtime"
    if (rt / "report.md").is_file():
        out += [
            "",
            "## Real-time budgets in closed loop",
            "",
            "What each solver hands the controller when its iteration budget ends "
            "(`make realtime`): [report](realtime/report.md), [rollouts.csv](realtime/rollouts.csv)",
        ]
    sc = out_dir / "scale"
    if (sc / "scale.csv").is_file():
        out += [
            "",
            "## Cost against the horizon length",
            "",
            "[scale.csv](scale/scale.csv), [fitted slopes](scale/scale_fits.csv)",
        ]
        out += [f"- [{p.stem}](scale/{p.name})" for p in sorted(sc.glob("*.png"))]
    sweeps = sorted(d for d in (out_dir / "sweep").glob("*") if (d / "report.md").is_file())
    if sweeps:
        out += [
            "",
            "## Sweeps (Dask)",
            "",
            "Many closed loops or replays over scenario keys, solvers and budgets "
            "(`walkqp-bench sweep`, `make sweep`):",
        ]
        out += [f"- [{d.name}](sweep/{d.name}/report.md)" for d in sweeps]
    return out


def _one_scenario(
    out_dir: Path, name: str, env: dict[str, Any], env_problem: str | None
) -> list[Path]:
    """The figures and ``report.md`` of one scenario folder."""
    return _scenario_report(out_dir, load_tables(out_dir, name), env, env_problem)


def _run_parts(parts: list[tuple[Callable[..., list[Path]], tuple]], jobs: int) -> list[Path]:
    """Run the report's independent parts, ``jobs`` at a time; their files in part order.

    Each part (a scenario's report, the paper's) reads the tables and writes
    files of its own, so they can run in separate processes
    (:class:`concurrent.futures.ProcessPoolExecutor`, forkserver where
    available): the report of a full run is 7 scenarios of about 10 s of
    matplotlib drawing each.  The parts are submitted longest first (the
    paper's, then the scenarios), and an error in any is raised here.
    """
    if jobs <= 1 or len(parts) <= 1:
        return [p for fn, args in parts for p in fn(*args)]
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    method = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
    getter = getattr(os, "sched_getaffinity", None)
    cores = set(getter(0)) if getter else None
    with ProcessPoolExecutor(
        min(jobs, len(parts)),
        mp_context=mp.get_context(method),
        initializer=_on_cores,
        initargs=(cores,),
    ) as pool:
        futures = [pool.submit(fn, *args) for fn, args in reversed(parts)][::-1]
        return [p for f in futures for p in f.result()]


def _on_cores(cores: set[int] | None) -> None:
    """A report process's start: run on ``cores`` (this process's cores when the pool began).

    A worker inherits the affinity of the fork server it is forked from, and the
    benchmark's fork server may have been started while the runner was pinned to one
    core for a timed round: both report processes then shared that one core (the
    report of a full run took 91 s instead of 35 s).
    """
    setter = getattr(os, "sched_setaffinity", None)
    if cores and setter is not None:
        try:
            setter(0, cores)
        except OSError:
            pass


def write_report(
    out_dir: str | Path,
    scenarios: list[str] | None = None,
    *,
    rollouts: bool = True,
    jobs: int = 1,
) -> list[Path]:
    """Write the figures and markdown reports of a results folder.

    Parameters
    ----------
    out_dir : the runner's results folder.
    scenarios : scenario folders to report on (default: every scenario folder
        found).  Names without a folder are listed as absent in README.md.
    rollouts : run the two short reference rollouts Fig. 1 needs (~2 s).
    jobs : processes the scenario reports and the paper's run in (:func:`_run_parts`).

    Returns
    -------
    Every file written: figures, ``<scenario>/report.md``,
    ``paper/report.md``, ``README.md``.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    env, env_problem = read_environment(out_dir)
    present = discover_scenarios(out_dir)
    names = present if scenarios is None else list(dict.fromkeys(scenarios))
    requested_missing = [n for n in names if n not in present]
    parts: list[tuple[Callable[..., list[Path]], tuple]] = [
        (_one_scenario, (out_dir, name, env, env_problem)) for name in names if name in present
    ]
    parts.append((_paper_report, (out_dir, env, env_problem, rollouts)))
    written = _run_parts(parts, jobs)
    written += _readme(out_dir, present, requested_missing, env, env_problem)
    return written


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m walkqp.report DIR [SCENARIO ...]``."""
    import argparse

    p = argparse.ArgumentParser(
        prog="python -m walkqp.report", description="Write the report of a results folder."
    )
    p.add_argument("out_dir")
    p.add_argument("scenarios", nargs="*")
    p.add_argument(
        "--no-rollouts",
        action="store_true",
        help="skip Fig. 1 (it runs two short reference rollouts)",
    )
    a = p.parse_args(argv)
    paths = write_report(Path(a.out_dir), a.scenarios or None, rollouts=not a.no_rollouts)
    print(f"wrote {len(paths)} files; index: {Path(a.out_dir) / 'README.md'}")
    return 0
