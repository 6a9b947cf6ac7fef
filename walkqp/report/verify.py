"""Check a results folder for CI: ``python -m walkqp.report.verify DIR``.

Checks

- ``environment.json`` exists and parses as a JSON object;
- every scenario folder (a sub-folder other than ``paper/`` holding a table,
  a scenario file or a report) has ``windows.csv`` and ``summary.csv`` that
  parse with pandas, hold every contract column and at least one row, and a
  ``report.md``; every failed row of ``windows.csv`` has a ``reason``;
- every figure a report links (``![..](path)``: the scenario reports,
  ``paper/report.md`` and ``README.md``) exists, is non-empty, starts with the
  PNG signature and loads with :func:`matplotlib.image.imread`;
- ``README.md`` exists and links each scenario's ``report.md``; every local
  file it links exists.

Exit status 0 when everything holds, else 1 with one line per problem on
standard output, each naming the file.
"""

from __future__ import annotations

import json
import re
import sys
from collections.abc import Sequence
from pathlib import Path
from urllib.parse import unquote

from walkqp.bench.files import read_csv
from walkqp.report.tables import (
    PAPER_DIR,
    STEP_COLUMNS,
    STEP_SUMMARY_COLUMNS,
    SUMMARY_COLUMNS,
    WINDOWS_COLUMNS,
    bool_column,
    discover_scenarios,
)

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_IMAGE = re.compile(r"!\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
_LINK = re.compile(r"(?<!!)\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")


def _local(target: str) -> str | None:
    """The local path part of a markdown link target (None for URLs and anchors)."""
    if re.match(r"^[a-z][a-z0-9+.-]*:", target, re.I) or target.startswith("#"):
        return None
    return unquote(target.split("#", 1)[0])


def image_links(md: str) -> list[str]:
    """Local targets of the images ``![alt](target)`` of a markdown text."""
    return [t for t in (_local(m) for m in _IMAGE.findall(md)) if t]


def file_links(md: str) -> list[str]:
    """Local targets of the plain links ``[text](target)`` of a markdown text."""
    return [t for t in (_local(m) for m in _LINK.findall(md)) if t]


def check_png(path: Path, shown: str) -> list[str]:
    """Problems of one PNG file (``shown`` is how the file is named in messages)."""
    if not path.is_file():
        return [f"{shown}: linked figure is missing"]
    data = path.read_bytes()
    if not data:
        return [f"{shown}: figure is empty"]
    if not data.startswith(PNG_SIGNATURE):
        return [f"{shown}: not a PNG file (bad signature)"]
    try:
        import matplotlib.image as mpimg  # no pyplot, no backend needed

        img = mpimg.imread(path)
    except Exception as exc:  # noqa: BLE001 - any decoder error is a problem
        return [f"{shown}: PNG does not load ({type(exc).__name__}: {exc})"]
    if img.size == 0:
        return [f"{shown}: PNG has no pixels"]
    return []


def check_csv(path: Path, columns: Sequence[str], shown: str) -> list[str]:
    """Problems of one table: missing, unparsable, lacking columns, no rows."""
    if not path.is_file():
        return [f"{shown}: missing"]
    try:
        df = read_csv(path)
    except Exception as exc:  # noqa: BLE001
        return [f"{shown}: cannot be parsed ({type(exc).__name__}: {exc})"]
    out = []
    missing = [c for c in columns if c not in df.columns]
    if missing:
        out.append(f"{shown}: missing column(s) {', '.join(missing)}")
    if len(df) == 0:
        out.append(f"{shown}: no rows")
    return out


def check_reasons(path: Path, shown: str) -> list[str]:
    """Every failed row says why: a non-empty ``reason`` wherever ``success`` is False."""
    try:
        df = read_csv(path, usecols=lambda c: c in ("success", "reason", "window", "backend"))
    except Exception:  # noqa: BLE001 - check_csv reports an unreadable table
        return []
    if "success" not in df or "reason" not in df:
        return []
    bad = df[~bool_column(df["success"])]
    silent = bad[bad["reason"].isna() | (bad["reason"].astype(str).str.strip() == "")]
    if silent.empty:
        return []
    first = silent.iloc[0]
    return [
        f"{shown}: {len(silent)} failed row(s) without a reason, first {first.get('backend', '?')} "
        f"window {first.get('window', '?')}"
    ]


def check_markdown(root: Path, md_path: Path) -> list[str]:
    """Problems of the figures a markdown file links (paths relative to the file)."""
    shown_md = md_path.relative_to(root).as_posix()
    try:
        text = md_path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        return [f"{shown_md}: cannot be read ({exc})"]
    out = []
    for target in dict.fromkeys(image_links(text)):
        fig = (md_path.parent / target).resolve()
        try:
            shown = fig.relative_to(root.resolve()).as_posix()
        except ValueError:
            shown = f"{target} (outside the results folder)"
        out += [f"{p} (linked from {shown_md})" for p in check_png(fig, shown)]
    return out


def verify(root: str | Path) -> list[str]:
    """Every problem of a results folder, one line each (empty: all good)."""
    root = Path(root)
    if not root.is_dir():
        return [f"{root}: not a folder"]
    problems: list[str] = []
    env = root / "environment.json"
    if not env.is_file():
        problems.append("environment.json: missing")
    else:
        try:
            if not isinstance(json.loads(env.read_text()), dict):
                problems.append("environment.json: not a JSON object")
        except (OSError, ValueError) as exc:
            problems.append(f"environment.json: does not parse ({exc})")
    scenarios = discover_scenarios(root)
    scenarios += [
        d.name
        for d in sorted(root.iterdir())
        if d.is_dir()
        and (d / "report.md").is_file()
        and d.name not in scenarios
        and d.name != PAPER_DIR
        and not d.name.startswith((".", "_"))
    ]
    if not scenarios:
        problems.append(f"{root}: no scenario folder")
    for name in scenarios:
        d = root / name
        problems += check_csv(
            d / "windows.csv", WINDOWS_COLUMNS + STEP_COLUMNS, f"{name}/windows.csv"
        )
        problems += check_reasons(d / "windows.csv", f"{name}/windows.csv")
        problems += check_csv(
            d / "summary.csv", SUMMARY_COLUMNS + STEP_SUMMARY_COLUMNS, f"{name}/summary.csv"
        )
        if not (d / "report.md").is_file():
            problems.append(f"{name}/report.md: missing")
        else:
            problems += check_markdown(root, d / "report.md")
    paper = root / PAPER_DIR / "report.md"
    if paper.is_file():
        problems += check_markdown(root, paper)
    readme = root / "README.md"
    if not readme.is_file():
        problems.append("README.md: missing")
    else:
        text = readme.read_text()
        links = {Path(t).as_posix() for t in file_links(text)}
        for name in scenarios:
            if f"{name}/report.md" not in links:
                problems.append(f"README.md: does not link {name}/report.md")
        for t in dict.fromkeys(file_links(text)):
            if not (root / t).exists():
                problems.append(f"README.md: linked file {t} is missing")
        problems += check_markdown(root, readme)
    return problems


def main(argv: Sequence[str] | None = None) -> int:
    """Print one line per problem; 0 if none, else 1."""
    import argparse

    p = argparse.ArgumentParser(
        prog="python -m walkqp.report.verify", description="Check a results folder (CI)."
    )
    p.add_argument("dir", help="results folder")
    a = p.parse_args(argv)
    problems = verify(Path(a.dir))
    for line in problems:
        print(line)
    if not problems:
        print(f"{a.dir}: OK")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
