"""The benchmark runner: scenario windows x backends -> one row per solve.

Replay (:mod:`walkqp.bench.replay`) or closed loop (:mod:`walkqp.bench.rollouts`)
over the combinations of :mod:`walkqp.bench.plan`; rows (:mod:`walkqp.bench.rows`)
go through the journal (:mod:`walkqp.bench.journal`) into ``windows.csv`` and
``summary.csv``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import pandas as pd

from walkqp.bench.export import footsteps_table, windows_table
from walkqp.bench.files import OutputWriteError, write_csv, write_text
from walkqp.bench.journal import Journal
from walkqp.bench.metrics import TOLERANCES
from walkqp.bench.plan import RunConfig, expand, for_scenario
from walkqp.bench.reasons import failure_notes
from walkqp.bench.replay import replay
from walkqp.bench.rollouts import closed_loop
from walkqp.bench.rows import COLUMNS, summarize, with_formulation
from walkqp.bench.solversets import SolverSet
from walkqp.mpc.closedloop import Rollout, quadprog_solver, rollout
from walkqp.mpc.scenario import Scenario, to_toml


def reference_rollout(sc: Scenario) -> Rollout:
    """The exact reference rollout (quadprog) every replay is fed from."""
    return rollout(sc, quadprog_solver)


def write_reference(ro: Rollout, folder: Path) -> None:
    """The reference rollout's window table, trajectory, footsteps and scenario."""
    write_csv(folder / "reference.csv", windows_table(ro))
    write_csv(folder / "trajectory.csv", pd.DataFrame(ro.trajectory))
    write_csv(folder / "footsteps.csv", footsteps_table(ro))
    write_text(folder / "scenario.toml", to_toml(ro.scenario))


def run_scenario(
    sc: Scenario,
    solver_set: SolverSet,
    cfg: RunConfig,
    out: Path,
    notes: list[str] | None = None,
    on_reference: Callable[[Scenario, Rollout, Path], list[str]] | None = None,
) -> tuple[pd.DataFrame, pd.DataFrame, list[str]]:
    """Run one scenario; write its tables.  Returns (windows, summary, messages).

    A file that cannot be written raises
    :class:`walkqp.bench.files.OutputWriteError`; the journal
    (``windows.partial.csv``) then keeps every row finished so far.

    ``on_reference(sc, reference_rollout, folder)`` runs once the reference
    rollout exists and returns messages: how a later stage (the preview-control
    baseline of :mod:`walkqp.studies.baseline`) joins a run without the bench
    importing it.
    """
    combos, skip_notes = expand(solver_set, cfg.settings)
    combos, form_notes = for_scenario(combos, sc)
    messages = list(notes or []) + skip_notes + form_notes
    folder = out / sc.name
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputWriteError(folder, exc) from exc
    ro = reference_rollout(sc)
    write_reference(ro, folder)
    if not ro.ok:
        messages.append(
            f"{sc.name}: the reference rollout ended early ({ro.status}): {ro.message}; the windows before it are benchmarked"
        )
    if on_reference is not None:
        messages += on_reference(sc, ro, folder)
    journal = Journal(folder / "windows.partial.csv", cfg.resume)
    try:
        if cfg.mode == "closed-loop":
            summaries = closed_loop(sc, ro, combos, cfg, journal)
            write_csv(folder / "rollouts.csv", pd.DataFrame([s.__dict__ for s in summaries]))
            for s in summaries:
                if s.status != "complete":
                    budget = f", budget {s.budget}" if s.budget != "none" else ""
                    messages.append(
                        f"{sc.name}: {s.backend} ({s.variant}, {s.settings}{budget}) closed loop ended: {s.status} at window {s.first_failure}: {s.failure_reason}"
                    )
        else:
            replay(sc, ro, combos, cfg, journal)
    finally:
        journal.close()
    df = with_formulation(pd.DataFrame(journal.rows, columns=COLUMNS))
    df = df.sort_values(
        ["backend", "variant", "settings", "formulation", "budget", "window"], kind="stable"
    ).reset_index(drop=True)
    # the shifted geometric mean counts a failed window at the time limit; without one, at
    # qpbenchmark's runtime tolerance (10 s)
    counted = cfg.time_limit if math.isfinite(cfg.time_limit) else TOLERANCES["default"].runtime
    summary = summarize(df, counted)
    write_csv(folder / "windows.csv", df)
    write_csv(folder / "summary.csv", summary)
    journal.path.unlink(missing_ok=True)
    messages += failure_notes(df, sc.name)  # grouped by the rule the rows failed
    keys = ["backend", "variant", "settings", "budget", "formulation"]
    for (b, v, s, _, form), g in df.groupby(keys, sort=False):
        if form != "condensed":
            s = f"{s}, {form}"
        flag = g["time_flag"]  # "" or NaN (a resumed journal's empty cell): not flagged
        flagged = g[flag.notna() & (flag.astype(str) != "")]
        if len(flagged):
            first = flagged.iloc[0]
            messages.append(
                f"{sc.name}: {b} ({v}, {s}): its own times are far below the harness clock on {len(flagged)} of {len(g)} windows ({first['time_flag']}), first window {int(first['window'])}: solve_s {first['time_median_s']:.3g} s, harness_s {first['harness_s']:.3g} s; its time columns are not to be trusted"
            )
    return df, summary, messages
