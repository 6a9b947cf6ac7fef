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


class _Liar:
    """Solves with quadprog (a correct answer), then sleeps and reports a tiny time.

    ``settings["sleep"]`` seconds (default 0.3) are spent inside ``solve`` after
    the real solve; ``solve_s``, ``wall_s`` and ``build_s`` are reported as
    10 us, and ``harness_s`` is set to the same lie (the harness must overwrite it).
    """

    def __init__(self, variant, settings):
        from walkqp.backends import make_adapter

        self.inner = make_adapter("quadprog", "cold", settings.get("settings_profile", "default"))
        self.sleep = float(settings.get("sleep", 0.3))
        self.backend, self.variant = "fake_liar", variant
        self.settings_profile = settings.get("settings_profile", "default")

    def reset(self):
        self.inner.reset()

    def commit(self, qp, outcome):
        pass

    def solve(self, qp, previous, previous_qp):
        out = self.inner.solve(qp, previous, previous_qp)
        time.sleep(self.sleep)
        out.solve_s = out.wall_s = 1e-5
        out.build_s = 0.0
        out.harness_s = 1e-5
        return out


def lying(variant, settings):
    return _Liar(variant, settings)


class _Slow(_Liar):
    """Sleeps like :class:`_Liar` but reports its time honestly (its wall_s covers the sleep)."""

    def solve(self, qp, previous, previous_qp):
        t0 = time.perf_counter()
        out = self.inner.solve(qp, previous, previous_qp)
        time.sleep(self.sleep)
        out.wall_s = time.perf_counter() - t0
        return out


def slow(variant, settings):
    return _Slow(variant, settings)


class _Nothing(_Fake):
    """Stops at its budget and hands back nothing (no x): the controller must fall back."""

    def solve(self, qp, previous, previous_qp):
        out = SolveOutcome.failure("iteration_limit", "stopped by its budget, no iterate")
        out.iterations = 1
        out.solve_s = out.wall_s = 1e-6
        return out


def nothing(variant, settings):
    return _Nothing(variant, settings, "nothing")


class _StructureProbe(_Fake):
    """Says, in its reason, whether the window it got carries the row structure, and whose Pzu."""

    def solve(self, qp, previous, previous_qp):
        out = super().solve(qp, previous, previous_qp)
        st = qp.structure
        if st is None:
            out.reason = "no structure"
        else:
            same = st.Pzu is qp.precomputed.pred.Pzu and st.Pzs is qp.precomputed.pred.Pzs
            out.reason = f"structure m={st.m} shared={same}"
        return out


def structure_probe(variant, settings):
    return _StructureProbe(variant, settings, "probe")


class _ProcessRecorder(_Fake):
    """Solves nothing; appends ``<name> <round-free pid> <affinity> <window>`` at every solve.

    The pid and the CPU affinity are the worker process's, so a test can see
    which process (and on which cores) solved each window.
    """

    def __init__(self, variant, settings):
        super().__init__(variant, settings, "record")
        self.log, self.name = settings["log"], settings["name"]

    def solve(self, qp, previous, previous_qp):
        import os

        cores = ",".join(str(c) for c in sorted(os.sched_getaffinity(0)))
        with open(self.log, "a") as fh:
            fh.write(f"{self.name} {os.getpid()} {os.getppid()} {cores} {qp.index}\n")
        out = super().solve(qp, previous, previous_qp)
        out.x = np.zeros(qp.n_vars)
        return out


def process_recording(variant, settings):
    return _ProcessRecorder(variant, settings)


class _CommitCounter(_Fake):
    """Reports as ``iterations`` how many commits it received since the last reset."""

    def __init__(self, variant, settings):
        super().__init__(variant, settings, "count")
        self.commits = 0

    def reset(self):
        self.commits = 0

    def commit(self, qp, outcome):
        self.commits += 1

    def solve(self, qp, previous, previous_qp):
        out = super().solve(qp, previous, previous_qp)
        out.x = np.zeros(qp.n_vars)
        out.iterations = self.commits
        return out


def commit_counting(variant, settings):
    return _CommitCounter(variant, settings)


class _Sloppy(_Liar):
    """Solves with quadprog, then spoils the answer as ``settings["fault"]`` says.

    ``"zmp"``: x moved by 1e-6 across the most active ZMP row (``G_i x - h_i``
    becomes 1e-6 or more, multipliers kept: the KKT rule fails on the ZMP
    rows); ``"objective"``: the exact solution (quadprog) of the window with
    ``q`` shifted by 1e-3 ``max(1, |q|_inf)``, so feasible but not optimal,
    multipliers dropped: the rule without multipliers fails on the objective
    against the reference.
    """

    def __init__(self, variant, settings):
        super().__init__(variant, settings)
        self.fault = settings.get("fault", "zmp")
        self.backend = f"fake_{self.fault}"

    def solve(self, qp, previous, previous_qp):
        out = self.inner.solve(qp, previous, previous_qp)
        G, h = np.asarray(qp.G, dtype=float), np.asarray(qp.h, dtype=float)
        if self.fault == "zmp":
            i = int(np.argmax(out.z))
            out.x = out.x + 1e-6 * G[i] / float(G[i] @ G[i])  # G_i dx = 1e-6
            return out
        import quadprog

        P = qp.P.toarray() if hasattr(qp.P, "toarray") else np.asarray(qp.P, dtype=float)
        q = np.asarray(qp.q, dtype=float)
        q = q + 1e-3 * max(1.0, float(np.abs(q).max()))
        A = np.asarray(qp.A, dtype=float).reshape(-1, qp.n_vars) if qp.n_eq else None
        C = -G if A is None else np.vstack([A, -G])
        b = -h if A is None else np.concatenate([np.asarray(qp.b, dtype=float), -h])
        out.x = quadprog.solve_qp(P, -q, C.T, b, qp.n_eq)[0]
        out.y = out.z = None
        return out


def sloppy(variant, settings):
    return _Sloppy(variant, settings)


_WARMED = False


class _SlowFirstCall(_Fake):
    """Its first solve in a process takes 2.7 s (a kernel compiled on first use, as numba
    does with a cold cache); every later solve is instant and returns x = 0."""

    def __init__(self, variant, settings):
        super().__init__(variant, settings, "slow_first")

    def solve(self, qp, previous, previous_qp):
        global _WARMED
        if not _WARMED:
            time.sleep(2.7)
            _WARMED = True
        out = super().solve(qp, previous, previous_qp)
        out.x = np.zeros(qp.n_vars)
        return out


def slow_first_call(variant, settings):
    return _SlowFirstCall(variant, settings)
