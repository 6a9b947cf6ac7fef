"""Atomic output files: write to a temporary file beside the target, then rename.

A reader (or an interrupted run) never sees a half-written table: the rename is
atomic on POSIX file systems.  A write that fails (disk full, folder not
writable) removes its temporary file and raises :class:`OutputWriteError`
naming the target, so the command line can say which file could not be
written (exit status 3) while the run's journal keeps the finished rows.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pandas as pd


class OutputWriteError(OSError):
    """An output file could not be written; ``path`` is the file, ``errno``/``strerror`` why."""

    def __init__(self, path: str | Path, cause: OSError) -> None:
        super().__init__(cause.errno, cause.strerror or str(cause), str(path))
        self.path = Path(path)

    def __str__(self) -> str:
        return f"cannot write {self.path}: {self.strerror}"

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        # pickled as its own arguments (a report part raises it in another process)
        return (OutputWriteError, (self.path, OSError(self.errno, self.strerror)))


def atomic_write(path: str | Path, write: Callable[[Path], None]) -> Path:
    """Call ``write(tmp)`` on a temporary path in the target's folder, then rename it.

    Raises
    ------
    OutputWriteError
        Any ``OSError`` on the way (the folder, the temporary file, the
        write, the rename); the temporary file is removed and the target is
        left as it was.
    """
    path = Path(path)
    tmp: str | None = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        os.close(fd)
        write(Path(tmp))
        os.replace(tmp, path)
    except BaseException as exc:
        if tmp is not None:
            try:
                Path(tmp).unlink(missing_ok=True)
            except OSError:
                pass
        if isinstance(exc, OSError) and not isinstance(exc, OutputWriteError):
            raise OutputWriteError(path, exc) from exc
        raise
    return path


def write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` atomically."""
    return atomic_write(path, lambda p: p.write_text(text))


def write_csv(path: str | Path, df: pd.DataFrame) -> Path:
    """Write a DataFrame as CSV (no index) atomically."""
    return atomic_write(path, lambda p: df.to_csv(p, index=False))


def write_parquet(path: str | Path, df: pd.DataFrame) -> Path:
    """Write a DataFrame as Parquet (pyarrow) atomically."""
    return atomic_write(path, lambda p: df.to_parquet(p, engine="pyarrow", index=False))


#: columns of the tables a run writes that hold text (an empty cell reads as NaN):
#: read as such, not guessed per chunk (pandas' DtypeWarning on a column that is
#: empty in one chunk and text in another, e.g. ``reason``)
TEXT_COLUMNS = (
    "scenario", "backend", "variant", "settings", "status", "mode", "reason", "time_flag",
    "budget", "budget_enforced", "applied", "failed_rule", "formulation", "support", "side",
    "failure_reason",
)  # fmt: skip


def read_csv(path: str | Path, **kwargs: object) -> pd.DataFrame:
    """``pandas.read_csv`` with the text columns (:data:`TEXT_COLUMNS`) read as text.

    The header is read first so that only the columns the file has get a dtype.
    """
    header = pd.read_csv(path, nrows=0, **{k: v for k, v in kwargs.items() if k == "sep"})
    dtype = {c: "object" for c in TEXT_COLUMNS if c in header.columns}
    dtype.update(kwargs.pop("dtype", None) or {})  # type: ignore[call-overload]
    return pd.read_csv(path, dtype=dtype, **kwargs)  # type: ignore[arg-type]
