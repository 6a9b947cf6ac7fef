"""The defaults of the plain command ``walkqp-bench --scenario X`` and the flags that change them.

The plain command runs as ``make bench`` does (issue 23):

time limit
    The scenario's control period ``sampling.control_dt``: 0.02 s for the
    constant and variable schemes (a window every T = 20 ms), 0.005 s for
    ``fast`` sampling (control every 5 ms, Section III-E.1).  A solve slower
    than the control period is of no use to the controller that asked for it
    (qpbenchmark's runtime rule with the controller's own budget).
    ``--time-limit none`` removes the harness's limit (the worker-process
    watchdog then waits :data:`walkqp.backends.isolation.DEFAULT_TIME_LIMIT`).
give up after
    :data:`GIVE_UP_AFTER` = 30 windows: a combination over the time limit on
    each of its first 30 windows is recorded, not solved, on the others
    (``--give-up-after 0`` never gives up).
repeat budget
    :data:`REPEAT_BUDGET_S` = 2 ms of solve time per window: a window is
    solved up to ``--repeat`` times until its solves add up to more than this
    (``--repeat-budget none``: every repeat).  A solve under 0.4 ms keeps its
    5 repeats (walkqp's variants, pyqpmad hot: the entries the targets
    compare), quadprog hot (0.6 ms) gets 4, a 1.2 ms cold solve 2, a solve
    over 2 ms one, as qpbenchmark times every solve.  Against the 5 ms of the
    previous default this takes the harness CPU time of a full ``make bench``
    from 945 s to 718 s (the committed run's rows, their repeats recounted),
    the median over 300 windows of a slow entry staying a median.
jobs
    One per core this process may run on (``os.sched_getaffinity``, else
    ``os.cpu_count``): :func:`default_jobs`.
"""

from __future__ import annotations

import argparse
import math
import os
from typing import Any

__all__ = [
    "GIVE_UP_AFTER",
    "REPEAT_BUDGET_S",
    "NO_LIMIT",
    "default_jobs",
    "give_up_count",
    "limit_seconds",
    "scenario_time_limit",
    "time_limit_text",
]

#: ``--give-up-after``'s default
GIVE_UP_AFTER = 30

#: ``--repeat-budget``'s default, in seconds
REPEAT_BUDGET_S = 0.002

#: the value of a limit switched off (``none``): never reached
NO_LIMIT = math.inf

_OFF = ("none", "off", "inf", "no")


def default_jobs() -> int:
    """One job per core available to this process (at least 1)."""
    getter = getattr(os, "sched_getaffinity", None)
    if getter is not None:
        try:
            return max(1, len(getter(0)))
        except OSError:
            pass
    return max(1, os.cpu_count() or 1)


def limit_seconds(text: str) -> float:
    """``argparse`` type of ``--time-limit`` / ``--repeat-budget``: seconds > 0, or ``none``.

    ``none`` (also ``off``, ``inf``) gives :data:`NO_LIMIT`.
    """
    if text.strip().lower() in _OFF:
        return NO_LIMIT
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected a number of seconds or 'none', got {text!r}"
        ) from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(
            f"must be a finite number of seconds > 0 or 'none', got {text!r}"
        )
    return value


def give_up_count(text: str) -> int:
    """``argparse`` type of ``--give-up-after``: an integer >= 0 (0 or ``none``: never)."""
    if text.strip().lower() in _OFF:
        return 0
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected an integer >= 0 or 'none', got {text!r}"
        ) from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be at least 0 (0: never give up), got {value}")
    return value


def scenario_time_limit(flag: float | None, scenario: Any) -> float:
    """The per-solve time limit of a scenario's run: the flag's, else its control period.

    ``flag`` is the parsed ``--time-limit`` (None when not given, :data:`NO_LIMIT`
    for ``none``); the default is ``scenario.sampling.control_dt``.
    """
    if flag is not None:
        return float(flag)
    return float(scenario.sampling.control_dt)


def time_limit_text(limit: float) -> str:
    """``"0.02 s"``, or ``"none"`` for :data:`NO_LIMIT`."""
    return "none" if not math.isfinite(limit) else f"{limit:g} s"
