"""The HiGHS, PIQP and Gurobi hot adapters on real walking windows, and backend_info."""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from walkqp import backends as B
from walkqp.backends import info as BI

N_WINDOWS = 35  # a hot chain over >= 30 consecutive windows


def _available(backend: str, variant: str = "hot") -> bool:
    return (backend, variant) in B.available()


def chain(adapter, windows, repeats: int = 2, hot: bool = True):
    """Runner loop; with ``hot=False`` every window is solved without a previous outcome."""
    adapter.reset()
    prev = prev_qp = None
    outs = []
    for w in windows:
        reps = [adapter.solve(w.qp, prev, prev_qp) for _ in range(repeats)]
        out = reps[-1]
        adapter.commit(w.qp, out)
        outs.append(reps)
        if hot:
            prev, prev_qp = (out, w.qp) if out.found else (None, None)
    return outs


def objective(qp, x) -> float:
    return float(0.5 * x @ qp.P @ x + qp.q @ x)


@pytest.fixture(scope="module")
def nominal_windows(rollouts):
    return rollouts("nominal").windows[:N_WINDOWS]


@pytest.fixture(scope="module")
def fast_windows(rollouts):
    return rollouts("fast").windows[:N_WINDOWS]


HOT = [b for b in ("highs", "piqp", "gurobi") if _available(b)]


@pytest.mark.parametrize("backend", HOT)
@pytest.mark.parametrize("scenario", ["nominal_windows", "fast_windows"])
def test_hot_chain_matches_reference(backend, scenario, request):
    windows = request.getfixturevalue(scenario)
    assert len(windows) == N_WINDOWS
    outs = chain(B.make_adapter(backend, "hot", "high_accuracy"), windows)
    for w, reps in zip(windows, outs, strict=True):
        out = reps[-1]
        assert out.found and out.status == "optimal", (backend, w.qp.index, out.reason)
        assert np.max(np.abs(out.x - w.x)) < 1e-6, (backend, w.qp.index)
        fr = objective(w.qp, w.x)
        assert abs(objective(w.qp, out.x) - fr) <= 1e-8 * max(1.0, abs(fr))
        assert np.max(w.qp.G @ out.x - w.qp.h) < 1e-7
        if w.qp.n_eq:
            assert np.max(np.abs(w.qp.A @ out.x - w.qp.b)) < 1e-7
        assert out.z.shape == (w.qp.n_ineq,) and np.all(out.z >= -1e-6)
        # repeatable: the second repeat starts from the same previous window
        assert reps[0].iterations == out.iterations
        np.testing.assert_allclose(reps[0].x, out.x, rtol=0, atol=1e-9)
        assert out.solve_s > 0 and out.wall_s >= out.solve_s


@pytest.mark.skipif(not _available("highs"), reason="highspy not installed")
def test_highs_hot_starts_from_previous_window(nominal_windows):
    opts = {"no_previous": "phase1"}  # windows without previous: HiGHS' own phase 1
    ad = B.make_adapter("highs", "hot", "high_accuracy", extra_settings=opts)
    hot = [r[-1] for r in chain(ad, nominal_windows, repeats=1)]
    cold = [r[-1] for r in chain(ad, nominal_windows, repeats=1, hot=False)]
    assert [o.info["start"] for o in cold] == ["cold"] * N_WINDOWS
    assert hot[0].info["start"] == "cold"
    assert all(o.info["start"] in ("shifted", "eq14") for o in hot[1:])
    assert not any(o.info.get("fallback") for o in hot)
    fewer = sum(h.iterations < c.iterations for h, c in zip(hot[1:], cold[1:], strict=True))
    assert fewer >= 0.9 * (N_WINDOWS - 1), [
        (h.iterations, c.iterations) for h, c in zip(hot, cold, strict=True)
    ]
    assert sum(o.iterations for o in hot[1:]) < 0.2 * sum(o.iterations for o in cold[1:])
    # the model (columns, Hessian) is kept: set up on the first window only
    assert [o.info["setup"] for o in hot] == [True] + [False] * (N_WINDOWS - 1)
    for h, c in zip(hot, cold, strict=True):
        np.testing.assert_allclose(h.x, c.x, rtol=0, atol=1e-6)


@pytest.mark.skipif(not _available("highs"), reason="highspy not installed")
def test_highs_hot_working_set_is_the_reference_active_set(nominal_windows):
    outs = chain(B.make_adapter("highs", "hot", "high_accuracy"), nominal_windows, repeats=1)
    for w, (out,) in zip(nominal_windows, outs, strict=True):
        assert set(out.working_set.tolist()) == set(np.asarray(w.active).tolist()), w.qp.index


@pytest.mark.skipif(not _available("piqp"), reason="piqp not installed")
def test_piqp_hot_keeps_its_setup(nominal_windows):
    hot = [r[-1] for r in chain(B.make_adapter("piqp", "hot", "high_accuracy"), nominal_windows, 1)]
    cold = [r[-1] for r in chain(B.make_adapter("piqp", "cold", "high_accuracy"), nominal_windows)]
    assert [o.info["setup"] for o in hot] == [True] + [False] * (N_WINDOWS - 1)
    cap = hot[0].info["capacity"]
    assert all(o.info["capacity"] == cap for o in hot)
    assert cap > max(w.qp.n_ineq for w in nominal_windows) - 1
    # no warm start: an interior-point solve from PIQP's own initial point,
    # the same iteration counts as cold to within the padding rows' effect
    for h, c in zip(hot, cold, strict=True):
        assert abs(h.iterations - c.iterations) <= 3, (h.iterations, c.iterations)
        np.testing.assert_allclose(h.x, c.x, rtol=0, atol=1e-6)


@pytest.mark.skipif(not _available("gurobi"), reason="gurobipy missing or license refused")
def test_gurobi_hot_starts_from_previous_basis(nominal_windows):
    ad = B.make_adapter("gurobi", "hot", "high_accuracy", extra_settings={"no_previous": "crash"})
    hot = [r[-1] for r in chain(ad, nominal_windows, repeats=1)]
    cold = [r[-1] for r in chain(ad, nominal_windows, repeats=1, hot=False)]
    assert [o.info["basis_start"] for o in hot] == ["crash"] + ["shifted"] * (N_WINDOWS - 1)
    assert [o.info["basis_start"] for o in cold] == ["crash"] * N_WINDOWS
    fewer = sum(h.iterations < c.iterations for h, c in zip(hot[1:], cold[1:], strict=True))
    assert fewer >= 0.9 * (N_WINDOWS - 1)
    assert sum(o.iterations for o in hot[1:]) < 0.1 * sum(o.iterations for o in cold[1:])


def test_gurobi_license_refusal_is_a_skip_note(monkeypatch):
    pytest.importorskip("gurobipy")
    from walkqp.backends import gurobi as gurobi_adapter

    monkeypatch.setattr(gurobi_adapter, "_CHECKED", ["Gurobi license refused: test"])
    ok, skipped = B.list_backends()
    assert ("gurobi", "cold") not in ok and ("gurobi", "hot") not in ok
    notes = {(b, v): why for b, v, why in skipped}
    assert notes[("gurobi", "hot")] == "Gurobi license refused: test"
    assert notes[("gurobi", "cold")] == "Gurobi license refused: test"
    with pytest.raises(B.BackendUnavailableError, match="license refused"):
        B.make_adapter("gurobi", "hot")


# --------------------------------------------------------------------------
# backend_info
# --------------------------------------------------------------------------


def test_backend_info_covers_every_registered_backend():
    registered = {b for b, _v in B.available()} | {b for b, _v, _r in B.list_backends()[1]}
    for b in registered:
        bi = BI.info(b)
        assert bi is not None, b
        assert bi.license and bi.package and bi.method, b
    for b, v in B.available():
        assert BI.installed_version(b), b
        if v == "hot":
            assert BI.info(b).hot, b
    rows = {r["backend"]: r for r in BI.backend_table()}
    assert set(rows) == registered
    for b, v in B.available():
        assert v in rows[b]["variants"].split(","), (b, v)
    # the native time budget is the name the adapters pass as time limit
    for b, name in B.NATIVE_TIME_LIMIT.items():
        assert BI.info(b).time_budget.split(", ")[0] in (name, "cputime"), b


def _settings_names(backend: str) -> set[str] | None:
    """Option names accepted by the installed solver's Python API, where they can be read."""
    if backend == "piqp":
        import piqp

        return set(dir(piqp.DenseSolver().settings))
    if backend == "clarabel":
        import clarabel

        return set(dir(clarabel.DefaultSettings()))
    if backend == "qpalm":
        import qpalm

        return set(dir(qpalm.Settings()))
    if backend == "proxqp":
        from proxsuite import proxqp

        return set(dir(proxqp.Settings()))
    if backend == "pyqpmad":
        import pyqpmad

        return set(dir(pyqpmad.SolverParameters()))
    if backend == "qtqp":
        import qtqp

        return set(inspect.signature(qtqp.QTQP.solve).parameters)
    if backend == "sip":
        import sip_qp_python as sip

        return set(dir(sip.Settings().sip)) | {"time_limit"}  # time_limit: a Solver argument
    if backend == "highs":
        import highspy

        h = highspy.Highs()
        names = set()
        for k in ("qp_iteration_limit", "time_limit"):
            if h.getOptionValue(k)[0] == highspy.HighsStatus.kOk:
                names.add(k)
        return names
    if backend == "gurobi":
        import gurobipy as gp

        from walkqp.backends.gurobi import gurobi_unavailable

        if gurobi_unavailable():
            return None
        names = set()
        with gp.Env(params={"OutputFlag": 0}) as env, gp.Model(env=env) as m:
            for k in ("IterationLimit", "BarIterLimit", "TimeLimit"):
                try:
                    m.getParamInfo(k)
                    names.add(k)
                except gp.GurobiError:
                    pass
        return names
    return None


@pytest.mark.parametrize(
    "backend",
    ["piqp", "clarabel", "qpalm", "proxqp", "pyqpmad", "qtqp", "sip", "highs", "gurobi"],
)
def test_budget_option_names_exist_in_the_solver_api(backend):
    if not any(b == backend for b, _v in B.available()):
        pytest.skip(f"{backend} not installed")
    names = _settings_names(backend)
    if names is None:
        pytest.skip(f"{backend}: options not readable")
    bi = BI.info(backend)
    for field in (bi.iteration_budget, bi.time_budget):
        for opt in filter(None, field.split(", ")):
            assert opt in names, (backend, opt)


def test_list_prints_versions_budgets_and_licenses(capsys):
    from walkqp.cli import main

    assert main(["list"]) == 0
    out = capsys.readouterr().out
    lines = {line.split()[0]: line for line in out.splitlines()[3:] if line.startswith("  ")}
    for b, _v in B.available():
        line = lines[b]
        assert BI.installed_version(b) in line
        assert BI.info(b).license.split()[0] in line
    if _available("highs"):
        assert "qp_iteration_limit" in lines["highs"] and "time_limit" in lines["highs"]


def test_report_backend_section_from_the_run_environment():
    from walkqp.report.index import _backend_section

    rows = BI.backend_table()
    lines = _backend_section({"backends": rows})
    assert lines[0] == "## Backends"
    body = [line for line in lines if line.startswith("| ") and not line.startswith("| backend")]
    assert len(body) == len(rows)
    for r, line in zip(rows, body, strict=True):
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert cells[0] == r["backend"] and cells[1] == r["version"]
        assert cells[4] == r["iterations"] and cells[5] == r["time"] and cells[6] == r["license"]
    assert _backend_section({}) == []  # runs recorded before the table existed


@pytest.mark.skipif(not _available("highs"), reason="highspy not installed")
def test_highs_time_limit_is_per_solve_not_cumulative(nominal_windows):
    # HiGHS' time_limit is checked against the Highs object's run clock, which
    # adds up over runs: a persistent object must re-arm it before each run.
    limit = 0.25
    opts = {"no_previous": "phase1"}
    ad = B.make_adapter("highs", "hot", "high_accuracy", time_limit=limit, extra_settings=opts)
    ad.reset()
    for _ in range(3):
        for w in nominal_windows:
            out = ad.solve(w.qp, None, None)  # phase 1 + tens of QP iterations each
            assert out.found, (w.qp.index, out.status, out.reason)
    assert ad._h.getRunTime() > 2 * limit  # the runs did add up beyond the limit


def test_gurobi_runs_on_one_thread_in_every_profile():
    for profile in B.PROFILES:
        assert B.solver_settings("gurobi", profile)["Threads"] == 1
    assert B.solver_settings("gurobi", "default", None, {"Threads": 2})["Threads"] == 2
    assert B.solver_settings("gurobi", "default", 0.02)["TimeLimit"] == 0.02


@pytest.mark.skipif(not _available("highs"), reason="highspy not installed")
def test_highs_without_previous_starts_from_the_eq14_point(nominal_windows):
    ad = B.make_adapter("highs", "hot", "high_accuracy")
    eq14 = [r[-1] for r in chain(ad, nominal_windows, repeats=1, hot=False)]
    ph1 = B.make_adapter("highs", "hot", "high_accuracy", extra_settings={"no_previous": "phase1"})
    phase1 = [r[-1] for r in chain(ph1, nominal_windows, repeats=1, hot=False)]
    assert [o.info["start"] for o in eq14] == ["eq14_empty"] * N_WINDOWS
    for w, a, b in zip(nominal_windows, eq14, phase1, strict=True):
        assert a.found and np.max(np.abs(a.x - w.x)) < 1e-6, w.qp.index
        assert set(a.working_set.tolist()) == set(np.asarray(w.active).tolist())
        # one iteration per row it adds: at most a few more than the active set
        assert a.iterations < b.iterations, (w.qp.index, a.iterations, b.iterations)


@pytest.mark.skipif(not _available("gurobi"), reason="gurobipy missing or license refused")
@pytest.mark.parametrize("scenario", ["nominal_windows", "fast_windows"])
def test_gurobi_without_previous_starts_unconstrained(scenario, request):
    windows = request.getfixturevalue(scenario)[:12]
    ad = B.make_adapter("gurobi", "hot", "high_accuracy")
    free = [r[-1] for r in chain(ad, windows, repeats=1, hot=False)]
    crash = B.make_adapter(
        "gurobi", "hot", "high_accuracy", extra_settings={"no_previous": "crash"}
    )
    ref = [r[-1] for r in chain(crash, windows, repeats=1, hot=False)]
    assert [o.info["basis_start"] for o in free] == ["unconstrained"] * len(windows)
    for w, a, b in zip(windows, free, ref, strict=True):
        assert a.found and np.max(np.abs(a.x - w.x)) < 1e-6, w.qp.index
        assert a.iterations < b.iterations, (w.qp.index, a.iterations, b.iterations)
