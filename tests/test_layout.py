"""The package's shape: stages in data-flow order, no import cycle, small modules.

The stages (walkqp/README.md): mpc 1, solver 2, backends 3, bench 4, report 5,
studies 6, cli 7.  A module may import from its own stage or an earlier one.
Every import counts, at module level or inside a function.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "walkqp"
STAGES = {"mpc": 1, "solver": 2, "backends": 3, "bench": 4, "report": 5, "studies": 6, "cli": 7}


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


MODULES = {module_name(p): p for p in sorted(ROOT.rglob("*.py"))}


def imported(path: Path) -> set[str]:
    """The walkqp modules ``path`` imports (``from pkg import sub`` resolves to ``pkg.sub``)."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("walkqp")}
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("walkqp"):
            for a in node.names:
                sub = f"{node.module}.{a.name}"
                out.add(sub if sub in MODULES else node.module)
    return {m for m in out if m in MODULES and m != "walkqp"}


GRAPH = {m: imported(p) for m, p in MODULES.items()}


def stage(module: str) -> int | None:
    parts = module.split(".")
    return STAGES.get(parts[1]) if len(parts) > 1 else None


def test_the_import_parser_sees_imports():
    assert "walkqp.mpc.window" in GRAPH["walkqp.mpc.closedloop"]
    assert "walkqp.backends.contract" in GRAPH["walkqp.backends.walkqp"]


def test_every_module_belongs_to_a_stage():
    loose = [m for m in MODULES if m != "walkqp" and stage(m) is None]
    assert not loose, f"modules outside the stage folders: {loose}"


def test_no_module_imports_a_later_stage():
    bad = [
        f"{m} (stage {stage(m)}) imports {d} (stage {stage(d)})"
        for m, deps in GRAPH.items()
        for d in deps
        if stage(m) is not None and stage(d) is not None and stage(d) > stage(m)
    ]
    assert not bad, "\n".join(bad)


def test_no_import_cycle():
    state: dict[str, int] = {}
    cycles: list[list[str]] = []

    def visit(m: str, path: list[str]) -> None:
        state[m] = 1
        for d in sorted(GRAPH[m]):
            if state.get(d) == 1:
                cycles.append(path[path.index(d) :] + [d] if d in path else [m, d])
            elif d not in state:
                visit(d, path + [d])
        state[m] = 2

    for m in sorted(GRAPH):
        if m not in state:
            visit(m, [m])
    assert not cycles, "\n".join(" -> ".join(c) for c in cycles)


def test_a_face_is_imported_only_from_outside_its_package():
    faces = {m for m, p in MODULES.items() if p.name == "__init__.py" and m != "walkqp"}
    bad = [
        f"{m} imports its own package face {d}"
        for m, deps in GRAPH.items()
        for d in deps
        if d in faces and m.startswith(d + ".")
    ]
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("name", sorted(MODULES))
def test_no_module_over_1000_lines(name):
    n = len(MODULES[name].read_text().splitlines())
    assert n <= 1000, f"{MODULES[name]} has {n} lines"


def test_adapter_classes_live_in_backends():
    """A class with the adapter methods (reset, solve, commit) is a backend adapter."""
    bad = []
    for m, p in MODULES.items():
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.ClassDef):
                methods = {f.name for f in node.body if isinstance(f, ast.FunctionDef)}
                bases = {getattr(b, "id", getattr(b, "attr", "")) for b in node.bases}
                if {"solve", "commit"} <= methods or "BaseAdapter" in bases:
                    if stage(m) != STAGES["backends"]:
                        bad.append(f"{m}.{node.name}")
    assert not bad, f"adapter classes outside walkqp/backends/: {bad}"


def test_the_public_entry_points_of_earlier_releases_still_import():
    import walkqp
    from walkqp.backends import SolveOutcome, make_adapter

    assert callable(walkqp.solve_qp) and callable(make_adapter)
    assert SolveOutcome.__module__ == "walkqp.backends.contract"
