"""Deliberately broken backends for the runner's fault tests (module:function callables)."""

from __future__ import annotations

import time

import numpy as np

from walkqp.backends import SolveOutcome


class _Fake:
    def __init__(self, variant, settings, mode):
        self.variant, self.mode = variant, mode
        self.backend = f"fake_{mode}"
        self.settings_profile = (settings or {}).get("settings_profile", "default")

    def reset(self):
        pass

    def commit(self, qp, outcome):
        pass

    def solve(self, qp, previous, previous_qp):
        if self.mode == "raise":
            raise RuntimeError("this backend always crashes")
        if self.mode == "hang":
            time.sleep(60)
        x = np.full(qp.n_vars, np.nan)
        return SolveOutcome(
            x=x,
            y=None,
            z=None,
            status="optimal",
            found=True,
            solve_s=1e-6,
            build_s=None,
            wall_s=1e-6,
            iterations=1,
            active_set_changes=None,
            n_active=None,
            working_set=None,
        )


def raising(variant, settings):
    return _Fake(variant, settings, "raise")


def nan(variant, settings):
    return _Fake(variant, settings, "nan")


def hanging(variant, settings):
    return _Fake(variant, settings, "hang")


class _Recorder(_Fake):
    """Solves nothing; appends ``<name>/<profile> <window>`` to a log file at every solve."""

    def __init__(self, variant, settings):
        super().__init__(variant, settings, "record")
        self.log, self.name = settings["log"], settings["name"]

    def solve(self, qp, previous, previous_qp):
        with open(self.log, "a") as fh:
            fh.write(f"{self.name}/{self.settings_profile} {qp.index}\n")
        out = super().solve(qp, previous, previous_qp)
        out.x = np.zeros(qp.n_vars)
        return out


def recording(variant, settings):
    return _Recorder(variant, settings)


class _Nothing(_Fake):
    """Stops at its budget and hands back nothing (no x): the controller must fall back."""

    def solve(self, qp, previous, previous_qp):
        out = SolveOutcome.failure("iteration_limit", "stopped by its budget, no iterate")
        out.iterations = 1
        out.solve_s = out.wall_s = 1e-6
        return out


def nothing(variant, settings):
    return _Nothing(variant, settings, "nothing")
