"""Timing ratios with their spread: every speed comparison a report states.

A ratio ``A / B`` of median per-window times (``time_median_s``, or the step
``step_s``) is given with its spread, by one of two methods, and says which:

* **rounds** -- when both entries ran in the same R >= 2 rounds (the solver
  set's timed backends, :func:`walkqp.bench.replay.replay`): the ratio of the
  two medians in each round, reported as the median over rounds with the
  min-max over rounds.  Each round runs the backends in a new order, so
  machine drift between backends shows up as spread, not as bias.
* **bootstrap** -- otherwise: a 95 % percentile bootstrap interval of
  ``median(A) / median(B)`` over the windows both solved, resampled in pairs
  (the same windows for A and B; :func:`scipy.stats.bootstrap`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import stats

from walkqp.report.tables import HIGH, base_variant, bool_column


@dataclass(frozen=True)
class Ratio:
    """A ratio of medians with its spread ``[lo, hi]`` and how it was obtained."""

    value: float
    lo: float
    hi: float
    method: str  # "rounds", "bootstrap" or "" (not computed)
    n: int  # rounds, or windows for the bootstrap
    a: float = math.nan  # median of A (seconds)
    b: float = math.nan  # median of B (seconds)

    @property
    def ok(self) -> bool:
        return self.method != "" and math.isfinite(self.value)

    def text(self) -> str:
        if not self.ok:
            return "not computed"
        how = (
            f"min-max over {self.n} rounds"
            if self.method == "rounds"
            else f"95% bootstrap interval over {self.n} windows"
        )
        return f"{self.value:.3g} [{self.lo:.3g}, {self.hi:.3g}] ({how})"


NOT_COMPUTED = Ratio(math.nan, math.nan, math.nan, "", 0)


def _rows(windows: pd.DataFrame, entry: str, settings: str, column: str) -> pd.DataFrame:
    backend, variant = entry.split("/")
    r = windows[
        (windows["backend"] == backend)
        & (windows["variant"] == variant)
        & (windows["settings"] == settings)
    ]
    r = r[bool_column(r["success"])]
    out = pd.DataFrame(
        {
            "window": pd.to_numeric(r["window"], errors="coerce"),
            "round": pd.to_numeric(r["round"], errors="coerce") if "round" in r else 0,
            "t": pd.to_numeric(r[column], errors="coerce"),
        }
    )
    return out[np.isfinite(out["t"])]


def ratio(
    windows: pd.DataFrame | None,
    a: str,
    b: str,
    column: str = "time_median_s",
    settings: str = HIGH,
    *,
    quantile_a: float = 0.5,
    n_resamples: int = 999,
) -> Ratio:
    """``stat(A) / median(B)`` of ``column`` with its spread (see the module docstring).

    ``a`` and ``b`` are ``"backend/variant"``; ``quantile_a`` = 0.99 compares A's
    worst case (p99) with B's median.
    """
    if windows is None or windows.empty or column not in windows:
        return NOT_COMPUTED
    ra, rb = _rows(windows, a, settings, column), _rows(windows, b, settings, column)
    if ra.empty or rb.empty:
        return NOT_COMPUTED

    def stat(x: np.ndarray) -> float:
        return float(np.quantile(x, quantile_a))

    common = sorted(set(ra["round"].unique()) & set(rb["round"].unique()))
    whole = stat(ra["t"].to_numpy()) / float(rb["t"].median())
    if len(common) >= 2:
        per = np.array(
            [
                stat(ra[ra["round"] == k]["t"].to_numpy())
                / float(rb[rb["round"] == k]["t"].median())
                for k in common
            ]
        )
        return Ratio(
            float(np.median(per)),
            float(per.min()),
            float(per.max()),
            "rounds",
            len(common),
            stat(ra["t"].to_numpy()),
            float(rb["t"].median()),
        )
    j = (
        ra.groupby("window")["t"]
        .median()
        .to_frame("a")
        .join(rb.groupby("window")["t"].median().to_frame("b"), how="inner")
    )
    if len(j) < 3:
        return Ratio(whole, math.nan, math.nan, "", len(j))
    xa, xb = j["a"].to_numpy(), j["b"].to_numpy()

    def statistic(x: np.ndarray, y: np.ndarray, axis: int = -1) -> np.ndarray:
        return np.quantile(x, quantile_a, axis=axis) / np.median(y, axis=axis)

    res = stats.bootstrap(
        (xa, xb),
        statistic,
        paired=True,
        vectorized=True,
        n_resamples=n_resamples,
        method="percentile",
        random_state=np.random.default_rng(0),
    )
    ci = res.confidence_interval
    return Ratio(
        float(statistic(xa, xb)), float(ci.low), float(ci.high), "bootstrap", len(j),
        stat(xa), float(np.median(xb)),
    )  # fmt: skip


def fastest(
    windows: pd.DataFrame | None,
    column: str = "time_median_s",
    settings: str = HIGH,
    *,
    exclude_backend: str = "walkqp",
    variants: tuple[str, ...] | None = None,
) -> str:
    """The ``"backend/variant"`` with the smallest median ``column`` (successful windows).

    Entries are (backend, variant, formulation): a report's variant names its
    form (``"cold partial:5"``, :func:`walkqp.report.tables.formed_variant`),
    so the fastest is taken over every form; ``variants`` selects by the
    variant itself (``("hot",)`` keeps ``"hot"`` and ``"hot sparse"``).
    """
    if windows is None or windows.empty or column not in windows:
        return ""
    w = windows[(windows["settings"] == settings) & (windows["backend"] != exclude_backend)]
    if variants is not None:
        w = w[w["variant"].map(base_variant).isin(variants)]
    w = w[bool_column(w["success"])]
    if w.empty:
        return ""
    med = w.assign(t=pd.to_numeric(w[column], errors="coerce")).groupby(["backend", "variant"])["t"]
    med = med.median().dropna()
    # an entry that solved few windows is no fair "fastest": at least half of the most
    n = w.groupby(["backend", "variant"])["window"].nunique()
    med = med[n.reindex(med.index) >= 0.5 * n.max()]
    if med.empty:
        return ""
    b, v = med.idxmin()
    return f"{b}/{v}"
