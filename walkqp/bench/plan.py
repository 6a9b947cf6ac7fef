"""What a run does: the (backend, variant, settings, formulation) combinations of a solver set and the run's options."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

from walkqp import backends
from walkqp.backends.formulations import mode, why_not
from walkqp.bench.solversets import SolverSet, SolverSetError
from walkqp.mpc.forms import CONDENSED
from walkqp.mpc.scenario import Scenario


@dataclass(frozen=True)
class Combination:
    """One (backend, variant, settings profile, formulation) to run, with extra settings.

    ``formulation`` is the form of the window QP the adapter is handed
    (:mod:`walkqp.mpc.forms`; ``"condensed"`` by default).
    """

    backend: str
    variant: str
    settings: str
    extra: dict[str, Any] = field(default_factory=dict, hash=False, compare=False)
    formulation: str = CONDENSED

    @property
    def key(self) -> tuple[str, str, str, str]:
        return (self.backend, self.variant, self.settings, self.formulation)

    @property
    def label(self) -> str:
        """``backend (variant)``, with the formulation when it is not the condensed one."""
        f = "" if self.formulation == CONDENSED else f", {self.formulation}"
        return f"{self.backend} ({self.variant}{f})"


@dataclass
class RunConfig:
    """What a run does besides the scenario and solver set."""

    settings: Sequence[str] = ("high_accuracy", "default")
    repeat: int = 5
    repeat_budget_s: float = 0.01
    windows: Sequence[int] | None = None
    mode: str = "replay"
    time_limit: float = 1.0
    resume: bool = False
    progress: bool = True
    isolate: bool = True
    jobs: int = 1
    #: backends timed in rounds, pinned, one at a time (the solver set's ``timed``)
    timed: Sequence[str] = ()
    #: rounds of the timed backends (the solver set's ``rounds``, or ``--rounds``)
    rounds: int = 1
    #: closed loop: per-step budgets (walkqp.backends.budget.Budget), each run
    #: for every combination; empty = no budget (a failed solve ends the rollout)
    budgets: Sequence[Any] = ()
    #: replay: a combination whose first K windows all went over ``time_limit`` is
    #: not solved on the others (their rows say so, status ``skipped``); 0 = never
    give_up_after: int = 0


def expand(solver_set: SolverSet, settings: Iterable[str]) -> tuple[list[Combination], list[str]]:
    """The combinations a solver set asks for, and a note per skipped one.

    ``backend = "*"`` means every installed qpsolvers backend; a variant the
    backend does not have is skipped silently for ``*`` and with a note
    otherwise; a backend that is not installed is skipped with a note.  A
    formulation the (backend, variant) cannot take
    (:func:`walkqp.backends.formulations.why_not`) is refused with
    :class:`walkqp.bench.solversets.SolverSetError` naming the file (the CLI
    exits 2); for ``*`` it is skipped with a note.  A user callable takes
    every formulation (it is handed what the formulation names).
    """
    available = set(backends.available())
    _, skipped = backends.list_backends()
    why = {(b, v): r for b, v, r in skipped}
    combos: list[Combination] = []
    notes: list[str] = []
    seen: set[tuple[str, str, str, str]] = set()
    for entry in solver_set.entries:
        if entry.callable:
            names = [entry.callable]
        elif entry.backend == "*":
            names = [b for b in backends.QPSOLVERS_BACKENDS]
        else:
            names = [backends._ALIASES.get(entry.backend, entry.backend)]
            known = {b for b, _ in backends._REGISTRY}
            if names[0] not in known:
                raise KeyError(
                    f"{solver_set.source}: unknown backend {entry.backend!r}; valid backends: {', '.join(sorted(known))}"
                )
        for name in names:
            for v in entry.variants:
                if entry.callable:
                    pairs_ok = True
                else:
                    if (name, v) not in backends._REGISTRY:
                        if entry.backend != "*":
                            raise ValueError(
                                f"{solver_set.source}: backend {name!r} has no variant {v!r}; valid variants: {', '.join(backends.variants(name))}"
                            )
                        continue
                    pairs_ok = (name, v) in available
                if not pairs_ok:
                    notes.append(f"skipped {name} ({v}): {why.get((name, v), 'not installed')}")
                    continue
                for f in entry.formulations:
                    reason = None if entry.callable else why_not(name, v, f)
                    if reason is not None:
                        if entry.backend == "*":
                            notes.append(f"skipped {name} ({v}, {f}): {reason}")
                            continue
                        raise SolverSetError(
                            f"{solver_set.source}: backend {name!r} variant {v!r}: formulation"
                            f" {f!r} is not available: {reason}"
                        )
                    for s in settings:
                        c = Combination(
                            name if not entry.callable else entry.backend,
                            v,
                            s,
                            {
                                **entry.settings,
                                **({"callable": entry.callable} if entry.callable else {}),
                            },
                            f,
                        )
                        if c.key not in seen:
                            seen.add(c.key)
                            combos.append(c)
    return combos, list(dict.fromkeys(notes))


def for_scenario(
    combos: Sequence[Combination], scenario: Scenario
) -> tuple[list[Combination], list[str]]:
    """The combinations that can run on ``scenario``'s windows, and a note per dropped one.

    A free-footstep window (``mpc.footsteps = "free"``, :mod:`walkqp.mpc.freesteps`)
    has its step positions as variables beside the jerks: it exists in the condensed
    form only (the stage description :func:`walkqp.mpc.ocp.describe` is of a
    predefined plan).  So on such a scenario every combination on another form, and
    every backend that assembles its own stage form (HPIPM), is left out with a note
    instead of failing each of its windows.
    """
    if scenario.mpc.footsteps != "free":
        return list(combos), []
    keep: list[Combination] = []
    notes: list[str] = []
    for c in combos:
        if c.formulation != CONDENSED or mode(c.backend, c.variant) == "own":
            notes.append(
                f"{scenario.name}: skipped {c.label}, {c.settings}: free-footstep windows "
                "exist in the condensed form only"
            )
        else:
            keep.append(c)
    return keep, list(dict.fromkeys(notes))
