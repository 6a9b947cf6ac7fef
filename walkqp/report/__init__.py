"""Stage 5 of the data flow: reports and figures of a results folder, and the results checker.

=================  ==========================================================
module             what it holds
=================  ==========================================================
``tables``         reading a results folder (tables, columns, environment)
``markdown``       formats, tables and headers of the Markdown reports
``claims``         the paper's claims and the project's targets against this run
``scenario``       ``<scenario>/report.md``: the solver comparison
``forms``          the fastest entry per formulation of the window QP
``headline``       the closing lines: fastest backend per profile, walkqp's ratio
``paper``          ``paper/report.md`` and the paper's Figs. 1-4
``index``          :func:`write_report` and ``README.md``, the index of a run
``cost``           ``entry_cost.csv``: the harness CPU time each entry of the run cost
``verify``         the results checker CI runs (``python -m walkqp.report.verify``)
``realtime``       the real-time budget study's report, claim and checker
``figures/``       one pure function per figure, split by subject
=================  ==========================================================

``python -m walkqp.report DIR`` rebuilds the reports of a results folder.
"""

from walkqp.report.claims import claims
from walkqp.report.index import main, write_report
from walkqp.report.markdown import ranked_summary
from walkqp.report.paper import preview_window_data
from walkqp.report.tables import SUMMARY_COLUMNS, WINDOWS_COLUMNS, summarize_windows

__all__ = [
    "SUMMARY_COLUMNS",
    "WINDOWS_COLUMNS",
    "claims",
    "main",
    "preview_window_data",
    "ranked_summary",
    "summarize_windows",
    "write_report",
]
