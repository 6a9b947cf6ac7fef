"""The progress bar of a run (tqdm on stderr, off with ``--no-progress``)."""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any

# ------------------------------------------------------------------ running


ProgressFactory = Callable[[int, str], Any]


def _progress(total: int, desc: str, enabled: bool) -> Any:
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, file=sys.stderr, leave=False, dynamic_ncols=True)
