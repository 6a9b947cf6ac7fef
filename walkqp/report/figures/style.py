"""The look shared by every figure: one colour per backend, one line style per variant, the canvas.

One pure function per figure, ``(data..., path) -> Path``: plain arrays or
DataFrames in, one PNG drawn with matplotlib's object API on an Agg canvas (no
pyplot, headless) and written atomically (:func:`walkqp.bench.files.atomic_write`).
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from walkqp.bench.files import atomic_write

DPI = 120


#: fixed colour per backend, so one backend looks the same in every figure
_BACKEND_ORDER = (
    "walkqp", "quadprog", "daqp", "osqp", "proxqp", "clarabel", "piqp", "highs",
    "cvxopt", "ecos", "scs", "qpalm", "pyqpmad", "qpoases", "gurobi", "mosek",
    "hpipm", "qpswift", "sip", "kvxopt", "jaxopt_osqp", "cvxpy",
)  # fmt: skip


_PALETTE = (
    "#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2",
    "#7f7f7f", "#bcbd22", "#17becf", "#393b79", "#ad494a", "#637939", "#8c6d31",
    "#7b4173", "#3182bd", "#e6550d", "#31a354", "#756bb1", "#636363",
)  # fmt: skip


_VARIANT_STYLE = {
    "cold": "-",
    "guess": "--",
    "warm": "--",
    "hot": ":",
    "oracle": ":",
    "floor": "-.",
}


_VARIANT_MARKER = {"cold": "o", "guess": "s", "warm": "s", "hot": "^", "oracle": "D", "floor": "v"}


_SUPPORT_COLOR = {"left": "#c6dbef", "right": "#fdd0a2", "double": "#e5e5e5"}


_FOOT_COLOR = {"left": "#3182bd", "right": "#e6550d"}


def backend_color(backend: str) -> str:
    """The colour of a backend, the same in every figure."""
    if backend in _BACKEND_ORDER:
        return _PALETTE[_BACKEND_ORDER.index(backend) % len(_PALETTE)]
    return _PALETTE[sum(map(ord, backend)) % len(_PALETTE)]


def backend_order(backends: Iterable[str]) -> list[str]:
    """Distinct backends, the home-grown one first, then in a fixed order (unknown ones last, sorted)."""
    names = list(dict.fromkeys(str(b) for b in backends))
    rank = {b: i for i, b in enumerate(_BACKEND_ORDER)}
    return sorted(names, key=lambda b: (rank.get(b, len(rank)), b))


def _base(variant: str) -> str:
    # a report names a variant in another form "cold partial:5" (walkqp.report.tables.formed_variant)
    return str(variant).split(" ", 1)[0]


def variant_order(variants: Iterable[str]) -> list[str]:
    """Distinct variants: cold, guess, warm, hot, oracle, then the others sorted (each form after)."""
    names = list(dict.fromkeys(str(v) for v in variants))
    rank = {v: i for i, v in enumerate(("cold", "guess", "warm", "hot", "oracle", "floor"))}
    return sorted(names, key=lambda v: (rank.get(_base(v), len(rank)), v != _base(v), v))


def variant_style(variant: str) -> str:
    """Line style of a variant (cold solid, guess/warm dashed, hot/oracle dotted)."""
    return _VARIANT_STYLE.get(_base(variant), "-.")


def variant_marker(variant: str) -> str:
    """Marker of a variant."""
    return _VARIANT_MARKER.get(_base(variant), "v")


def _figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: str | Path) -> Path:
    """Write ``fig`` as PNG to ``path`` atomically; return the path."""
    path = Path(path)
    return atomic_write(path, lambda p: fig.savefig(p, format="png", dpi=DPI))


def _ms(seconds: np.ndarray | pd.Series) -> np.ndarray:
    return np.asarray(seconds, dtype=float) * 1e3


def _no_data(ax, text: str) -> None:
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, color="0.4")
    ax.set_xticks([])
    ax.set_yticks([])


# ----------------------------------------------------------------- solvers


def entry_label(backend: str, variant: str) -> str:
    """``backend/variant``."""
    return f"{backend}/{variant}"
