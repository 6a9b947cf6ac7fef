"""One claim of a report and its verdict: what was claimed, what this run measured, from where."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass


@dataclass
class _Claim:
    claim: str
    paper: str
    measured: float = math.nan
    source: str = ""
    verdict: str = "n/a"
    #: the spread of a measured timing ratio (rounds or a bootstrap interval), text
    spread: str = ""
    #: that spread's bounds (NaN when the claim has none)
    lo: float = math.nan
    hi: float = math.nan


def _check(c: _Claim, ok: Callable[[float], bool]) -> None:
    if not math.isnan(c.measured):
        c.verdict = "yes" if ok(c.measured) else "no"
