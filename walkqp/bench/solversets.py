"""Solver sets: TOML files naming which backends and variants a run compares.

A solver set (``solvers/NAME.toml``)::

    name = "mine"
    description = "..."
    settings = ["high_accuracy", "default"]   # settings profiles to run (optional)
    timed = ["walkqp", "quadprog"]   # backends timed side by side in rounds (optional)
    rounds = 3                       # how many rounds the timed backends run (default 1)

    [[solver]]
    backend = "osqp"                 # a registered backend, or "*" for every installed qpsolvers backend
    variants = ["cold", "hot"]       # each run where the backend supports it
    settings = { max_iter = 20000 }  # extra backend settings merged over the profile (optional)
    formulations = ["condensed", "sparse", "partial:15"]   # the window QP's forms (optional)

    [[solver]]
    backend = "mysolver"
    callable = "mypkg.adapters:make_adapter"   # a user backend: module:function (see walkqp.backends)
    variants = ["cold"]

``formulations`` (or ``formulation = "sparse"``, one name) chooses the form
of the window QP each variant receives (:mod:`walkqp.mpc.forms`):
``condensed`` (the default: U only, eq. 12), ``sparse`` (multiple shooting)
or ``partial:M``; a combination is (backend, variant, settings, formulation).
A form other than ``condensed`` for a backend that takes dense matrices only
(quadprog, qpmad, DAQP, qpOASES, walkqp, ...) is refused when the run is
planned (:func:`walkqp.bench.plan.expand`), as is a hot variant whose adapter
has no sparse path.

The *timed* backends are the ones whose times a report compares as ratios:
they run first, in ``rounds`` rounds, one worker at a time pinned to its own
core, in a different backend order each round (:mod:`walkqp.bench.replay`);
the others run once, ``--jobs`` at a time.

An entry naming a backend that is not installed is skipped with a note.  An
unknown key, a variant the backend does not have, or an unknown settings
profile is refused with the list of valid names; so is a (backend, variant)
named twice (``backend = "*"`` counts as its own name).
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from walkqp.backends.settings import _ALIASES
from walkqp.mpc.forms import CONDENSED, FormulationError, canonical

SOLVERS_DIR = Path(__file__).resolve().parents[2] / "solvers"
PROFILES = ("high_accuracy", "default")


class SolverSetError(ValueError):
    """A malformed solver set; the message names the file and key."""


@dataclass(frozen=True)
class SolverEntry:
    """One (backend, variants) entry of a solver set."""

    backend: str
    variants: tuple[str, ...]
    settings: dict[str, Any] = field(default_factory=dict)
    callable: str | None = None
    formulations: tuple[str, ...] = ("condensed",)


@dataclass(frozen=True)
class SolverSet:
    name: str
    description: str
    settings: tuple[str, ...]
    entries: tuple[SolverEntry, ...]
    source: str = ""
    timed: tuple[str, ...] = ()
    rounds: int = 1


def builtin_solver_sets() -> list[str]:
    return sorted(p.stem for p in SOLVERS_DIR.glob("*.toml"))


def parse_solver_set(data: dict[str, Any], source: str) -> SolverSet:
    """Validate a solver-set mapping (see the module docstring)."""
    top = {"name", "description", "settings", "solver", "timed", "rounds"}
    for key in data:
        if key not in top:
            raise SolverSetError(f"{source}: {key}: unknown key (valid: {', '.join(sorted(top))})")
    settings = data.get("settings", list(PROFILES))
    if not isinstance(settings, list) or not settings:
        raise SolverSetError(f"{source}: settings: must be a non-empty list of profiles")
    for s in settings:
        if s not in PROFILES:
            raise SolverSetError(
                f"{source}: settings: unknown profile {s!r} (valid: {', '.join(PROFILES)})"
            )
    timed = data.get("timed", [])
    if not isinstance(timed, list) or not all(isinstance(b, str) and b for b in timed):
        raise SolverSetError(f"{source}: timed: must be a list of backend names")
    rounds = data.get("rounds", 1)
    if not isinstance(rounds, int) or isinstance(rounds, bool) or rounds < 1:
        raise SolverSetError(f"{source}: rounds: must be a whole number >= 1, got {rounds!r}")
    entries = []
    seen: dict[tuple[str, str, str], int] = {}
    raw = data.get("solver", [])
    if not isinstance(raw, list) or not raw:
        raise SolverSetError(f"{source}: solver: at least one [[solver]] table is needed")
    allowed = {"backend", "variants", "settings", "callable", "formulation", "formulations"}
    for i, e in enumerate(raw):
        where = f"{source}: solver[{i}]"
        if not isinstance(e, dict):
            raise SolverSetError(f"{where}: must be a table")
        for key in e:
            if key not in allowed:
                raise SolverSetError(
                    f"{where}.{key}: unknown key (valid: {', '.join(sorted(allowed))})"
                )
        if not isinstance(e.get("backend"), str):
            raise SolverSetError(f"{where}.backend: missing or not a string")
        variants = e.get("variants", ["cold"])
        if (
            not isinstance(variants, list)
            or not all(isinstance(v, str) for v in variants)
            or not variants
        ):
            raise SolverSetError(f"{where}.variants: must be a non-empty list of strings")
        extra = e.get("settings", {})
        if not isinstance(extra, dict):
            raise SolverSetError(f"{where}.settings: must be a table")
        cal = e.get("callable")
        if cal is not None and (not isinstance(cal, str) or ":" not in cal):
            raise SolverSetError(f"{where}.callable: must be 'module:function', got {cal!r}")
        forms = _formulations(e, where)
        name = e["backend"] if cal is not None else _ALIASES.get(e["backend"], e["backend"])
        for v in variants:
            for f in forms:
                if (name, v, f) in seen:
                    first = seen[(name, v, f)]
                    again = "twice in this entry" if first == i else f"also in solver[{first}]"
                    raise SolverSetError(
                        f"{where}: duplicate entry: backend {e['backend']!r} variant {v!r}"
                        f" formulation {f!r} is {again}"
                        " (each (backend, variant, formulation) once: its rows would collide)"
                    )
                seen[(name, v, f)] = i
        entries.append(SolverEntry(e["backend"], tuple(variants), dict(extra), cal, forms))
    return SolverSet(
        str(data.get("name", Path(source).stem)),
        str(data.get("description", "")),
        tuple(settings),
        tuple(entries),
        source,
        tuple(dict.fromkeys(timed)),
        rounds,
    )


def _formulations(e: dict[str, Any], where: str) -> tuple[str, ...]:
    """The entry's formulations (``formulation`` or ``formulations``), canonical, in order."""
    if "formulation" in e and "formulations" in e:
        raise SolverSetError(f"{where}: give formulation or formulations, not both")
    if "formulation" in e:
        raw, key = [e["formulation"]], f"{where}.formulation"
        if not isinstance(e["formulation"], str):
            raise SolverSetError(f"{key}: must be a string such as 'sparse'")
    else:
        raw, key = e.get("formulations", [CONDENSED]), f"{where}.formulations"
        if not isinstance(raw, list) or not raw:
            raise SolverSetError(f"{key}: must be a non-empty list of names such as ['sparse']")
    try:
        return tuple(dict.fromkeys(canonical(f, key) for f in raw))
    except FormulationError as exc:
        raise SolverSetError(str(exc)) from None


def load_solver_set(name_or_path: str | Path) -> SolverSet:
    """A built-in solver set by name, or a TOML file by path."""
    path = Path(name_or_path)
    if not path.suffix and not path.exists():
        path = SOLVERS_DIR / f"{name_or_path}.toml"
        if not path.exists():
            raise SolverSetError(
                f"{name_or_path}: unknown solver set (built-in: {', '.join(builtin_solver_sets())})"
            )
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise SolverSetError(f"{path}: no such file") from None
    except tomllib.TOMLDecodeError as exc:
        raise SolverSetError(f"{path}: not valid TOML: {exc}") from None
    except UnicodeDecodeError:
        raise SolverSetError(f"{path}: not a text (UTF-8) file, so not TOML") from None
    except OSError as exc:
        raise SolverSetError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    return parse_solver_set(data, str(path))
