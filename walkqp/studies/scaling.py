"""How the cost of a window QP grows with the horizon N (Section III-A).

With constant sampling ``T = sampling.period`` (20 ms) the preview
``T^p = N T`` gives a QP with ``2N`` variables and about ``4``-``6`` rows per
sample.  For each N the base scenario is copied with ``mpc.preview = N T`` and
``run.windows = windows``; its exact reference rollout (quadprog) is computed
and its recorded windows are replayed, in order, to every combination of a
solver set with the runner's own machinery (:func:`walkqp.bench.runner.replay` into
a :class:`walkqp.bench.runner.Journal` in a temporary folder), so the timing
discipline, worker isolation, repeats and warm/hot chains are those of a
normal benchmark run.

Short previews can make the closed loop unstable (the paper: HRP-2 needs at
least ``T^p = 0.7`` s, [7]): the reference rollout then ends with ``fall``
(the CoM leaves the support, possibly during the settling windows).  The
windows recorded before the fall are still benchmarked, the table says how
many there were and why the rollout ended, and nothing crashes.

Outputs (atomic, rewritten after every N so an interrupted study keeps the
finished horizons):

- ``scale.csv``: one row per (N, backend, variant, settings, formulation),
  columns :data:`SCALE_COLUMNS`: the median solve time and the median step
  (``window_build_s`` + solve: the controller's whole update);
- ``scale_windows.csv``: the runner's per-window rows with the N they belong to;
- ``scale_fits.csv`` (:func:`fit_slopes`): the power law
  ``t ~ exp(intercept) N^slope`` per combination, of the solve and of the step
  (column ``quantity``);
- ``scale_crossover.csv`` (:func:`crossover`): per settings profile, the
  horizon from which the best sparse-form step (a combination whose
  formulation is not ``condensed``, e.g. HPIPM's ``sparse``) beats walkqp's
  guess step, measured (the first N where it is lower) and fitted (where the
  two power laws cross), or that none occurs up to the largest N studied;
- ``scale_time.png`` (solve), ``scale_step.png`` (step, with the crossover)
  and ``scale_active.png``.

The formulation of a combination is its own (the solver set's
``formulations``, :class:`walkqp.bench.plan.Combination`); the runner's rows
carry it.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import NullLocator

from walkqp.bench.environment import pin_threads, write_environment
from walkqp.bench.files import atomic_write, write_csv
from walkqp.bench.journal import Journal
from walkqp.bench.plan import Combination, RunConfig, expand
from walkqp.bench.replay import replay
from walkqp.bench.rows import COLUMNS, SUMMARY_COLUMNS, summarize
from walkqp.bench.runner import reference_rollout
from walkqp.bench.solversets import SolverSet
from walkqp.mpc.scenario import Scenario
from walkqp.report.figures import backend_color, variant_marker, variant_style

__all__ = [
    "DEFAULT_NS",
    "SCALE_COLUMNS",
    "FIT_COLUMNS",
    "MIN_STABLE_PREVIEW_S",
    "horizon_scenario",
    "scale_point",
    "scale",
    "fit_slopes",
    "crossover",
    "formulation_of",
    "fig_scale_time",
    "fig_scale_step",
    "fig_scale_active",
    "main_scale",
]

DEFAULT_NS: tuple[int, ...] = (16, 25, 50, 75, 100, 150, 200, 300)
SCALE_COLUMNS = [
    "N", "n_vars", "n_ineq_mean", "backend", "variant", "settings", "formulation", "n_windows",
    "success_rate", "time_median_s", "step_median_s", "n_active_mean", "active_set_changes_mean",
    "reference_status",
]  # fmt: skip
FIT_COLUMNS = [
    "backend", "variant", "settings", "formulation", "quantity", "slope", "intercept", "n_points",
    "r2",
]  # fmt: skip
#: quantity of a fit -> its column in :data:`SCALE_COLUMNS`
QUANTITIES = {"solve": "time_median_s", "step": "step_median_s"}
CROSSOVER_COLUMNS = [
    "settings", "guess", "best_sparse", "N_max", "guess_step_at_N_max_s",
    "sparse_step_at_N_max_s", "measured_crossover_N", "fitted_crossover_N", "verdict",
]  # fmt: skip
CONDENSED = "condensed"
WINDOW_COLUMNS = ["N", *COLUMNS]
#: Shortest preview (s) the paper says the scheme needs to be stable on HRP-2.
MIN_STABLE_PREVIEW_S = 0.7


def horizon_scenario(base: Scenario, N: int, windows: int) -> Scenario:
    """The base scenario with constant sampling, ``preview = N T`` and ``windows`` windows.

    ``T = base.sampling.period``; the scheme is forced to ``constant`` (the
    other fields of the sampling are kept but unused), the name becomes
    ``<base>_N<N>``.  Pushes are kept (one past the recorded windows never
    happens).
    """
    if N < 1:
        raise ValueError(f"N must be a positive integer, got {N}")
    T = base.sampling.period
    return dataclasses.replace(
        base,
        name=f"{base.name}_N{N}",
        sampling=dataclasses.replace(base.sampling, scheme="constant"),
        mpc=dataclasses.replace(base.mpc, preview=N * T),
        run=dataclasses.replace(base.run, windows=int(windows)),
    )


def formulation_of(combo: Combination) -> str:
    """The formulation ``combo`` runs on (its own field; ``condensed`` by default)."""
    return str(getattr(combo, "formulation", None) or CONDENSED)


def _mean(s: pd.Series) -> float:
    v = pd.to_numeric(s, errors="coerce")
    return float(v.mean()) if v.notna().any() else math.nan


def scale_point(
    base: Scenario,
    N: int,
    combos: Sequence[Combination],
    cfg: RunConfig,
    windows: int = 40,
) -> tuple[pd.DataFrame, pd.DataFrame, str]:
    """Reference rollout and replay for one horizon.

    Returns
    -------
    summary : DataFrame
        One row per combination, columns :data:`SCALE_COLUMNS`.
    rows : DataFrame
        The runner's per-window rows, with an ``N`` column first.
    message : str
        Why the reference rollout ended early, or why the replay stopped
        (empty if both went through).
    """
    sc = horizon_scenario(base, N, windows)
    n_vars = 2 * N
    try:
        ro = reference_rollout(sc)
        status, message = ro.status, ro.message
        records = [w for w in ro.windows if w.x is not None and w.qp is not None]
    except Exception as exc:  # noqa: BLE001 - a broken horizon is a table row, not a crash
        ro, status, message, records = None, "error", f"{type(exc).__name__}: {exc}", []
    problems = (
        [f"the reference rollout ended early ({status}): {message}"] if status != "complete" else []
    )
    n_ineq = float(np.mean([w.qp.n_ineq for w in records])) if records else math.nan
    if records:
        n_vars = int(records[0].qp.n_vars)
    rows: list[dict] = []
    if ro is not None and records:
        with tempfile.TemporaryDirectory(prefix="walkqp-scale-") as tmp:
            journal = Journal(Path(tmp) / "rows.csv", resume=False)
            try:
                replay(sc, ro, combos, cfg, journal)
            except Exception as exc:  # noqa: BLE001 - e.g. a worker that cannot start: keep the rows so far
                problems.append(f"the replay stopped: {type(exc).__name__}: {exc}")
            finally:
                journal.close()
            rows = list(journal.rows)
    df = pd.DataFrame(rows, columns=COLUMNS)
    df.insert(0, "N", N)
    summary = summarize(df, cfg.time_limit) if len(df) else pd.DataFrame(columns=SUMMARY_COLUMNS)
    out = []
    for combo in combos:
        form = formulation_of(combo)

        def mine(t: pd.DataFrame, combo: Combination = combo, form: str = form) -> pd.Series:
            sel = (
                (t["backend"] == combo.backend)
                & (t["variant"] == combo.variant)
                & (t["settings"] == combo.settings)
            )
            return sel & (t["formulation"] == form) if "formulation" in t else sel

        g = df[mine(df)]
        s = summary[mine(summary)]
        ok = g[g["success"].astype(bool)] if len(g) else g
        out.append(
            {
                "N": N,
                "n_vars": n_vars,
                "n_ineq_mean": n_ineq,
                "backend": combo.backend,
                "variant": combo.variant,
                "settings": combo.settings,
                "formulation": form,
                "n_windows": len(g),
                "success_rate": float(s["success_rate"].iloc[0]) if len(s) else math.nan,
                "time_median_s": float(s["time_median_s"].iloc[0]) if len(s) else math.nan,
                "step_median_s": float(s["step_median_s"].iloc[0]) if len(s) else math.nan,
                "n_active_mean": _mean(ok["n_active"]) if len(ok) else math.nan,
                "active_set_changes_mean": _mean(ok["active_set_changes"]) if len(ok) else math.nan,
                "reference_status": status,
            }
        )
    return pd.DataFrame(out, columns=SCALE_COLUMNS), df[WINDOW_COLUMNS], "; ".join(problems)


def scale(
    base: Scenario,
    Ns: Sequence[int],
    solver_set: SolverSet,
    cfg: RunConfig,
    out: Path,
    windows: int = 40,
) -> pd.DataFrame:
    """The horizon study: one row per (N, backend, variant, settings).

    For each N (in the given order) see :func:`scale_point`; ``scale.csv`` and
    ``scale_windows.csv`` are (re)written in ``out`` after every N.  Notes
    (skipped backends, reference rollouts that ended early) are printed to
    stderr.

    Parameters
    ----------
    base : Scenario
        Usually ``nominal``; its sampling period is T.
    Ns : sequence of int
        Horizons (numbers of samples).
    solver_set : SolverSet
    cfg : RunConfig
        Settings profiles, repeats, budget, time limit, progress, isolation.
    out : Path
        Folder of the two tables.
    windows : int
        Recorded windows per horizon.

    Returns
    -------
    DataFrame
        Columns :data:`SCALE_COLUMNS`.
    """
    out = Path(out)
    combos, notes = expand(solver_set, cfg.settings)
    for n in notes:
        print(f"note: {n}", file=sys.stderr)
    tables: list[pd.DataFrame] = []
    window_tables: list[pd.DataFrame] = []
    for N in Ns:
        table, rows, message = scale_point(base, int(N), combos, cfg, windows)
        if message:
            print(
                f"note: N = {N} (preview {N * base.sampling.period:.2f} s): {message}",
                file=sys.stderr,
            )
        tables.append(table)
        window_tables.append(rows)
        write_csv(out / "scale.csv", pd.concat(tables, ignore_index=True))
        write_csv(out / "scale_windows.csv", pd.concat(window_tables, ignore_index=True))
    if not tables:
        empty = pd.DataFrame(columns=SCALE_COLUMNS)
        write_csv(out / "scale.csv", empty)
        return empty
    return pd.concat(tables, ignore_index=True)


def fit_slopes(
    df: pd.DataFrame,
    min_success_rate: float = 1.0,
    complete_only: bool = True,
    quantities: Sequence[str] = tuple(QUANTITIES),
) -> pd.DataFrame:
    """Least-squares power law ``log t = intercept + slope log N`` per combination and quantity.

    The quantities (:data:`QUANTITIES`) are the median solve time
    (``solve``: ``time_median_s``) and the median step (``step``:
    ``step_median_s``, window build + solve); a quantity whose column is
    missing is not fitted.  A combination is (backend, variant, settings,
    formulation); a table without ``formulation`` is all ``condensed``.

    A point enters the fit of its (backend, variant, settings) when it is
    successful: ``success_rate >= min_success_rate`` (every replayed window
    solved, by default), ``time_median_s`` finite and positive, and, with
    ``complete_only``, its reference rollout completed (``reference_status ==
    "complete"`` when the column exists): the windows of a walk that falls are
    not the same problem (the CoM diverges and the active sets grow); a
    missing status counts as complete.  The fit
    is ``numpy.polyfit(log N, log t, 1)``; with fewer than two distinct N the
    slope, intercept and r2 are NaN.

    Parameters
    ----------
    df : DataFrame
        The :func:`scale` table (needs N, backend, variant, settings,
        success_rate and the quantities' columns; formulation and
        reference_status optional).
    min_success_rate : float
    complete_only : bool
    quantities : the names of :data:`QUANTITIES` to fit.

    Returns
    -------
    DataFrame
        Columns :data:`FIT_COLUMNS`; ``r2`` is the coefficient of
        determination in log space (1.0 for a perfect power law).
    """
    rows = []
    if df.empty:
        return pd.DataFrame(columns=FIT_COLUMNS)
    if "formulation" not in df:
        df = df.assign(formulation=CONDENSED)
    keys = ["backend", "variant", "settings", "formulation"]
    for (b, v, s, form), g in df.groupby(keys, sort=False):
        for quantity in quantities:
            if QUANTITIES[quantity] in g:
                rows.append(_fit(g, QUANTITIES[quantity], min_success_rate, complete_only))
                rows[-1].update(backend=b, variant=v, settings=s, formulation=form)
                rows[-1]["quantity"] = quantity
    return pd.DataFrame(rows, columns=FIT_COLUMNS)


def _fit(g: pd.DataFrame, column: str, min_success_rate: float, complete_only: bool) -> dict:
    """slope, intercept, n_points, r2 of one combination's ``column`` against N."""
    t = pd.to_numeric(g[column], errors="coerce").to_numpy(float)
    N = pd.to_numeric(g["N"], errors="coerce").to_numpy(float)
    sr = pd.to_numeric(g["success_rate"], errors="coerce").to_numpy(float)
    ok = np.isfinite(t) & (t > 0) & np.isfinite(N) & (N > 0) & (sr >= min_success_rate)
    if complete_only:
        ok &= _complete(g)
    x, y = np.log(N[ok]), np.log(t[ok])
    slope = intercept = r2 = math.nan
    if len(np.unique(x)) >= 2:
        slope, intercept = (float(c) for c in np.polyfit(x, y, 1))
        resid = y - (intercept + slope * x)
        ss_tot = float(np.sum((y - y.mean()) ** 2))
        r2 = 1.0 - float(np.sum(resid**2)) / ss_tot if ss_tot > 0 else 1.0
    return {"slope": slope, "intercept": intercept, "n_points": int(ok.sum()), "r2": r2}


def _valid(g: pd.DataFrame, column: str) -> pd.Series:
    """``column`` indexed by N on the points that enter a fit (successful, complete, > 0)."""
    t = pd.to_numeric(g[column], errors="coerce")
    sr = pd.to_numeric(g["success_rate"], errors="coerce")
    ok = t.notna() & (t > 0) & (sr >= 1.0) & _complete(g)
    return pd.Series(t[ok].to_numpy(float), index=g["N"][ok].to_numpy(int)).sort_index()


def crossover(
    df: pd.DataFrame, fits: pd.DataFrame, guess: tuple[str, str] = ("walkqp", "guess")
) -> pd.DataFrame:
    """Per settings profile: from which N the best sparse-form step beats walkqp's guess step.

    The sparse-form entries are the combinations whose formulation is not
    ``condensed``.  The best one is the entry with the lowest median step at
    ``N_max``, the largest N where it and the guess both have a valid point
    (every window solved, the reference walk complete).  The measured
    crossover is the smallest N with both points valid where the sparse step
    is below the guess step; the fitted one is where their step power laws
    (:func:`fit_slopes`, quantity ``step``) cross,
    ``N* = exp((c_g - c_s) / (s_s - s_g))``, when the sparse step grows more
    slowly (``s_s < s_g``), else none.  ``verdict`` says it in words: a
    crossover at N, or none up to ``N_max`` (with the fitted N* beyond it as
    an extrapolation, if any).

    Returns
    -------
    DataFrame
        Columns :data:`CROSSOVER_COLUMNS`, one row per settings profile.
    """
    rows = []
    if df.empty:
        return pd.DataFrame(columns=CROSSOVER_COLUMNS)
    if "formulation" not in df:
        df = df.assign(formulation=CONDENSED)
    if "formulation" not in fits:
        fits = fits.assign(formulation=CONDENSED)
    for prof, sub in df.groupby("settings", sort=False):
        gsel = (sub["backend"] == guess[0]) & (sub["variant"] == guess[1])
        g = _valid(sub[gsel & (sub["formulation"] == CONDENSED)], "step_median_s")
        name = f"{guess[0]}/{guess[1]}"
        row: dict = {c: math.nan for c in CROSSOVER_COLUMNS}
        row.update(settings=prof, guess=name, best_sparse="", verdict="")
        best = None
        for (b, v, form), e in sub[sub["formulation"] != CONDENSED].groupby(
            ["backend", "variant", "formulation"], sort=False
        ):
            sp = _valid(e, "step_median_s")
            common = sp.index.intersection(g.index)
            if not len(common):
                continue
            n_max = int(common.max())
            if best is None or (n_max, -sp[n_max]) > (best[1], -best[2][best[1]]):
                best = ((b, v, form), n_max, sp)
        if g.empty:
            row["verdict"] = f"no valid {name} point"
        elif best is None:
            row["verdict"] = "no sparse-form entry with a valid point at a horizon of the guess"
        else:
            (b, v, form), n_max, sp = best
            row.update(best_sparse=_entry_label(b, v, form), N_max=n_max)
            row["guess_step_at_N_max_s"] = float(g[n_max])
            row["sparse_step_at_N_max_s"] = float(sp[n_max])
            common = sp.index.intersection(g.index)
            below = [int(n) for n in common if sp[n] < g[n]]
            if below:
                row["measured_crossover_N"] = min(below)
            fg = _fit_row(fits, guess[0], guess[1], prof, CONDENSED)
            fs = _fit_row(fits, b, v, prof, form)
            if fg is not None and fs is not None and fs["slope"] < fg["slope"]:
                row["fitted_crossover_N"] = math.exp(
                    (fg["intercept"] - fs["intercept"]) / (fs["slope"] - fg["slope"])
                )
            fitted = row["fitted_crossover_N"]
            if below:
                row["verdict"] = (
                    f"{row['best_sparse']} steps faster than {name} from N = {min(below)}"
                )
            else:
                row["verdict"] = f"no crossover up to N = {n_max}: {name} steps faster"
                if math.isfinite(fitted):
                    row["verdict"] += f" (the fitted power laws would cross at N = {fitted:.0f})"
                else:
                    row["verdict"] += " (the fitted sparse step does not grow more slowly)"
        rows.append(row)
    return pd.DataFrame(rows, columns=CROSSOVER_COLUMNS)


def _fit_row(fits: pd.DataFrame, b: str, v: str, prof: str, form: str) -> pd.Series | None:
    sel = (
        (fits["backend"] == b)
        & (fits["variant"] == v)
        & (fits["settings"] == prof)
        & (fits["formulation"] == form)
        & (fits.get("quantity", "solve") == "step")
    )
    f = fits[sel]
    if not len(f) or not math.isfinite(float(f["slope"].iloc[0])):
        return None
    return f.iloc[0]


# ------------------------------------------------------------------ figures


def _figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), dpi=120, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: str | Path) -> Path:
    return atomic_write(Path(path), lambda p: fig.savefig(p, format="png", dpi=120))


def _n_axis(ax, Ns: np.ndarray) -> None:
    """Log x axis with a plain tick at every N of the study."""
    ax.set_xscale("log")
    Ns = np.unique(np.asarray(Ns, dtype=float))
    if len(Ns):
        ax.set_xticks(Ns, [f"{n:g}" for n in Ns])
        ax.xaxis.set_minor_locator(NullLocator())


def _complete(g: pd.DataFrame) -> np.ndarray:
    """Rows whose reference rollout completed (all of them without the column)."""
    if "reference_status" not in g:
        return np.ones(len(g), dtype=bool)
    return (g["reference_status"].fillna("complete") == "complete").to_numpy()


def _label(b: str, v: str, s: str, several_settings: bool) -> str:
    return f"{b}/{v}" + (f" [{s}]" if several_settings else "")


#: markers of the non-condensed forms (the condensed one keeps its variant's marker);
#: the line style is the variant's, the colour the backend's
_FORM_MARKER = {"sparse": "v", "partial": "P"}


def _entry_label(b: str, v: str, form: str) -> str:
    return f"{b}/{v}" + ("" if form == CONDENSED else f" ({form})")


def fig_scale_time(
    df: pd.DataFrame,
    fits: pd.DataFrame,
    path: str | Path,
    quantity: str = "solve",
    cross: pd.DataFrame | None = None,
) -> Path:
    """Log-log median time against N per backend/variant/formulation, fitted power laws.

    ``quantity`` is ``solve`` (the QP solve) or ``step`` (window build +
    solve); one panel per settings profile; points that did not enter the fit
    (failed windows) are drawn hollow; the slopes are in the legend, and a
    :func:`crossover` table draws its measured crossover as a vertical line.
    """
    column = QUANTITIES[quantity]
    if "formulation" not in df:
        df = df.assign(formulation=CONDENSED)
    if "formulation" not in fits:
        fits = fits.assign(formulation=CONDENSED)
    if "quantity" not in fits:
        fits = fits.assign(quantity="solve")
    profiles = list(dict.fromkeys(df["settings"])) if len(df) else ["(no data)"]
    fig = _figure(6.0 * len(profiles) + 2.5, 4.8)
    axes = np.atleast_1d(fig.subplots(1, len(profiles), sharey=True, squeeze=False)[0])
    for ax, prof in zip(axes, profiles, strict=True):
        sub = df[df["settings"] == prof] if len(df) else df
        for (b, v, form), g in sub.groupby(["backend", "variant", "formulation"], sort=False):
            g = g.sort_values("N")
            if column not in g:
                continue
            t = pd.to_numeric(g[column], errors="coerce").to_numpy(float)
            N = g["N"].to_numpy(float)
            good = np.isfinite(t) & (t > 0)
            if not good.any():
                continue
            full = good & (pd.to_numeric(g["success_rate"], errors="coerce").to_numpy(float) >= 1.0)
            full &= _complete(g)
            f = fits[
                (fits["backend"] == b)
                & (fits["variant"] == v)
                & (fits["settings"] == prof)
                & (fits["formulation"] == form)
                & (fits["quantity"] == quantity)
            ]
            slope = float(f["slope"].iloc[0]) if len(f) else math.nan
            colour = backend_color(b)
            name = _entry_label(b, v, form)
            label = f"{name}: slope {slope:.2f}" if math.isfinite(slope) else f"{name}: no fit"
            marker = _FORM_MARKER.get(form.split(":")[0], variant_marker(v))
            ax.plot(N[good], t[good] * 1e3, ls="none", marker=marker, color=colour, mfc="none",
                    ms=5)  # fmt: skip
            ax.plot(N[full], t[full] * 1e3, ls="none", marker=marker, color=colour, ms=5,
                    label=label)  # fmt: skip
            if math.isfinite(slope):
                xs = np.geomspace(N[good].min(), N[good].max(), 50)
                ax.plot(
                    xs,
                    np.exp(float(f["intercept"].iloc[0])) * xs**slope * 1e3,
                    ls=variant_style(v),
                    color=colour,
                    lw=1.0,
                )
        if cross is not None and len(cross):
            c = cross[cross["settings"] == prof]
            if len(c) and math.isfinite(float(c["measured_crossover_N"].iloc[0])):
                n_c = float(c["measured_crossover_N"].iloc[0])
                ax.axvline(n_c, color="0.3", lw=0.8, ls=":", label=f"crossover N = {n_c:g}")
        _n_axis(ax, df["N"] if len(df) else [])
        ax.set_yscale("log")
        ax.set_xlabel("N (samples in the preview, 2N jerks)")
        what = "QP solve" if quantity == "solve" else "step (window build + solve)"
        ax.set_title(f"median {what} per window [{prof}]; hollow: not fitted", fontsize=9)
        ax.grid(True, which="both", lw=0.3, alpha=0.5)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7, frameon=False, loc="upper left")
    axes[0].set_ylabel("time (ms)")
    return _save(fig, path)


def fig_scale_step(
    df: pd.DataFrame, fits: pd.DataFrame, cross: pd.DataFrame, path: str | Path
) -> Path:
    """:func:`fig_scale_time` of the step, with the crossover of :func:`crossover`."""
    return fig_scale_time(df, fits, path, quantity="step", cross=cross)


def fig_scale_active(df: pd.DataFrame, path: str | Path) -> Path:
    """Mean number of active constraints and mean active-set changes against N.

    Horizons whose reference walk did not complete are hollow markers off the lines.
    """
    fig = _figure(11.0, 4.4)
    axes = fig.subplots(1, 2, sharex=True)
    several = len(set(df["settings"])) > 1 if len(df) else False
    for ax, col, title in zip(
        axes,
        ("n_active_mean", "active_set_changes_mean"),
        ("active constraints at the solution", "active-set changes per window"),
        strict=True,
    ):
        for (b, v, s), g in df.groupby(["backend", "variant", "settings"], sort=False):
            g = g.sort_values("N")
            y = pd.to_numeric(g[col], errors="coerce").to_numpy(float)
            N = g["N"].to_numpy(float)
            ok = np.isfinite(y)
            if not ok.any():
                continue
            done = ok & _complete(g)
            ax.plot(
                N[ok & ~done],
                y[ok & ~done],
                ls="none",
                marker=variant_marker(v),
                mfc="none",
                color=backend_color(b),
                ms=4,
            )
            ax.plot(
                N[done],
                y[done],
                ls=variant_style(v),
                marker=variant_marker(v),
                color=backend_color(b),
                ms=4,
                lw=1.0,
                label=_label(b, v, s, several),
            )
        _n_axis(ax, df["N"] if len(df) else [])
        ax.set_xlabel("N")
        ax.set_title(f"mean {title}")
        ax.grid(True, which="both", lw=0.3, alpha=0.5)
    handles, labels = axes[0].get_legend_handles_labels()
    h2, l2 = axes[1].get_legend_handles_labels()
    for h, lab in zip(h2, l2, strict=True):
        if lab not in labels:
            handles.append(h)
            labels.append(lab)
    if handles:
        axes[1].legend(
            handles, labels, fontsize=7, frameon=False, loc="upper left", bbox_to_anchor=(1.01, 1.0)
        )
    return _save(fig, path)


# ------------------------------------------------------------------ command


def main_scale(
    Ns: Sequence[int] = DEFAULT_NS,
    solver_set_name: str = "quick",
    settings: Sequence[str] | None = None,
    repeat: int = 5,
    out: str | Path = "results",
    windows: int = 40,
    *,
    scenario: str = "nominal",
    progress: bool | None = None,
) -> int:
    """``walkqp-bench scale``: the whole horizon study into ``<out>/scale/``.

    Pins BLAS/OpenMP to one thread, runs :func:`scale` on ``scenario``, fits
    the slopes, writes ``scale.csv``, ``scale_windows.csv``,
    ``scale_fits.csv``, ``environment.json``, ``scale_time.png`` and
    ``scale_active.png``, and prints the slopes.

    Returns
    -------
    int
        0 everything ran and every replayed window was solved; 1 the study
        finished but a backend failed on some window, or a reference rollout
        with a preview of at least :data:`MIN_STABLE_PREVIEW_S` ended early
        (shorter previews falling is the expected instability and only a
        note); 2 bad input (unknown scenario, solver set, settings profile, N).
    """
    from walkqp.bench.solversets import PROFILES, SolverSetError, load_solver_set
    from walkqp.mpc.scenario import ScenarioError, load_scenario

    try:
        base = load_scenario(scenario)
        sset = load_solver_set(solver_set_name)
    except (ScenarioError, SolverSetError) as exc:
        print(f"walkqp-bench scale: {exc}", file=sys.stderr)
        return 2
    profiles = list(settings) if settings else list(sset.settings)
    bad = [s for s in profiles if s not in PROFILES]
    Ns = [int(n) for n in Ns]
    if bad or not Ns or min(Ns) < 1 or repeat < 1 or windows < 1:
        what = (
            f"unknown settings profile {bad[0]!r} (valid: {', '.join(PROFILES)})"
            if bad
            else "N, repeat and windows must be positive"
        )
        print(f"walkqp-bench scale: {what}", file=sys.stderr)
        return 2
    profiles.sort(key=PROFILES.index)
    cfg = RunConfig(
        settings=tuple(profiles),
        repeat=repeat,
        progress=sys.stderr.isatty() if progress is None else progress,
    )
    try:
        expand(sset, profiles)
    except (KeyError, ValueError) as exc:
        print(f"walkqp-bench scale: {exc.args[0] if exc.args else exc}", file=sys.stderr)
        return 2
    folder = Path(out) / "scale"
    folder.mkdir(parents=True, exist_ok=True)
    pins = pin_threads()
    try:
        write_environment(folder, cfg, sset)
        df = scale(base, Ns, sset, cfg, folder, windows)
    finally:
        if hasattr(pins, "unregister"):
            pins.unregister()
    fits = fit_slopes(df)
    write_csv(folder / "scale_fits.csv", fits)
    cross = crossover(df, fits)
    write_csv(folder / "scale_crossover.csv", cross)
    fig_scale_time(df, fits, folder / "scale_time.png")
    fig_scale_step(df, fits, cross, folder / "scale_step.png")
    fig_scale_active(df, folder / "scale_active.png")
    print(
        f"\nhorizon study on {base.name}, N = {', '.join(map(str, Ns))}, {windows} windows each -> {folder}"
    )
    ref = (
        df.drop_duplicates("N")[["N", "n_vars", "n_ineq_mean", "reference_status"]]
        if len(df)
        else df
    )
    for _, r in ref.iterrows():
        m = r["n_ineq_mean"]
        ineq = f"{m:.0f} inequalities" if math.isfinite(m) else "no windows"
        print(
            f"  N = {int(r['N']):4d}: {int(r['n_vars'])} variables, {ineq}, reference {r['reference_status']}"
        )
    print("  slope of log(median time) against log(N) (horizons whose reference walk completed):")
    for _, f in fits.iterrows():
        slope = f"{f['slope']:.2f}" if math.isfinite(f["slope"]) else "  nan"
        name = _entry_label(f["backend"], f["variant"], f["formulation"])
        print(
            f"    {name:<28} {f['settings']:<14} {f['quantity']:<5} slope {slope}  (r2 {f['r2']:.3f}, {int(f['n_points'])} points)"
        )
    print("  crossover of the best sparse-form step and the guess step:")
    for _, c in cross.iterrows():
        print(f"    [{c['settings']}] {c['verdict']}")
    code = 0
    if len(df) and (pd.to_numeric(df["success_rate"], errors="coerce").fillna(1.0) < 1.0).any():
        code = 1
    long_enough = (
        df["N"] * base.sampling.period >= MIN_STABLE_PREVIEW_S - 1e-9
        if len(df)
        else pd.Series(dtype=bool)
    )
    if len(df) and (df.loc[long_enough, "reference_status"] != "complete").any():
        code = 1
    return code
