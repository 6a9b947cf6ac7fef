"""Every figure of the reports, one pure function each, split by subject.

- :mod:`.style` -- colours, line styles, the canvas shared by all figures;
- :mod:`.paper` -- the paper's Figs. 1-4;
- :mod:`.walk` -- the walk in the plane and against time;
- :mod:`.solvers` -- solver times, performance profiles, accuracy against time;
- :mod:`.forms` -- solve and step time per backend grouped by the window QP's form.

This face re-exports them so that the reports can say ``F.fig_walk_plane``.
"""

from walkqp.report.figures.forms import fig_forms
from walkqp.report.figures.paper import (
    ActivePanel,
    PreviewWindow,
    TimeCurve,
    fig_active_constraints,
    fig_active_set_changes,
    fig_preview_window,
    fig_time_constant_variable,
)
from walkqp.report.figures.solvers import (
    ERROR_FLOOR,
    fig_accuracy_time,
    fig_performance_profile,
    fig_solver_times,
    performance_profile,
)
from walkqp.report.figures.style import (
    DPI,
    backend_color,
    backend_order,
    entry_label,
    variant_marker,
    variant_order,
    variant_style,
)
from walkqp.report.figures.walk import fig_walk_plane, fig_walk_time

__all__ = [
    "DPI",
    "ERROR_FLOOR",
    "ActivePanel",
    "PreviewWindow",
    "TimeCurve",
    "backend_color",
    "backend_order",
    "entry_label",
    "fig_accuracy_time",
    "fig_active_constraints",
    "fig_active_set_changes",
    "fig_forms",
    "fig_performance_profile",
    "fig_preview_window",
    "fig_solver_times",
    "fig_time_constant_variable",
    "fig_walk_plane",
    "fig_walk_time",
    "performance_profile",
    "variant_marker",
    "variant_order",
    "variant_style",
]
