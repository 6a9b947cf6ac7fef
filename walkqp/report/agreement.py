"""Do two runs agree?  The project-target ratios of two results folders, side by side.

``python -m walkqp.report.agreement RUN_A RUN_B [--out FILE.md]``

For each project target (:func:`walkqp.report.targets.speed_targets`) both
runs computed, the ratio and its spread (min-max over rounds, or a bootstrap
interval) in each run, and two tests of "the same comparison run twice agrees
within its reported spread":

- ``overlap``: the two intervals share a point;
- ``each in other``: each run's ratio lies inside the other run's interval
  (the stricter reading).

Exit status 0 when every target overlaps, 1 otherwise, 2 on bad input.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path

from walkqp.bench.files import write_text
from walkqp.report.markdown import md_table
from walkqp.report.targets import speed_targets


def agreement(a: str | Path, b: str | Path) -> list[dict[str, object]]:
    """One dict per target both runs computed: the two ratios, intervals and the two tests."""
    ta = {c.claim: c for c in speed_targets(a)}
    tb = {c.claim: c for c in speed_targets(b)}
    rows = []
    for name, ca in ta.items():
        cb = tb.get(name)
        if cb is None or not (math.isfinite(ca.lo) and math.isfinite(cb.lo)):
            continue
        overlap = max(ca.lo, cb.lo) <= min(ca.hi, cb.hi)
        inside = cb.lo <= ca.measured <= cb.hi and ca.lo <= cb.measured <= ca.hi
        rows.append({"target": name, "a": ca, "b": cb, "overlap": overlap, "inside": inside})
    return rows


def _fmt(c: object) -> str:
    return f"{c.measured:.3g} [{c.lo:.3g}, {c.hi:.3g}]"  # type: ignore[attr-defined]


def render(rows: list[dict[str, object]], a: str, b: str) -> str:
    """The comparison as a Markdown table with a one-line verdict."""
    n_over = sum(bool(r["overlap"]) for r in rows)
    n_in = sum(bool(r["inside"]) for r in rows)
    body = [
        [r["target"], _fmt(r["a"]), _fmt(r["b"]), "yes" if r["overlap"] else "**no**",
         "yes" if r["inside"] else "no"]
        for r in rows
    ]  # fmt: skip
    return "\n".join(
        [
            f"Runs `{a}` (A) and `{b}` (B): {n_over} of {len(rows)} project-target ratios have "
            f"overlapping spreads, {n_in} of {len(rows)} have each run's ratio inside the "
            f"other's spread.",
            "",
            md_table(["target", "A", "B", "overlap", "each in other"], body, "lllll"),
            "",
        ]
    )


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m walkqp.report.agreement", description=__doc__)
    ap.add_argument("run_a")
    ap.add_argument("run_b")
    ap.add_argument("--out", help="also write the table to this Markdown file")
    args = ap.parse_args(argv)
    for d in (args.run_a, args.run_b):
        if not Path(d).is_dir():
            print(f"agreement: {d} is not a results folder", file=sys.stderr)
            return 2
    rows = agreement(args.run_a, args.run_b)
    if not rows:
        print("agreement: no project target computed in both runs", file=sys.stderr)
        return 2
    text = render(rows, args.run_a, args.run_b)
    print(text)
    if args.out:
        write_text(args.out, text)
    return 0 if all(r["overlap"] for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
