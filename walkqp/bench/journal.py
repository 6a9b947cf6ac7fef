"""The run's journal: rows appended as they come, so an interrupted run loses at most one window.

Output (atomic, incremental): rows are appended to
``<out>/<scenario>/windows.partial.csv`` as they come (an interrupted run
loses at most the window in flight); at the end the full table
``windows.csv`` and ``summary.csv`` are written atomically and the journal is
removed.  ``resume=True`` skips the rows the journal already has; a warm or
hot chain interrupted mid-sequence restarts cold at the first missing window
(and the row says so).
"""

from __future__ import annotations

import csv
import math
import os
from pathlib import Path
from typing import Any

import pandas as pd

from walkqp.bench.files import OutputWriteError
from walkqp.bench.rows import COLUMNS


def _formulation(value: Any) -> str:
    """A row's formulation: ``"condensed"`` when empty (a journal that predates the column)."""
    return value if isinstance(value, str) and value else "condensed"


class Journal:
    """Append-only CSV of finished rows (the crash-safe part of a run)."""

    def __init__(self, path: Path, resume: bool) -> None:
        self.path = path
        #: (backend, variant, settings, window, round, formulation) of the rows on file
        self.done: set[tuple[str, str, str, int, int, str]] = set()
        self.rows: list[dict[str, Any]] = []
        if resume and path.exists() and path.stat().st_size > 0:
            try:
                old = pd.read_csv(path)
            except Exception:  # noqa: BLE001 - a torn last line: keep what parses
                old = pd.read_csv(path, on_bad_lines="skip", engine="python")
            old = old.dropna(subset=["window"])
            self.rows = old.to_dict("records")
            self.done = {
                (
                    r["backend"],
                    r["variant"],
                    r["settings"],
                    int(r["window"]),
                    int(r.get("round", 0)),
                    _formulation(r.get("formulation")),
                )
                for r in self.rows
            }
        elif path.exists():
            path.unlink()
        new = not path.exists() or path.stat().st_size == 0
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            self._fh = open(path, "a", newline="")  # noqa: SIM115 - kept open for the run
            self._writer = csv.writer(self._fh)
            if new:
                self._writer.writerow(COLUMNS)
                self._fh.flush()
        except OSError as exc:
            raise OutputWriteError(path, exc) from exc

    def add(self, row: dict[str, Any]) -> None:
        """Append one row and flush it to disk.

        Raises
        ------
        OutputWriteError
            The row could not be written (disk full...): the rows before it
            are in the file, this one is not recorded, and the file is cut
            back to its last whole row (a torn line would read as a row of
            missing values on ``--resume``).  The journal is closed.
        """
        size = os.fstat(self._fh.fileno()).st_size  # every earlier row is flushed
        try:
            self._writer.writerow(
                [
                    "" if isinstance(v, float) and math.isnan(v) else v
                    for v in (row[c] for c in COLUMNS)
                ]
            )
            self._fh.flush()
        except OSError as exc:
            self.close()
            try:
                os.truncate(self.path, size)
            except OSError:
                pass
            raise OutputWriteError(self.path, exc) from exc
        self.rows.append(row)

    def close(self) -> None:
        """Close the file (idempotent); a failing final flush (the row :meth:`add` could not write) is dropped."""
        try:
            self._fh.close()
        except OSError:
            pass
