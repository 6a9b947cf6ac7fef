"""The headline of a run: per settings profile, the fastest backend and walkqp's ratio to it.

For each settings profile of a scenario's ``windows.csv``:

* the fastest other backend ``F`` = :func:`walkqp.report.spread.fastest`
  (smallest median per-window solve time ``time_median_s`` over its
  successful windows, among the entries other than walkqp that solved at
  least half as many windows as the best covered one);
* walkqp's entry ``W``: its ``guess`` variant (the paper's hot start), else
  its ``cold`` one (``oracle`` and ``floor`` start from the known answer and
  are no solver a controller could run);
* the line names the faster of the two first, then the other, each with
  its median, then the ratio ``median(W) / median(F)`` with its spread
  (:func:`walkqp.report.spread.ratio`: min-max over the timed rounds when both
  ran in the same rounds, else a 95 % bootstrap interval over the windows).
"""

from __future__ import annotations

import math

import pandas as pd

from walkqp.report.spread import fastest, ratio
from walkqp.report.tables import bool_column, settings_order

__all__ = ["headline", "walkqp_entry"]

#: walkqp's variants a controller can run, in the order the headline prefers them
WALKQP_VARIANTS = ("guess", "cold")


def walkqp_entry(windows: pd.DataFrame, settings: str) -> str:
    """``"walkqp/guess"`` (else ``"walkqp/cold"``) if it solved a window under ``settings``, else ``""``."""
    w = windows[(windows["backend"] == "walkqp") & (windows["settings"] == settings)]
    w = w[bool_column(w["success"])]
    for v in WALKQP_VARIANTS:
        if (w["variant"] == v).any():
            return f"walkqp/{v}"
    return ""


def _us(seconds: float) -> str:
    return f"{seconds * 1e6:.3g} us" if math.isfinite(seconds) else "-"


def headline(windows: pd.DataFrame | None) -> list[str]:
    """One line per settings profile (see the module docstring); ``[]`` without rows."""
    if windows is None or windows.empty:
        return []
    lines = []
    for s in settings_order(windows["settings"]):
        best = fastest(windows, settings=s)
        own = walkqp_entry(windows, s)
        if not best:
            lines.append(f"  {s}: no backend but walkqp solved enough windows to rank")
            continue
        if not own:
            ran = (windows["backend"] == "walkqp").any()
            what = "walkqp solved no window" if ran else "walkqp is not in this run"
            lines.append(f"  {s}: fastest {best}; {what}")
            continue
        r = ratio(windows, own, best, settings=s)
        if not math.isfinite(r.value):
            lines.append(f"  {s}: fastest other than walkqp {best}; {own} / {best} not computed")
            continue
        first, second = ((own, r.a), (best, r.b)) if r.value <= 1 else ((best, r.b), (own, r.a))
        lines.append(
            f"  {s}: fastest {first[0]} ({_us(first[1])}), then {second[0]} ({_us(second[1])}); "
            f"{own} / {best} = {r.text()}"
        )
    return ["headline (median solve time of successful windows):", *lines] if lines else []
