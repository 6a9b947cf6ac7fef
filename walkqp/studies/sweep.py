"""Sweep files: a base scenario, axes over its keys, a solver set and budgets.

A sweep (``sweeps/NAME.toml``) is the Cartesian product of its axes: every
combination of axis values is a *cell*, a copy of the base scenario with those
keys overridden, and every (cell, backend group) is one *task* (a backend's
variants and settings profiles run together, as in :func:`walkqp.bench.runner.replay`,
so they are timed side by side)::

    name = "push-recovery"
    base = "nominal"              # built-in scenario name, or a path (relative to this file)
    mode = "closed-loop"          # or "replay"
    solvers = "paper"             # solver set: built-in name or path
    settings = ["high_accuracy"]  # optional, default the solver set's
    budgets = ["none"]            # "none", "iterations:K" (K >= 1 or inf), "time:SECONDS"
    repeat = 1                    # solves per window (the median is kept)
    time_limit = 1.0              # per-solve time limit (s)

    [set]                         # dotted scenario keys set in every cell
    "run.windows" = 300

    [axes]                        # dotted scenario keys, each a list or a range
    "mpc.alpha" = [1.0, 10.0, 100.0]
    "pushes.0.window" = { start = 120, stop = 150, step = 10 }     # inclusive
    "pushes.0.velocity.norm" = { start = 0.05, stop = 0.5, num = 10 }
    "pushes.0.velocity.angle_deg" = { start = 0, stop = 315, num = 8 }

    [quick]                       # what ``--quick`` keeps of the same sweep
    values = 2                    # values per axis, spread from first to last
    set = { "run.windows" = 40 }  # more keys set in every quick cell

Keys are dotted paths into the scenario's TOML tables (``mpc.preview``,
``sampling.period``, ``robot.com_height``); integers index arrays
(``pushes.0.window``, ``pushes.0.velocity.1``); the pseudo-keys ``.norm`` and
``.angle_deg`` after a 2-vector set it in polar form
``v = norm (cos angle, sin angle)`` (the part not swept keeps the base
vector's).  Every cell is built through :func:`walkqp.mpc.scenario.parse_scenario`
before anything runs, so each scenario check applies to each cell; any error
raises :class:`SweepError` naming the file and the key.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from walkqp.mpc.scenario import SCENARIO_DIR, Scenario, ScenarioError, parse_scenario, to_toml

SWEEPS_DIR = Path(__file__).resolve().parents[2] / "sweeps"
MODES = ("closed-loop", "replay")
POLAR = ("norm", "angle_deg")
_TOP = {
    "name",
    "description",
    "base",
    "mode",
    "solvers",
    "settings",
    "budgets",
    "repeat",
    "time_limit",
    "set",
    "axes",
    "quick",
}


class SweepError(ValueError):
    """A malformed sweep file; the message names the file and the key."""

    def __init__(self, source: str, key: str, message: str) -> None:
        self.source, self.key = source, key
        super().__init__(f"{source}: {key}: {message}")


# ------------------------------------------------------------------ budgets


@dataclass(frozen=True)
class Budget:
    """A per-solve budget (the real-time issue).

    ``kind`` is ``"none"`` (no budget), ``"iterations"`` (``limit`` >= 1 active-set
    iterations, or ``inf``) or ``"time"`` (``limit`` > 0 seconds).  ``text`` is
    the canonical spelling used in tables and hashes.
    """

    kind: str
    limit: float = math.inf

    @property
    def text(self) -> str:
        if self.kind == "none":
            return "none"
        if self.kind == "iterations":
            return "iterations:" + ("inf" if math.isinf(self.limit) else str(int(self.limit)))
        return f"time:{self.limit:g}"


def parse_budget(text: Any, source: str = "<sweep>", key: str = "budgets") -> Budget:
    """``"none"``, ``"iterations:K"`` (integer K >= 1 or ``inf``) or ``"time:S"`` (S > 0).

    Raises
    ------
    SweepError
        Naming ``source`` and ``key`` when the text is none of these.
    """
    if not isinstance(text, str):
        raise SweepError(source, key, f"a budget must be a string, got {text!r}")
    t = text.strip()
    if t == "none":
        return Budget("none")
    kind, sep, value = t.partition(":")
    if sep and kind == "iterations":
        if value == "inf":
            return Budget("iterations", math.inf)
        if value.isdigit() and int(value) >= 1:
            return Budget("iterations", float(int(value)))
        raise SweepError(source, key, f"{text!r}: iterations:K needs an integer K >= 1 or inf")
    if sep and kind == "time":
        try:
            s = float(value)
        except ValueError:
            s = math.nan
        if math.isfinite(s) and s > 0:
            return Budget("time", s)
        raise SweepError(source, key, f"{text!r}: time:S needs a number of seconds S > 0")
    raise SweepError(
        source, key, f"unknown budget {text!r} (valid: none, iterations:K, time:SECONDS)"
    )


# ------------------------------------------------------------------ the spec


@dataclass(frozen=True)
class Axis:
    """One swept key and its values, in file order."""

    key: str
    values: tuple[Any, ...]


@dataclass(frozen=True)
class Cell:
    """One combination of axis values (and a budget): a scenario to run.

    ``values`` maps each axis key to its value; ``scenario`` is the base with
    those keys (and the sweep's ``[set]``) applied, validated.
    """

    index: int
    values: tuple[tuple[str, Any], ...]
    budget: Budget
    scenario: Scenario

    @property
    def label(self) -> str:
        parts = [f"{k}={v}" for k, v in self.values] + [f"budget={self.budget.text}"]
        return ", ".join(parts)


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep file (see the module docstring)."""

    name: str
    description: str
    source: str
    base: str
    base_data: dict[str, Any]
    mode: str
    solvers: str
    settings: tuple[str, ...] | None
    budgets: tuple[Budget, ...]
    repeat: int
    time_limit: float
    set: dict[str, Any]
    axes: tuple[Axis, ...]
    quick_values: int = 2
    quick_set: dict[str, Any] = field(default_factory=dict)

    def quick(self) -> SweepSpec:
        """The same sweep, smaller: ``quick_values`` values per axis, ``quick_set`` applied.

        The kept values are spread from the first to the last (indices
        ``round(i (n - 1) / (k - 1))``), so the quick sweep spans each axis.
        """
        axes = []
        for a in self.axes:
            n, k = len(a.values), min(self.quick_values, len(a.values))
            idx = [0] if k == 1 else sorted({round(i * (n - 1) / (k - 1)) for i in range(k)})
            axes.append(Axis(a.key, tuple(a.values[i] for i in idx)))
        from dataclasses import replace

        return replace(self, axes=tuple(axes), set={**self.set, **self.quick_set}, repeat=1)

    def cells(self) -> list[Cell]:
        """Every combination of axis values times every budget, each scenario validated.

        Raises
        ------
        SweepError
            The first cell whose scenario fails a check, naming the cell's values
            and the scenario key.
        """
        out: list[Cell] = []
        combos = list(itertools.product(*(a.values for a in self.axes)))
        for combo in combos:
            values = tuple((a.key, v) for a, v in zip(self.axes, combo, strict=True))
            sc = build_cell_scenario(self, dict(values))
            for b in self.budgets:
                out.append(Cell(len(out), values, b, sc))
        return out


def _num(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def expand_range(value: Any, source: str, key: str) -> tuple[Any, ...]:
    """An axis's values: a non-empty list, or an inclusive range table.

    ``{start, stop, num}`` gives ``num`` evenly spaced values (``num = 1``: start);
    ``{start, stop, step}`` gives ``start, start + step, ...`` up to ``stop``
    inclusive (integers stay integers).  Floats are rounded to 12 decimals so
    that 0.1 + 0.2 is written 0.3 in tables and hashes.
    """
    if isinstance(value, list):
        if not value:
            raise SweepError(source, f"axes.{key}", "an empty list")
        for v in value:
            if isinstance(v, dict):
                raise SweepError(source, f"axes.{key}", f"values must not be tables, got {v!r}")
        return tuple(value)
    if not isinstance(value, dict):
        raise SweepError(source, f"axes.{key}", f"must be a list or a range table, got {value!r}")
    allowed = {"start", "stop", "num", "step"}
    for k in value:
        if k not in allowed:
            raise SweepError(
                source, f"axes.{key}.{k}", "unknown key (valid: start, stop, num, step)"
            )
    for k in ("start", "stop"):
        if not _num(value.get(k)):
            raise SweepError(
                source, f"axes.{key}.{k}", f"missing or not a number: {value.get(k)!r}"
            )
    if ("num" in value) == ("step" in value):
        raise SweepError(source, f"axes.{key}", "a range needs exactly one of num and step")
    a, b = value["start"], value["stop"]
    if "num" in value:
        n = value["num"]
        if not isinstance(n, int) or isinstance(n, bool) or n < 1:
            raise SweepError(source, f"axes.{key}.num", f"must be a positive integer, got {n!r}")
        if n == 1:
            return (a,)
        vals = [a + (b - a) * i / (n - 1) for i in range(n)]
    else:
        s = value["step"]
        if not _num(s) or s <= 0 or b < a:
            raise SweepError(
                source, f"axes.{key}.step", f"needs step > 0 and stop >= start, got step {s!r}"
            )
        n = int(math.floor((b - a) / s + 1e-9)) + 1
        vals = [a + s * i for i in range(n)]
    if all(isinstance(x, int) for x in (a, b, value.get("step", 1))) and "step" in value:
        return tuple(int(v) for v in vals)
    return tuple(round(float(v), 12) for v in vals)


def _split(key: str) -> list[str | int]:
    return [int(p) if p.isdigit() else p for p in key.split(".")]


def set_path(data: dict[str, Any], key: str, value: Any, source: str, where: str) -> None:
    """Set dotted ``key`` in the scenario mapping ``data`` (tables and arrays created as needed).

    An array index may be the array's length (it appends a new table); a
    larger one is an error.  Unknown table keys are left for
    :func:`walkqp.mpc.scenario.parse_scenario` to refuse with its list of valid keys.
    """
    parts = _split(key)
    if not parts or any(p == "" for p in parts):
        raise SweepError(source, where, f"{key!r} is not a dotted key")
    node: Any = data
    for i, p in enumerate(parts):
        last = i == len(parts) - 1
        if isinstance(p, int):
            if not isinstance(node, list):
                raise SweepError(
                    source, where, f"{key}: {p} indexes something that is not an array"
                )
            if p > len(node):
                raise SweepError(
                    source, where, f"{key}: index {p} is past the end of an array of {len(node)}"
                )
            if p == len(node):
                node.append(value if last else ({} if isinstance(parts[i + 1], str) else []))
            elif last:
                node[p] = value
            node = node[p]
        else:
            if not isinstance(node, dict):
                raise SweepError(
                    source, where, f"{key}: {p!r} names a key of something that is not a table"
                )
            if last:
                node[p] = value
            else:
                nxt = parts[i + 1]
                if p not in node:
                    node[p] = [] if isinstance(nxt, int) or p == "pushes" else {}
                node = node[p]


def get_path(data: Mapping[str, Any], key: str) -> Any:
    """The value at dotted ``key`` in ``data``, or None when it is absent."""
    node: Any = data
    for p in _split(key):
        try:
            node = node[p]
        except (KeyError, IndexError, TypeError):
            return None
    return node


def build_cell_scenario(spec: SweepSpec, values: Mapping[str, Any]) -> Scenario:
    """The base scenario with the sweep's ``[set]`` and one cell's axis values applied.

    Polar pseudo-keys ``P.norm`` / ``P.angle_deg`` set the 2-vector at ``P`` to
    ``norm (cos a, sin a)``; a part that is not given keeps the base vector's
    (its Euclidean norm, its ``atan2`` angle).

    Raises
    ------
    SweepError
        Naming the sweep file, the cell and the scenario key that failed.
    """
    data = copy.deepcopy(spec.base_data)
    where_cell = ", ".join(f"{k}={v}" for k, v in values.items()) or "(no axes)"
    polar: dict[str, dict[str, float]] = {}
    for section, items in (("set", spec.set), ("axes", values)):
        for key, v in items.items():
            head, _, tail = key.rpartition(".")
            if tail in POLAR and head:
                if not _num(v):
                    raise SweepError(
                        spec.source, f"{section}.{key}", f"must be a number, got {v!r}"
                    )
                polar.setdefault(head, {})[tail] = float(v)
            else:
                set_path(data, key, v, spec.source, f"{section}.{key}")
    for head, part in polar.items():
        old = get_path(data, head)
        if old is None:
            old = [0.0, 0.0]
        if not (isinstance(old, list | tuple) and len(old) == 2 and all(_num(x) for x in old)):
            raise SweepError(
                spec.source, f"axes.{head}", f"polar keys need a 2-vector, found {old!r}"
            )
        norm = part.get("norm", math.hypot(*old))
        ang = part.get("angle_deg", math.degrees(math.atan2(old[1], old[0])))
        vec = [
            round(norm * math.cos(math.radians(ang)), 12),
            round(norm * math.sin(math.radians(ang)), 12),
        ]
        set_path(data, head, vec, spec.source, f"axes.{head}")
    data["name"] = spec.name
    try:
        return parse_scenario(data, f"{spec.source} [cell {where_cell}]")
    except ScenarioError as exc:
        raise SweepError(exc.source, exc.key, str(exc).split(": ", 2)[-1]) from None


def _resolve_base(base: str, source: str) -> tuple[str, dict[str, Any]]:
    """The base scenario's path and raw TOML mapping (built-in name, or path near the sweep file)."""
    here = Path(source).parent
    candidates = [Path(base), here / base, SCENARIO_DIR / f"{base}.toml"]
    for p in candidates:
        if p.suffix == ".toml" and p.is_file():
            try:
                return str(p), tomllib.loads(p.read_text())
            except tomllib.TOMLDecodeError as exc:
                raise SweepError(str(p), "toml", str(exc)) from None
    raise SweepError(source, "base", f"no scenario {base!r} (a built-in name or a .toml path)")


def parse_sweep(data: Mapping[str, Any], source: str = "<sweep>") -> SweepSpec:
    """Validate a sweep mapping (module docstring) and every one of its cells.

    Raises
    ------
    SweepError
        Naming ``source`` and the key; nothing has run.
    """
    from walkqp.bench.solversets import PROFILES, SolverSetError, load_solver_set

    for key in data:
        if key not in _TOP:
            raise SweepError(source, key, f"unknown key (valid: {', '.join(sorted(_TOP))})")
    if not isinstance(data.get("base"), str):
        raise SweepError(source, "base", "missing or not a string (a scenario name or path)")
    base_path, base_data = _resolve_base(data["base"], source)
    mode = data.get("mode", "closed-loop")
    if mode not in MODES:
        raise SweepError(source, "mode", f"{mode!r} (valid: {', '.join(MODES)})")
    solvers = data.get("solvers", "paper")
    if not isinstance(solvers, str):
        raise SweepError(source, "solvers", f"must be a solver set name or path, got {solvers!r}")
    if solvers.endswith(".toml") and not Path(solvers).is_absolute():
        near = Path(source).parent / solvers
        solvers = str(near) if near.exists() else solvers
    try:
        load_solver_set(solvers)
    except SolverSetError as exc:
        raise SweepError(source, "solvers", str(exc)) from None
    settings = data.get("settings")
    if settings is not None:
        if not isinstance(settings, list) or not settings:
            raise SweepError(source, "settings", "must be a non-empty list of profiles")
        for s in settings:
            if s not in PROFILES:
                raise SweepError(
                    source, "settings", f"unknown profile {s!r} (valid: {', '.join(PROFILES)})"
                )
        settings = tuple(sorted(settings, key=PROFILES.index))
    budgets_raw = data.get("budgets", ["none"])
    if not isinstance(budgets_raw, list) or not budgets_raw:
        raise SweepError(source, "budgets", "must be a non-empty list of budgets")
    budgets = tuple(parse_budget(b, source, f"budgets[{i}]") for i, b in enumerate(budgets_raw))
    if len({b.text for b in budgets}) != len(budgets):
        raise SweepError(source, "budgets", "a budget is listed twice")
    repeat = data.get("repeat", 1)
    if not isinstance(repeat, int) or isinstance(repeat, bool) or repeat < 1:
        raise SweepError(source, "repeat", f"must be a positive integer, got {repeat!r}")
    tl = data.get("time_limit", 1.0)
    if not _num(tl) or tl <= 0:
        raise SweepError(source, "time_limit", f"must be a positive number of seconds, got {tl!r}")
    set_table = data.get("set", {})
    if not isinstance(set_table, dict):
        raise SweepError(source, "set", "must be a table of dotted keys")
    axes_raw = data.get("axes", {})
    if not isinstance(axes_raw, dict):
        raise SweepError(source, "axes", "must be a table of dotted keys")
    axes = []
    for key, value in axes_raw.items():
        if isinstance(value, dict) and not ({"start", "stop"} & set(value)):
            raise SweepError(
                source, f"axes.{key}", 'a nested table: quote dotted keys, e.g. "mpc.alpha" = [...]'
            )
        axes.append(Axis(key, expand_range(value, source, key)))
    for key, value in set_table.items():
        if isinstance(value, dict):
            raise SweepError(
                source, f"set.{key}", 'a nested table: quote dotted keys, e.g. "run.windows" = 40'
            )
    quick = data.get("quick", {})
    if not isinstance(quick, dict):
        raise SweepError(source, "quick", "must be a table")
    for k in quick:
        if k not in ("values", "set"):
            raise SweepError(source, f"quick.{k}", "unknown key (valid: set, values)")
    qv = quick.get("values", 2)
    if not isinstance(qv, int) or isinstance(qv, bool) or qv < 1:
        raise SweepError(source, "quick.values", f"must be a positive integer, got {qv!r}")
    qset = quick.get("set", {})
    if not isinstance(qset, dict):
        raise SweepError(source, "quick.set", "must be a table of dotted keys")
    spec = SweepSpec(
        name=str(data.get("name", Path(source).stem)),
        description=str(data.get("description", "")),
        source=source,
        base=base_path,
        base_data=base_data,
        mode=mode,
        solvers=solvers,
        settings=settings,
        budgets=budgets,
        repeat=repeat,
        time_limit=float(tl),
        set=dict(set_table),
        axes=tuple(axes),
        quick_values=qv,
        quick_set=dict(qset),
    )
    spec.cells()  # every cell's scenario is checked before anything runs
    spec.quick().cells()
    return spec


def load_sweep(name_or_path: str | Path) -> SweepSpec:
    """A built-in sweep by name (``sweeps/NAME.toml``) or a sweep file by path."""
    path = Path(name_or_path)
    if not path.suffix and not path.exists():
        path = SWEEPS_DIR / f"{name_or_path}.toml"
    source = str(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        builtin = ", ".join(sorted(p.stem for p in SWEEPS_DIR.glob("*.toml")))
        raise SweepError(source, "file", f"no such sweep file (built-in: {builtin})") from None
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(source, "toml", str(exc)) from None
    return parse_sweep(data, source)


# ------------------------------------------------------------------ tasks


@dataclass(frozen=True)
class Task:
    """One (cell, backend group): what a Dask worker runs.

    ``combos`` are (backend, variant, settings, extra settings) of one backend.
    ``task_id`` is a stable hash of everything that determines the rows (the
    resolved scenario TOML, the axis values, the budget, the group, mode,
    repeat and time limit), so a resumed sweep recognises finished tasks and a
    changed sweep does not reuse stale ones.
    """

    task_id: str
    sweep: str
    cell_index: int
    values: tuple[tuple[str, Any], ...]
    budget: str
    scenario: Scenario
    backend: str
    combos: tuple[tuple[str, str, str, tuple[tuple[str, Any], ...]], ...]
    mode: str
    repeat: int
    time_limit: float

    @property
    def label(self) -> str:
        parts = [f"{k}={v}" for k, v in self.values]
        return f"{self.backend} [{', '.join(parts + ['budget=' + self.budget])}]"


def task_hash(payload: Mapping[str, Any]) -> str:
    """First 20 hex digits of the SHA-256 of the canonical JSON of ``payload``."""
    text = json.dumps(payload, sort_keys=True, default=repr, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def make_tasks(
    spec: SweepSpec, cells: Sequence[Cell] | None = None
) -> tuple[list[Task], list[str]]:
    """Every (cell, backend group) of a sweep, and the solver set's skip notes.

    Raises
    ------
    SweepError
        The solver set names an unknown backend or variant.
    """
    from walkqp.bench.plan import Combination, expand
    from walkqp.bench.solversets import load_solver_set

    sset = load_solver_set(spec.solvers)
    settings = spec.settings or sset.settings
    try:
        combos, notes = expand(sset, settings)
    except (KeyError, ValueError) as exc:
        raise SweepError(spec.source, "solvers", str(exc.args[0] if exc.args else exc)) from None
    groups: dict[str, list[Combination]] = {}
    for c in combos:
        groups.setdefault(c.backend, []).append(c)
    tasks = []
    for cell in spec.cells() if cells is None else cells:
        toml = to_toml(cell.scenario)
        for backend, group in groups.items():
            gc = tuple(
                (c.backend, c.variant, c.settings, tuple(sorted(_task_extra(c).items())))
                for c in group
            )
            payload = {
                "sweep": spec.name,
                "scenario": toml,
                "values": [[k, v] for k, v in cell.values],
                "budget": cell.budget.text,
                "group": [list(x[:3]) + [list(map(list, x[3]))] for x in gc],
                "mode": spec.mode,
                "repeat": spec.repeat,
                "time_limit": spec.time_limit,
            }
            tasks.append(
                Task(
                    task_hash(payload),
                    spec.name,
                    cell.index,
                    cell.values,
                    cell.budget.text,
                    cell.scenario,
                    backend,
                    gc,
                    spec.mode,
                    spec.repeat,
                    spec.time_limit,
                )
            )
    return tasks, notes


#: Columns of every row after the axis columns (which come first, in file order).
def _task_extra(c: Any) -> dict[str, Any]:
    """A combination's extra settings as its task carries them, with its formulation.

    The formulation rides along only when it is not ``condensed``, so the
    task ids of condensed combinations are those of the runs before
    formulations existed (``--resume`` keeps their files).
    """
    form = getattr(c, "formulation", "condensed")
    return {**c.extra, **({"formulation": form} if form != "condensed" else {})}


ROW_COLUMNS = [
    "budget",
    "backend",
    "variant",
    "settings",
    "mode",
    "status",
    "recovered",
    "backend_failed",
    "windows_completed",
    "first_failure",
    "failure_reason",
    "max_zmp_violation_m",
    "max_com_deviation_m",
    "reference_status",
    "n_windows",
    "success_rate",
    "time_median_s",
    "time_p95_s",
    "iterations_mean",
    "n_active_mean",
    "n_active_max",
    "active_set_changes_mean",
    "guess_hit_rate",
    "changes_equal_active_rate",
    "N",
    "n_vars",
    "sweep",
    "cell",
    "task_id",
    "host",
    "worker_pid",
    "cpu",
    "cores",
    "python",
    "numpy",
    "blas",
    "env_id",
    "task_wall_s",
    "formulation",
]
