"""Tables, figures and the markdown report of a sweep (rows of :mod:`walkqp.studies.sweep_run`).

What is drawn depends on the axes:

- push-recovery map (axes ``P.angle_deg`` and ``P.norm`` of a push velocity):
  per (backend, budget) a polar figure of the *largest recovered push* per
  direction: the largest magnitude m such that the rollout completed for
  every swept magnitude <= m in that direction (0 when the smallest already
  fell), one curve per variant and value of the other axes (e.g. the gait
  instant of the push); with an axis ``mpc.footsteps`` (fixed plan against
  automatic footstep placement) the panels are also split by it, side by
  side, and a table states per direction the largest push recovered with
  free footsteps against the fixed plan;
- gains study (axes ``mpc.alpha`` and ``mpc.beta``): for ``walkqp``, the share
  of windows where the cold start's active-set changes equal the number of
  active constraints m^a (the paper's Fig. 4 statement), the guess hit rate
  and the mean m^a over the grid;
- horizon study (axis ``mpc.preview``, optionally ``sampling.period``):
  median time, iterations and guess hit rate against N.

Times are compared only between rows with the same ``env_id`` (one host and
software environment); the report says so and lists the environments.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from walkqp.bench.files import atomic_write, write_csv, write_text
from walkqp.studies.sweep import ROW_COLUMNS, SweepSpec

TIME_NOTE = (
    "Times are compared only between rows of the same host and environment (same `env_id`): "
    "a sweep spread over several machines mixes their speeds, and even one shared machine drifts, "
    "so read times as ratios within one environment."
)


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    return atomic_write(path, lambda p: fig.savefig(p, format="png", dpi=110, bbox_inches="tight"))


def polar_axes(spec: SweepSpec | None, table: pd.DataFrame) -> tuple[str, str] | None:
    """The (angle, norm) axis columns of a push-recovery sweep, or None."""
    cols = [a.key for a in spec.axes] if spec is not None else list(table.columns)
    for c in cols:
        if c.endswith(".angle_deg"):
            norm = c[: -len("angle_deg")] + "norm"
            if norm in cols:
                return c, norm
    return None


def recovery_boundary(
    table: pd.DataFrame, angle: str, norm: str, by: Sequence[str]
) -> pd.DataFrame:
    """Largest recovered push per direction and group.

    For each group (``by`` columns) and direction, the magnitudes are sorted;
    the boundary is the largest magnitude m with ``recovered`` for every
    swept magnitude <= m (0.0 if the smallest was not recovered).  Also the
    largest recovered magnitude at all (``max_recovered``), which exceeds the
    boundary when recovery is not monotone in the magnitude.
    """
    rows = []
    keys = [*by, angle]
    for key, g in table.groupby(keys, sort=True, dropna=False):
        g = g.sort_values(norm)
        rec = g["recovered"].astype(bool).to_numpy()
        mags = g[norm].to_numpy(float)
        k = int(np.argmin(rec)) if not rec.all() else len(rec)
        rows.append(
            dict(zip(keys, key if isinstance(key, tuple) else (key,), strict=True))
            | {
                "largest_recovered": float(mags[k - 1]) if k > 0 else 0.0,
                "max_recovered": float(mags[rec].max()) if rec.any() else 0.0,
                "n_magnitudes": int(len(g)),
                "n_max": float(mags.max()),
            }
        )
    return pd.DataFrame(rows)


#: an axis whose values get their own panels of the push map (side by side)
FOOTSTEPS = "mpc.footsteps"


def fig_push_map(bound: pd.DataFrame, angle: str, others: Sequence[str], path: Path) -> Path:
    """Polar push-recovery map: one panel per (backend, budget[, footsteps]), a curve per
    variant/settings and other-axis value."""
    split = [k for k in others if k == FOOTSTEPS]
    others = [k for k in others if k not in split]
    panels = list(bound.groupby(["backend", "budget", *split], sort=True))
    n = len(panels)
    cols = min(4 if split else 3, n)
    rows = math.ceil(n / cols)
    fig = Figure(figsize=(4.2 * cols, 4.2 * rows + 0.9))
    styles = ["-", "--", ":", "-."]
    colors = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown"]
    rmax = (
        float(bound["n_max"].max()) if "n_max" in bound else float(bound["largest_recovered"].max())
    )
    other_vals = list(dict.fromkeys(map(tuple, bound[list(others)].to_numpy()))) if others else [()]
    handles: dict[str, Any] = {}
    for i, (key, g) in enumerate(panels):
        backend, budget = key[0], key[1]
        ax = fig.add_subplot(rows, cols, i + 1, projection="polar")
        variants = list(dict.fromkeys(g["variant"] + "/" + g["settings"]))
        for vi, v in enumerate(variants):
            for oi, ov in enumerate(other_vals):
                m = g["variant"] + "/" + g["settings"] == v
                for k, val in zip(others, ov, strict=True):
                    m &= g[k] == val
                h = g[m].sort_values(angle)
                if not len(h):
                    continue
                th = np.radians(h[angle].to_numpy(float))
                r = h["largest_recovered"].to_numpy(float)
                th, r = np.append(th, th[0]), np.append(r, r[0])
                other = ", ".join(
                    f"{k.split('.')[-1]} {x}" for k, x in zip(others, ov, strict=True)
                )
                label = f"{v}" + (f", {other}" if other else "")
                (line,) = ax.plot(
                    th,
                    r,
                    ls=styles[vi % len(styles)],
                    color=colors[oi % len(colors)],
                    marker="o",
                    ms=3,
                )
                handles.setdefault(label, line)
        ax.set_rlim(0, rmax * 1.05 if rmax > 0 else 1.0)
        extra = f", {key[2]} footsteps" if split else ""
        ax.set_title(f"{backend}, budget {budget}{extra}", fontsize=9)
        ax.tick_params(labelsize=7)
    fig.legend(
        list(handles.values()),
        list(handles),
        loc="lower center",
        ncol=min(4, len(handles)),
        fontsize=7,
    )
    fig.suptitle(
        "Largest recovered push (m/s) per direction (0 deg = forward, 90 deg = left)", fontsize=10
    )
    fig.subplots_adjust(bottom=0.9 / (4.2 * rows + 0.9) + 0.08)
    return _save(fig, path)


def fig_gains(g: pd.DataFrame, path: Path) -> Path:
    """Heat maps over (alpha, beta): cold changes = m^a share, guess hit rate, mean m^a."""
    panels = [
        ("cold", "changes_equal_active_rate", "walkqp cold: share of windows\nchanges = m^a"),
        ("guess", "guess_hit_rate", "walkqp guess: share of windows\nwith no active-set change"),
        ("cold", "n_active_mean", "mean active constraints m^a"),
    ]
    fig = Figure(figsize=(13, 3.8))
    for i, (variant, col, title) in enumerate(panels):
        ax = fig.add_subplot(1, 3, i + 1)
        h = g[g["variant"] == variant]
        if not len(h):
            ax.set_title(title + "\n(no rows)", fontsize=9)
            continue
        pv = h.pivot_table(index="mpc.beta", columns="mpc.alpha", values=col, aggfunc="mean")
        im = ax.imshow(pv.to_numpy(float), origin="lower", aspect="auto", cmap="viridis")
        ax.set_xticks(range(len(pv.columns)), [f"{v:g}" for v in pv.columns], fontsize=7)
        ax.set_yticks(range(len(pv.index)), [f"{v:g}" for v in pv.index], fontsize=7)
        ax.set_xlabel("alpha (CoM velocity weight)")
        ax.set_ylabel("beta (CoM position-reference weight)")
        ax.set_title(title, fontsize=9)
        for (yi, xi), val in np.ndenumerate(pv.to_numpy(float)):
            if val == val:
                ax.text(
                    xi,
                    yi,
                    f"{val:.2f}" if col != "n_active_mean" else f"{val:.1f}",
                    ha="center",
                    va="center",
                    fontsize=6,
                    color="w",
                )
        fig.colorbar(im, ax=ax, shrink=0.8)
    return _save(fig, path)


def fig_horizon(t: pd.DataFrame, path: Path) -> Path:
    """Median time, iterations and guess hit rate against N per (backend, variant, settings, period)."""
    fig = Figure(figsize=(13, 3.8))
    axes = [fig.add_subplot(1, 3, i + 1) for i in range(3)]
    per = "sampling.period" if "sampling.period" in t.columns else None
    from walkqp.report.figures import backend_color, variant_marker, variant_style

    periods = sorted(t[per].unique()) if per else [None]
    fills = ["full", "none", "left", "bottom"]
    if "formulation" not in t.columns:
        t = t.assign(formulation="condensed")
    keys = ["backend", "variant", "settings", *([per] if per else []), "formulation"]
    for key, g in t.groupby(keys, sort=True):
        g = g.sort_values("N")
        b, v, form = key[0], key[1], key[-1]
        lab = f"{b}/{v}" + ("" if form == "condensed" else f" ({form})")
        lab += f" T={key[3]:g}" if per else ""
        fill = fills[periods.index(key[3]) % len(fills)] if per else "full"
        for ax, col in zip(
            axes, ("time_median_s", "iterations_mean", "guess_hit_rate"), strict=True
        ):
            ax.plot(
                g["N"],
                g[col],
                color=backend_color(b),
                ls=variant_style(v),
                marker=variant_marker(v),
                fillstyle=fill,
                ms=4,
                label=lab,
            )
    for ax, yl in zip(
        axes,
        ("median solve time (s)", "mean iterations", "share of windows with no change"),
        strict=True,
    ):
        ax.set_xlabel("N (samples in the preview)")
        ax.set_ylabel(yl)
        ax.set_xscale("log")
    axes[0].set_yscale("log")
    axes[1].set_yscale("log")
    axes[2].legend(fontsize=6, loc="center left", bbox_to_anchor=(1.02, 0.5))
    fig.suptitle(
        "Against N: one colour per backend, line and marker per variant, fill per sampling period",
        fontsize=9,
    )
    return _save(fig, path)


def footsteps_comparison(bound: pd.DataFrame, angle: str, others: Sequence[str]) -> list[str]:
    """Report lines: per direction, the largest push recovered with free footsteps and with
    the fixed plan (``mpc.footsteps`` axis), their difference, and where free steps help."""
    rest = [k for k in others if k != FOOTSTEPS]
    keys = ["backend", "variant", "settings", "budget", *rest, angle]
    wide = bound.pivot_table(
        index=keys, columns=FOOTSTEPS, values="largest_recovered", aggfunc="min"
    ).reset_index()
    if not {"fixed", "free"} <= set(wide.columns):
        return []
    wide["free_minus_fixed"] = wide["free"] - wide["fixed"]
    better = wide[wide["free_minus_fixed"] > 0]
    worse = wide[wide["free_minus_fixed"] < 0]
    per_dir = (
        wide.groupby(angle, sort=True)
        .agg(
            fixed=("fixed", "min"),
            free=("free", "min"),
            mean_gain=("free_minus_fixed", "mean"),
        )
        .reset_index()
    )
    return [
        "## Free footsteps against the fixed plan",
        "",
        "Largest recovered push (m/s) per direction with automatic footstep placement (`free`) "
        "and with the predefined plan (`fixed`), same directions, magnitudes and instants; "
        f"`free_minus_fixed` > 0 where free footsteps recover more. Free steps recover more in "
        f"{len(better)} of {len(wide)} (group, direction) pairs, less in {len(worse)}.",
        "",
        "Per direction (the worst group of each, and the mean gain over groups):",
        "",
        _md(per_dir),
        "",
        _md(wide),
        "",
    ]


def _md(df: pd.DataFrame, floatfmt: str = ".3g") -> str:
    if df.empty:
        return "(no rows)\n"
    cols = list(df.columns)
    lines = ["| " + " | ".join(map(str, cols)) + " |", "|" + "---|" * len(cols)]
    for _, r in df.iterrows():
        cells = []
        for c in cols:
            v = r[c]
            cells.append(format(v, floatfmt) if isinstance(v, float) else str(v))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_report(folder: Path, table: pd.DataFrame, spec: SweepSpec | None = None) -> list[Path]:
    """``rows.csv``, ``report.md`` and the figures that the sweep's axes call for."""
    folder = Path(folder)
    paths: list[Path] = []
    if table.empty:
        paths.append(write_text(folder / "report.md", "# Sweep\n\nNo finished task.\n"))
        return paths
    paths.append(write_csv(folder / "rows.csv", table))
    if spec is not None:
        axis_keys = [a.key for a in spec.axes]
    else:  # rebuilt from the rows alone: the axis columns are those that are not row columns
        axis_keys = [c for c in table.columns if c not in ROW_COLUMNS]
    name = spec.name if spec is not None else folder.name
    lines = [f"# Sweep `{name}`", ""]
    if spec is not None and spec.description:
        lines += [spec.description, ""]
    n_tasks = table["task_id"].nunique()
    lines += [
        f"{len(table)} rows (one per cell, backend, variant, settings, budget) from {n_tasks} tasks; "
        f"mode {table['mode'].iloc[0]}; axes: {', '.join(f'`{k}`' for k in axis_keys) or '(none)'}; "
        f"budgets: {', '.join(sorted(table['budget'].unique()))}.",
        "",
        "## Environments",
        "",
        TIME_NOTE,
        "",
    ]
    envs = (
        table.groupby(["env_id", "host", "cpu", "cores", "python", "numpy"], sort=True)
        .size()
        .reset_index(name="rows")
    )
    lines += [_md(envs), ""]
    bad = table[table["backend_failed"]]
    lines += [
        "## Backend failures",
        "",
        "A rollout that ends in `fall` or `infeasible` after a push is data (the push was not recovered); "
        "a backend failure is a closed loop ended by `solver_error`, or a replayed window not solved.",
        "",
        f"{len(bad)} rows with a backend failure." if len(bad) else "None.",
        "",
    ]
    if len(bad):
        lines += [
            _md(
                bad[
                    [
                        *axis_keys,
                        "backend",
                        "variant",
                        "settings",
                        "budget",
                        "status",
                        "failure_reason",
                    ]
                ].head(20)
            ),
            "",
        ]

    pol = polar_axes(spec, table)
    if pol is not None:
        angle, norm = pol
        others = [k for k in axis_keys if k not in pol]
        bound = recovery_boundary(
            table, angle, norm, ["backend", "variant", "settings", "budget", *others]
        )
        paths.append(write_csv(folder / "push_recovery.csv", bound))
        paths.append(fig_push_map(bound, angle, others, folder / "push_recovery.png"))
        summary = (
            bound.groupby(["backend", "variant", "settings", "budget", *others], sort=True)
            .agg(
                min_boundary=("largest_recovered", "min"),
                mean_boundary=("largest_recovered", "mean"),
            )
            .reset_index()
        )
        lines += [
            "## Push-recovery map",
            "",
            f"Largest recovered push per direction (`{norm}`, m/s, for each `{angle}`): the largest swept "
            "magnitude such that the closed loop completed for it and every smaller one. "
            "Table `push_recovery.csv`, figure `push_recovery.png`.",
            "",
            "![push recovery](push_recovery.png)",
            "",
            _md(summary),
            "",
        ]
        wide = bound[(bound["variant"] == bound["variant"].iloc[0])].pivot_table(
            index=["backend", "budget", *others],
            columns=angle,
            values="largest_recovered",
            aggfunc="min",
        )
        lines += [
            f"Boundary per direction (variant `{bound['variant'].iloc[0]}`):",
            "",
            _md(wide.reset_index()),
            "",
        ]
        if FOOTSTEPS in others:
            lines += footsteps_comparison(bound, angle, others)
    if "mpc.alpha" in axis_keys and "mpc.beta" in axis_keys:
        g = table[table["backend"] == "walkqp"]
        paths.append(fig_gains(g, folder / "gains.png"))
        cold = g[g["variant"] == "cold"]
        guess = g[g["variant"] == "guess"]
        tab = (
            cold[
                [
                    "mpc.alpha",
                    "mpc.beta",
                    "settings",
                    "budget",
                    "n_active_mean",
                    "changes_equal_active_rate",
                    "active_set_changes_mean",
                ]
            ].merge(
                guess[["mpc.alpha", "mpc.beta", "settings", "budget", "guess_hit_rate"]],
                on=["mpc.alpha", "mpc.beta", "settings", "budget"],
                how="outer",
            )
            if len(cold)
            else pd.DataFrame()
        )
        paths.append(write_csv(folder / "gains.csv", tab))
        lines += ["## Gains: when do the cold start's changes equal m^a (Fig. 4)?", ""]
        if len(tab):
            best = tab.sort_values("changes_equal_active_rate", ascending=False).iloc[0]
            holds = tab[tab["changes_equal_active_rate"] >= 0.999]
            lines += [
                "`changes_equal_active_rate`: share of windows where walkqp/cold's active-set changes equal "
                "the number of active constraints m^a (the paper: always, without a guess). "
                f"Highest: {best['changes_equal_active_rate']:.1%} at alpha = {best['mpc.alpha']:g}, beta = {best['mpc.beta']:g}. "
                + (
                    f"The statement holds (>= 99.9 % of windows) at {len(holds)} grid points: "
                    + ", ".join(
                        f"(alpha {a:g}, beta {b:g})"
                        for a, b in zip(holds["mpc.alpha"], holds["mpc.beta"], strict=True)
                    )
                    + "."
                    if len(holds)
                    else "It holds at no grid point."
                ),
                "",
                "![gains](gains.png)",
                "",
                _md(tab.sort_values(["mpc.alpha", "mpc.beta"])),
                "",
            ]
        else:
            lines += ["No walkqp/cold rows.", ""]
    if "mpc.preview" in axis_keys:
        env = table["env_id"].value_counts().index[0]
        same = table[table["env_id"] == env]
        paths.append(fig_horizon(same, folder / "horizon.png"))
        cols = [c for c in ("sampling.period", "mpc.preview") if c in table.columns]
        tab = table[
            [
                *cols,
                "N",
                "backend",
                "variant",
                "settings",
                *(["formulation"] if "formulation" in table.columns else []),
                "budget",
                "success_rate",
                "time_median_s",
                "iterations_mean",
                "guess_hit_rate",
                "n_active_mean",
                "env_id",
            ]
        ].sort_values(["backend", "variant", *cols])
        paths.append(write_csv(folder / "horizon.csv", tab))
        lines += [
            "## Horizon: time, iterations and guess hit rate against N",
            "",
            TIME_NOTE,
            "",
            f"The figure shows the {len(same)} rows of environment `{env}` (the most common"
            + (
                f"; {len(table) - len(same)} rows of other environments are only in the table)."
                if len(same) < len(table)
                else ", and the only one)."
            ),
            "",
            "![horizon](horizon.png)",
            "",
            _md(tab),
            "",
        ]
    lines += [
        "## Rows",
        "",
        "`rows.csv` holds every row; the per-task Parquet files are in `tasks/` "
        "(`pandas.read_parquet('tasks')` reads them as one table).",
        "",
    ]
    paths.append(write_text(folder / "report.md", "\n".join(lines)))
    return paths


def load_rows(folder: Path) -> pd.DataFrame:
    """The sweep's rows from ``folder/tasks`` (every Parquet file) as one table."""
    return pd.read_parquet(Path(folder) / "tasks")


__all__: list[str] = [
    "write_report",
    "recovery_boundary",
    "fig_push_map",
    "fig_gains",
    "fig_horizon",
    "polar_axes",
    "load_rows",
]


def check(folder: str | Path) -> list[str]:
    """Problems of a sweep's output folder (what CI checks): tables, report, figures.

    ``rows.csv`` must hold :data:`walkqp.studies.sweep.ROW_COLUMNS` and at
    least one row, ``sweep.json`` must parse, and ``report.md`` must exist
    with every figure it links present and a readable PNG.
    """
    import json

    from walkqp.report.verify import check_csv, check_markdown

    folder = Path(folder)
    if not folder.is_dir():
        return [f"{folder}: no such sweep folder"]
    problems = check_csv(folder / "rows.csv", ROW_COLUMNS, f"{folder.name}/rows.csv")
    try:
        json.loads((folder / "sweep.json").read_text())
    except (OSError, ValueError) as exc:
        problems.append(f"{folder.name}/sweep.json: {exc}")
    md = folder / "report.md"
    if not md.is_file():
        problems.append(f"{folder.name}/report.md: missing")
    else:
        problems += check_markdown(folder, md)
        if not any(folder.glob("*.png")):
            problems.append(f"{folder.name}: no figure")
    return problems


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m walkqp.studies.sweep_report --check FOLDER``: 0 if the folder is complete."""
    import argparse

    p = argparse.ArgumentParser(
        prog="python -m walkqp.studies.sweep_report", description="Check a sweep's output (CI)."
    )
    p.add_argument("--check", required=True, metavar="FOLDER", help="a sweep output folder")
    a = p.parse_args(argv)
    problems = check(a.check)
    for line in problems:
        print(line)
    if not problems:
        print(f"{a.check}: OK")
    return 1 if problems else 0


if __name__ == "__main__":
    raise SystemExit(main())
