"""Run the numerics tests under every OpenBLAS kernel this CPU can run (``make test-kernels``).

OpenBLAS's dynamic x86_64 build (the one numpy's and scipy's wheels bundle) picks
its kernel table from the CPU; ``OPENBLAS_CORETYPE`` forces one.  The solver's
verdicts must not depend on that choice (issue 22: a dependence verdict did), so
the tests that exercise the numerics (the solver, the hot start, the
structured/compiled agreement, the accuracy checks) are run once per kernel
table the machine can load:

1. each name OpenBLAS knows (:data:`KERNELS`) is probed in a subprocess that
   runs a numpy product and Cholesky factorisation and a scipy one (numpy and
   scipy bundle separate OpenBLAS copies) and reports, through threadpoolctl,
   which kernel each copy actually loaded;
2. a probe that dies by a signal (SIGILL: the CPU lacks the kernel's
   instructions, e.g. SkylakeX without AVX-512) or fails is skipped, with why;
3. names that load the same tables (OpenBLAS aliases many old ones, e.g.
   Prescott and Core2 to one table, and falls back from kernels the CPU
   cannot run, e.g. SapphireRapids to Haswell here) are run once, under the
   name of the kernel that loads if it was asked for, else the first such name;
4. pytest runs :data:`NUMERICS` under each distinct kernel; the summary says
   which kernels ran (with the names that loaded them), which were skipped and
   why, and the exit code is non-zero if any run failed or none ran.

Usage: ``python tests/kernels.py [--only NAME,...] [--probe-only] [-- PYTEST ARGS]``
(from the repository root; ``make test-kernels`` runs it with the venv's python).

``python tests/kernels.py --compare-bench DIR_A DIR_B`` compares two benchmark output
folders (the same ``walkqp-bench`` run under two kernels) on the non-timing columns of
each scenario's ``windows.csv`` (:data:`BENCH_COLUMNS`) and prints, per column, which
backends differ and on how many rows (exit 1 if any walkqp row differs).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

#: the core names of OpenBLAS's dynamic x86_64 build (driver/others/dynamic.c, 0.3.30),
#: in its order: all of them are tried
KERNELS = (
    "Katmai", "Coppermine", "Northwood", "Prescott", "Banias", "Atom", "Core2", "Penryn",
    "Dunnington", "Nehalem", "Athlon", "Opteron", "Opteron_SSE3", "Barcelona", "Nano",
    "Sandybridge", "Bobcat", "Bulldozer", "Piledriver", "Haswell", "Steamroller", "Excavator",
    "Zen", "SkylakeX", "Cooperlake", "SapphireRapids",
)  # fmt: skip

#: the numerics tests: solver (dense, QR, dependence), hot start, structured/compiled
#: agreement, resume, guess maps, and the accuracy checks of the backends against the
#: reference solutions
NUMERICS = (
    "tests/test_dependence.py",
    "tests/test_activeset.py",
    "tests/test_structured.py",
    "tests/test_compiled.py",
    "tests/test_resume.py",
    "tests/test_hotstart.py",
    "tests/test_guessmap.py",
    "tests/test_backends.py::test_high_accuracy_against_reference",
)

#: what a probe runs: BLAS and LAPACK through both libraries, then the loaded kernels
#: cases not run under a forced kernel, with why (printed with every run).  ECOS at the
#: high_accuracy tolerances (feastol = abstol = reltol = 1e-9) is at the edge of its
#: precision: under the Prescott table (OPENBLAS_CORETYPE=Prescott, Katmai, Core2, ...) it
#: stops with exit 10, "Close to optimal solution found", on window 3 of seq_eq (x
#: discarded by qpsolvers), and solves it to 2e-12 objective error under Haswell: which
#: window trips depends on the rounding of qpsolvers' conversion of P, not on walkqp.
DESELECT = (
    "tests/test_backends.py::test_high_accuracy_against_reference[ecos-cold-seq]",
    "tests/test_backends.py::test_high_accuracy_against_reference[ecos-cold-seq_eq]",
)
DESELECT_WHY = (
    "ECOS's high-accuracy check (1e-9 tolerances) is left to `make test`: under the Prescott "
    "table ECOS stops 'close to optimal' on one window, a limit of ECOS's precision"
)

PROBE = """
import json
import numpy as np
import scipy.linalg
import threadpoolctl
a = np.random.default_rng(0).standard_normal((64, 64))
s = a @ a.T + np.eye(64)
np.linalg.cholesky(s)
scipy.linalg.cho_factor(s)
scipy.linalg.blas.dgemm(1.0, a, a)
libs = [i for i in threadpoolctl.threadpool_info() if i.get("internal_api") == "openblas"]
print(json.dumps(sorted((i["filepath"].rsplit("/", 1)[-1], i.get("architecture")) for i in libs)))
"""


#: the columns of windows.csv that must not depend on the BLAS kernel for walkqp
BENCH_COLUMNS = ("status", "found", "success", "iterations", "active_set_changes", "n_active")
BENCH_KEY = ["window", "backend", "variant", "settings"]


def compare_bench(a: Path, b: Path) -> int:
    """Print the rows of two runs' windows.csv that differ on :data:`BENCH_COLUMNS`;
    return the number of differing walkqp rows."""
    import pandas as pd

    bad = 0
    scenarios = sorted(p.parent.name for p in a.glob("*/windows.csv"))
    if not scenarios:
        raise SystemExit(f"--compare-bench: no */windows.csv under {a}")
    for sc in scenarios:
        fa, fb = a / sc / "windows.csv", b / sc / "windows.csv"
        if not fb.exists():
            raise SystemExit(f"--compare-bench: {fb} missing (it is in {a})")
        ta, tb = pd.read_csv(fa), pd.read_csv(fb)
        m = ta.merge(tb, on=BENCH_KEY, suffixes=("_a", "_b"), how="outer", indicator=True)
        unpaired = int((m["_merge"] != "both").sum())
        print(f"{sc}: {len(ta)} and {len(tb)} rows, {unpaired} without a partner")
        m = m[m["_merge"] == "both"]
        for c in BENCH_COLUMNS:
            x, y = m[c + "_a"], m[c + "_b"]
            diff = ~((x == y) | (x.isna() & y.isna()))
            if not diff.any():
                print(f"  {c}: identical")
                continue
            d = m[diff]
            per = d.groupby(["backend", "variant"]).size().to_dict()
            print(f"  {c}: {int(diff.sum())} rows differ: {per}")
            if c == "iterations":
                delta = (d[c + "_a"] - d[c + "_b"]).abs()
                print(f"    |difference| from {delta.min():g} to {delta.max():g}")
            bad += int((d["backend"] == "walkqp").sum())
    return bad


@dataclass(frozen=True)
class Probe:
    """One kernel name's probe: ``loaded`` the (library, kernel) pairs, or None and why."""

    name: str
    loaded: tuple[tuple[str, str], ...] | None
    reason: str = ""


def probe(name: str, timeout: float = 120.0) -> Probe:
    """Load OpenBLAS with ``OPENBLAS_CORETYPE=name`` in a subprocess (module docstring)."""
    env = dict(os.environ, OPENBLAS_CORETYPE=name)
    try:
        p = subprocess.run(
            [sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, timeout=timeout
        )
    except subprocess.TimeoutExpired:
        return Probe(name, None, f"probe timed out after {timeout:.0f} s")
    if p.returncode < 0:
        sig = signal.Signals(-p.returncode).name
        why = " (the CPU lacks its instructions)" if sig == "SIGILL" else ""
        return Probe(name, None, f"probe died with {sig}{why}")
    if p.returncode != 0:
        last = (p.stderr.strip().splitlines() or ["no output"])[-1]
        return Probe(name, None, f"probe exited with {p.returncode}: {last}")
    try:
        pairs = json.loads(p.stdout.strip().splitlines()[-1])
    except (IndexError, ValueError):
        return Probe(name, None, f"probe printed no kernel report: {p.stdout[-200:]!r}")
    if not pairs:
        return Probe(name, None, "threadpoolctl found no OpenBLAS (not an OpenBLAS build)")
    return Probe(name, tuple((str(lib), str(arch)) for lib, arch in pairs))


def plan(probes: list[Probe]) -> tuple[dict[tuple, list[str]], list[Probe]]:
    """The distinct loaded kernel tables, each with the names that load it (run under the
    first), and the skipped probes."""
    groups: dict[tuple, list[str]] = {}
    skipped = []
    for pr in probes:
        if pr.loaded is None:
            skipped.append(pr)
        else:
            groups.setdefault(pr.loaded, []).append(pr.name)
    return groups, skipped


def loaded_name(loaded: tuple[tuple[str, str], ...]) -> str:
    """The kernel(s) a probe reported, e.g. ``Haswell`` (both libraries) or ``A / B``."""
    return " / ".join(sorted({arch for _, arch in loaded}))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", help="comma-separated kernel names to try (default: all)")
    ap.add_argument("--probe-only", action="store_true", help="probe and report, run no tests")
    ap.add_argument(
        "--compare-bench", nargs=2, metavar="DIR", type=Path, help=compare_bench.__doc__
    )
    ap.add_argument("pytest_args", nargs="*", help="extra pytest arguments (after --)")
    args = ap.parse_args(argv)
    if args.compare_bench:
        bad = compare_bench(*args.compare_bench)
        print(f"walkqp rows that differ: {bad}")
        return 1 if bad else 0
    root = Path(__file__).resolve().parent.parent
    names = KERNELS
    if args.only:
        names = tuple(n.strip() for n in args.only.split(",") if n.strip())
        unknown = sorted(set(names) - set(KERNELS))
        if unknown:
            ap.error(f"--only: unknown kernel name(s) {unknown}; known: {', '.join(KERNELS)}")
    t0 = time.perf_counter()
    probes = [probe(n) for n in names]
    groups, skipped = plan(probes)
    print(f"probed {len(probes)} OpenBLAS kernel names in {time.perf_counter() - t0:.0f} s")
    for pr in probes:
        got = loaded_name(pr.loaded) if pr.loaded else "-"
        print(f"  {pr.name:15s} loaded {got:25s} {pr.reason}")
    results = []
    if not args.probe_only:
        print(f"\nnot run under forced kernels: {', '.join(DESELECT)}\n  ({DESELECT_WHY})")
        for loaded, members in groups.items():
            # the name of the kernel that loads, when it was asked for by that name
            reported = {arch.lower() for _, arch in loaded}
            run = next((m for m in members if m.lower() in reported), members[0])
            env = dict(os.environ, OPENBLAS_CORETYPE=run)
            cmd = [sys.executable, "-m", "pytest", "-p", "no:cacheprovider", *NUMERICS]
            cmd += [f"--deselect={case}" for case in DESELECT]
            cmd += args.pytest_args
            print(f"\n=== OPENBLAS_CORETYPE={run} (loads {loaded_name(loaded)}) ===", flush=True)
            t = time.perf_counter()
            rc = subprocess.run(cmd, env=env, cwd=root).returncode
            results.append((run, loaded, members, rc, time.perf_counter() - t))
    print("\n=== numerics under OpenBLAS kernels: summary ===")
    for run, loaded, members, rc, dt in results:
        verdict = "passed" if rc == 0 else f"FAILED (pytest exit {rc})"
        also = ", ".join(m for m in members if m != run)
        also = f"; also requested as {also}" if also else ""
        print(f"  ran {run} (loaded {loaded_name(loaded)}{also}): {verdict} in {dt:.0f} s")
    for pr in skipped:
        print(f"  skipped {pr.name}: {pr.reason}")
    if args.probe_only:
        return 0 if groups else 1
    if not results:
        print("no kernel could be run", file=sys.stderr)
        return 1
    return 0 if all(r[3] == 0 for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
