"""Checks of a run's input before anything runs or is written.

Every check raises :class:`InputError` (or, for the solver set,
:class:`walkqp.bench.solversets.SolverSetError`) with a message naming the
flag, file or entry and the value that was wrong; the command line turns it
into exit status 2 with nothing written.  The flag-value parsers
(:func:`positive_int`, :func:`positive_seconds`) are ``argparse`` types.

Checked: every ``module:function`` callable of a solver set imports and is
callable (:func:`check_callables`); no scenario is given twice
(:func:`check_scenarios_distinct`); ``--windows`` parses, is not empty and
lies within every scenario's recorded windows (:func:`parse_windows`,
:func:`check_windows`); the output folder can be created and written
(:func:`check_output_folder`, which probes it with a file it removes again).
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path

from walkqp.backends.registry import resolve_callable
from walkqp.bench.solversets import SolverSet, SolverSetError
from walkqp.mpc.scenario import Scenario

__all__ = [
    "InputError",
    "check_callables",
    "check_output_folder",
    "check_scenarios_distinct",
    "check_windows",
    "parse_windows",
    "positive_int",
    "positive_seconds",
    "remove_created",
]


class InputError(ValueError):
    """Bad input found before the run: the message names the flag or file and the value."""


# ------------------------------------------------------------------ flag values


def positive_int(text: str) -> int:
    """``argparse`` type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def positive_seconds(text: str) -> float:
    """``argparse`` type: a finite number of seconds > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a finite number of seconds > 0, got {text!r}")
    return value


def parse_windows(text: str, flag: str = "--windows") -> list[int]:
    """``"0:100"``, ``"120,132,140"`` or ``"0:10,132"`` -> window indices (sorted, unique).

    A part ``a:b`` is the half-open range ``a <= i < b``.  Refused: a part
    that is not an integer or an ``a:b`` pair of integers, a negative index,
    an empty range (``b <= a``), and an empty list.
    """
    parts = [p.strip() for p in text.split(",")]
    if not text.strip() or any(not p for p in parts):
        raise InputError(f"{flag} {text!r}: empty entry (use e.g. 0:100 or 120,132)")
    out: set[int] = set()
    for part in parts:
        try:
            if ":" in part:
                a_text, b_text = part.split(":", 1)
                a, b = int(a_text), int(b_text)
                if a < 0 or b < 0:
                    raise InputError(f"{flag} {text!r}: {part!r} has a negative window index")
                if b <= a:
                    raise InputError(
                        f"{flag} {text!r}: {part!r} is an empty range (a:b means a <= window < b)"
                    )
                out.update(range(a, b))
            else:
                i = int(part)
                if i < 0:
                    raise InputError(f"{flag} {text!r}: {part!r} is a negative window index")
                out.add(i)
        except ValueError as exc:
            if isinstance(exc, InputError):
                raise
            raise InputError(
                f"{flag} {text!r}: cannot parse {part!r} (use e.g. 0:100 or 120,132)"
            ) from None
    return sorted(out)


def check_windows(windows: Sequence[int], scenarios: Sequence[Scenario], flag: str) -> None:
    """Every window index is a recorded window of every scenario (``0 <= i < run.windows``)."""
    for sc in scenarios:
        past = [i for i in windows if i >= sc.run.windows]
        if past:
            raise InputError(
                f"{flag}: window {past[0]} is out of range for scenario {sc.name!r}, "
                f"which records windows 0 to {sc.run.windows - 1} (run.windows = {sc.run.windows})"
            )


def check_scenarios_distinct(scenarios: Sequence[Scenario], flag: str = "--scenario") -> None:
    """No two scenarios of a run share a name: each writes the folder ``<out>/<name>``.

    ``--scenario all --scenario nominal`` and two files with the same ``name``
    would write one folder twice, the second run erasing the first's rows.
    """
    seen: dict[str, Scenario] = {}
    for sc in scenarios:
        if sc.name in seen:
            first = seen[sc.name]
            where = f"{first.source} and {sc.source}" if first.source != sc.source else sc.source
            raise InputError(
                f"{flag}: scenario {sc.name!r} is given twice ({where}): "
                "both would write the same folder"
            )
        seen[sc.name] = sc


# ------------------------------------------------------------------ solver set


def check_callables(sset: SolverSet) -> None:
    """Import every ``module:function`` of the solver set and check that it is callable.

    Raises
    ------
    SolverSetError
        Naming the file, the entry (``solver[i].callable``) and why: the
        module does not import, it has no such attribute, or the attribute is
        not callable.
    """
    for i, entry in enumerate(sset.entries):
        if not entry.callable:
            continue
        where = f"{sset.source}: solver[{i}].callable"
        try:
            resolve_callable(entry.callable)
        except ModuleNotFoundError as exc:
            module = entry.callable.partition(":")[0]
            inside = "" if exc.name == module else f" (while importing {module!r})"
            raise SolverSetError(
                f"{where}: {entry.callable!r}: no module named {exc.name!r}{inside}"
            ) from None
        except AttributeError as exc:
            raise SolverSetError(f"{where}: {entry.callable!r}: {exc}") from None
        except TypeError:
            raise SolverSetError(f"{where}: {entry.callable!r} is not callable") from None
        except Exception as exc:  # noqa: BLE001 - importing user code can raise anything
            raise SolverSetError(
                f"{where}: importing {entry.callable!r} failed: {type(exc).__name__}: {exc}"
            ) from None


# ------------------------------------------------------------------ output folder


def check_output_folder(out: str | Path, flag: str = "--out") -> list[Path]:
    """Create ``out`` (and its parents) and write and remove a probe file in it.

    On failure the folders this call created are removed again, so a refused
    run leaves nothing behind.  Returns the folders it created, deepest first
    (for :func:`remove_created` when a later check refuses the run).

    Raises
    ------
    InputError
        ``out`` is empty, is a file, lies under a file, or cannot be created or
        written.
    """
    if not str(out).strip():  # Path("") is ".": refuse the empty name itself
        raise InputError(f"{flag}: empty folder name")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(f"{flag} {out}: exists and is not a folder")
    created: list[Path] = []
    p = out
    while not p.exists() and p != p.parent:
        created.append(p)
        p = p.parent
    try:
        out.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".walkqp-probe.", dir=out)
        try:
            os.write(fd, b"probe\n")
        finally:
            os.close(fd)
            os.unlink(probe)
    except OSError as exc:
        remove_created(created)
        raise InputError(f"{flag} {out}: cannot write there ({exc.strerror or exc})") from None
    return created


def remove_created(created: Sequence[Path]) -> None:
    """Remove the folders :func:`check_output_folder` created (deepest first), where still empty."""
    for d in created:
        try:
            d.rmdir()
        except OSError:
            pass
