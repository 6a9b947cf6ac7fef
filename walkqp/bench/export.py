"""Export a reference rollout: the window QPs and the walk, as files.

``walkqp-bench export --scenario NAME --out DIR`` writes

- ``NAME.parquet``: one row per window with P, q, G, h, A, b, lb, ub, name,
  arrays flattened row-major as qpbenchmark's ``ParquetTestSet`` reads them
  (it reshapes P, G, A to ``(size // n, n)`` with ``n = q.size``);
- ``NAME.windows.csv``: sizes, layout and reference active set per window;
- ``NAME.trajectory.csv``: the CoM and ZMP at every control period;
- ``NAME.footsteps.csv``: the footstep plan with the time span and yaw (rad) of each foot;
- ``NAME.scenario.toml``: the fully resolved parameters.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from walkqp.bench.files import write_csv, write_parquet, write_text
from walkqp.mpc.closedloop import Rollout
from walkqp.mpc.scenario import to_toml


def _join(values) -> str:
    return " ".join(str(v) for v in values)


def windows_table(ro: Rollout) -> pd.DataFrame:
    """One row per recorded window: sizes, layout, status, reference active set."""
    rows = []
    for w in ro.windows:
        qp = w.qp
        lay = qp.layout
        rows.append(
            {
                "window": qp.index,
                "t": round(qp.t, 9),
                "n_vars": qp.n_vars,
                "n_ineq": qp.n_ineq,
                "n_eq": qp.n_eq,
                "rows_per_sample": _join(lay.rows_per_sample.tolist()),
                "intervals_ms": _join(
                    int(round(T * 1000)) if abs(T * 1000 - round(T * 1000)) < 1e-9 else T * 1000
                    for T in lay.intervals
                ),
                "sampling_id": qp.sampling_id,
                "support": lay.sample_phase[0],
                "status": w.status,
                "n_active": len(w.active) if w.active is not None else "",
                "active": _join(w.active.tolist()) if w.active is not None else "",
            }
        )
    return pd.DataFrame(rows)


def qp_table(ro: Rollout) -> pd.DataFrame:
    """qpbenchmark's problem-list layout: the solved windows in window order."""
    data: dict[str, list] = {k: [] for k in ("P", "q", "G", "h", "A", "b", "lb", "ub", "name")}
    for w in ro.windows:
        if w.status != "optimal" and w.status != "fall":
            continue
        qp = w.qp
        for key in ("P", "q", "G", "h", "A", "b"):
            v = getattr(qp, key)
            data[key].append(None if v is None else np.ascontiguousarray(v, dtype=float).flatten())
        data["lb"].append(None)
        data["ub"].append(None)
        data["name"].append(qp.name)
    return pd.DataFrame(data)


def footsteps_table(ro: Rollout) -> pd.DataFrame:
    """One row per foot of the timeline: index, side, centre x, y, time span, yaw (radians).

    Free footsteps (``mpc.footsteps = "free"``) add ``placed`` (landed during the run:
    x, y and yaw are where; else the nominal plan's) and the first plan of the step
    (``planned_x``, ``planned_y``, ``planned_window``)."""
    table = pd.DataFrame(
        [
            {
                "index": f.index,
                "side": f.side,
                "x": f.x,
                "y": f.y,
                "t_start": f.t_start,
                "t_end": f.t_end,
                "yaw": f.yaw,
            }
            for f in ro.timeline.feet
        ]
    )
    if ro.footsteps:
        steps = pd.DataFrame(ro.footsteps).rename(columns={"step": "index"})
        steps["placed"] = ~steps["x"].isna()
        cols = [
            "index",
            "placed",
            "planned_x",
            "planned_y",
            "planned_window",
        ]  # yaw: the timeline's
        table = table.merge(steps[cols], on="index", how="left")
        table["placed"] = table["placed"].fillna(False).astype(bool)
    return table


def export_rollout(ro: Rollout, out: str | Path) -> list[Path]:
    """Write the five export files of a rollout into ``out``; returns their paths."""
    out = Path(out)
    name = ro.scenario.name
    return [
        write_parquet(out / f"{name}.parquet", qp_table(ro)),
        write_csv(out / f"{name}.windows.csv", windows_table(ro)),
        write_csv(out / f"{name}.trajectory.csv", pd.DataFrame(ro.trajectory)),
        write_csv(out / f"{name}.footsteps.csv", footsteps_table(ro)),
        write_text(out / f"{name}.scenario.toml", to_toml(ro.scenario)),
    ]
