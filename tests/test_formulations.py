"""Backends on the forms of the window QP: solver sets, planning, the runner's rows, warm starts."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from walkqp.backends.formulations import why_not
from walkqp.backends.warmstart import shift_primal
from walkqp.bench.plan import expand
from walkqp.bench.rows import COLUMNS, SUMMARY_COLUMNS
from walkqp.bench.solversets import SolverSetError, parse_solver_set
from walkqp.cli import main
from walkqp.mpc.forms import FormBuilder, to_condensed

ROOT = Path(__file__).resolve().parent.parent


def sset(*entries: str) -> dict:
    import tomllib

    return tomllib.loads('settings = ["high_accuracy"]\n' + "\n".join(entries))


def test_a_solver_set_names_the_formulations_of_an_entry():
    s = parse_solver_set(
        sset(
            '[[solver]]\nbackend = "osqp"\nvariants = ["cold", "hot"]\n'
            'formulations = ["condensed", "sparse", "partial:15"]',
            '[[solver]]\nbackend = "clarabel"\nformulation = "partial:05"',
            '[[solver]]\nbackend = "quadprog"',
        ),
        "x.toml",
    )
    osqp, clarabel, quadprog = s.entries
    assert osqp.formulations == ("condensed", "sparse", "partial:15")
    assert clarabel.formulations == ("partial:5",)
    assert quadprog.formulations == ("condensed",)
    combos, _ = expand(s, ["high_accuracy"])
    keys = {(c.backend, c.variant, c.formulation) for c in combos}
    assert ("osqp", "hot", "sparse") in keys and ("clarabel", "cold", "partial:5") in keys
    assert len(keys) == len(combos) == 8


@pytest.mark.parametrize(
    "entry, message",
    [
        (
            'formulations = ["dense"]',
            r"x.toml: solver\[0\].formulations: unknown formulation 'dense'",
        ),
        ('formulation = "partial:0"', r"solver\[0\].formulation: 'partial:0'"),
        ("formulations = []", r"solver\[0\].formulations: must be a non-empty list"),
        ('formulation = "sparse"\nformulations = ["sparse"]', "not both"),
        (
            'formulations = ["sparse", "partial:3"]\n[[solver]]\nbackend = "osqp"\nformulation = "sparse"',
            "formulation 'sparse' is also in solver",
        ),
    ],
)
def test_bad_formulations_are_refused_naming_file_and_key(entry, message):
    with pytest.raises(SolverSetError, match=message):
        parse_solver_set(sset(f'[[solver]]\nbackend = "osqp"\n{entry}'), "x.toml")


def test_a_dense_only_backend_in_another_form_is_refused_at_planning(tmp_path, capsys):
    s = parse_solver_set(sset('[[solver]]\nbackend = "quadprog"\nformulation = "sparse"'), "x.toml")
    with pytest.raises(SolverSetError, match="quadprog.*formulation 'sparse' is not available"):
        expand(s, ["high_accuracy"])
    assert why_not("proxqp", "hot", "sparse") is not None
    assert why_not("osqp", "hot", "partial:5") is None
    assert why_not("clarabel", "cold", "sparse") is None
    assert why_not("walkqp", "guess", "condensed") is None
    # every installed backend: the dense-only ones are skipped with a note
    star = parse_solver_set(sset('[[solver]]\nbackend = "*"\nformulation = "sparse"'), "x.toml")
    combos, notes = expand(star, ["high_accuracy"])
    assert combos and all(why_not(c.backend, c.variant, "sparse") is None for c in combos)
    assert any("quadprog (cold, sparse)" in n for n in notes)
    # the CLI exits 2 before running anything
    f = tmp_path / "bad.toml"
    f.write_text('[[solver]]\nbackend = "daqp"\nformulations = ["partial:5"]\n')
    assert main(["run", "--solvers", str(f), "--out", str(tmp_path / "o"), "--no-progress"]) == 2
    assert "daqp" in capsys.readouterr().err and not (tmp_path / "o").exists()


def test_the_rows_of_each_form_read_the_solution_as_U(tmp_path):
    f = tmp_path / "forms.toml"
    f.write_text(
        'settings = ["high_accuracy"]\n'
        '[[solver]]\nbackend = "clarabel"\nformulations = ["condensed", "sparse", "partial:5"]\n'
        '[[solver]]\nbackend = "osqp"\nvariants = ["hot"]\nformulation = "sparse"\n'
        "settings = { eps_abs = 1e-5, max_iter = 50000 }\n"
    )
    out = tmp_path / "o"
    args = ["run", "--scenario", "fast", "--solvers", str(f), "--windows", "0:4", "--repeat", "1"]
    args += ["--time-limit", "20"]  # OSQP takes thousands of iterations on this form
    # exit 1: OSQP at 1e-5 fails high_accuracy's 1e-9 rule (its rows say so), the run completes
    assert main([*args, "--out", str(out), "--no-progress", "--no-report"]) in (0, 1)
    df = pd.read_csv(out / "fast" / "windows.csv")
    summary = pd.read_csv(out / "fast" / "summary.csv")
    assert list(df.columns) == COLUMNS and list(summary.columns) == SUMMARY_COLUMNS
    assert set(summary["formulation"]) == {"condensed", "sparse", "partial:5"}
    cl = df[df["backend"] == "clarabel"]
    assert len(cl) == 12 and cl["success"].all()
    assert (cl["objective_error"] < 1e-8).all() and (cl["zmp_violation_m"] < 1e-7).all()
    # each form's own build time, the condensed one the dense build
    build = cl.groupby("formulation")["window_build_s"].median()
    assert np.isfinite(build).all() and build.nunique() == 3
    hot = df[df["backend"] == "osqp"]
    assert len(hot) == 4 and hot["found"].all() and (hot["zmp_violation_m"] < 1e-4).all()


def test_a_warm_start_of_a_form_is_the_shifted_jerks_lifted_into_it(rollouts):
    ro = rollouts("nominal")
    a, b = ro.windows[20], ro.windows[21]
    for name in ("sparse", "partial:5"):
        fb = FormBuilder(ro.builder, name)
        Fa, Fb = fb.rebuild(a.qp), fb.rebuild(b.qp)

        class Prev:
            found, x = True, Fa.lift(a.x)

        w = shift_primal(Fb, Prev, Fa)
        assert np.max(np.abs(Fb.A @ w - Fb.b)) < 1e-10  # the dynamics hold from the new state
        U = Fb.jerks(w)
        N = a.qp.layout.n_samples
        np.testing.assert_array_equal(U[: N - 1], a.x[1:N])
        np.testing.assert_array_equal(U[N : 2 * N - 1], a.x[N + 1 :])


def test_an_outcome_maps_back_to_the_condensed_rows(rollouts):
    from walkqp.backends.contract import SolveOutcome

    ro = rollouts("nominal")
    rec = ro.windows[7]
    F = FormBuilder(ro.builder, "sparse").rebuild(rec.qp)
    z = np.arange(F.n_ineq, dtype=float)
    out = SolveOutcome(F.lift(rec.x), None, z, "optimal", True, 1e-3, None, 1e-3, 3, None, None,
                       np.array([2, 5]))  # fmt: skip
    c = to_condensed(F, out)
    np.testing.assert_allclose(c.x, rec.x)
    np.testing.assert_array_equal(c.z, z[F.row_map])
    np.testing.assert_array_equal(c.working_set, [2, 5])
    assert out.x.shape == (F.n_vars,)  # the form's own outcome is left as it was


def _rows(backend, variant, formulation, times, steps=None):
    return pd.DataFrame(
        {
            "window": range(len(times)),
            "backend": backend,
            "variant": variant,
            "settings": "high_accuracy",
            "formulation": formulation,
            "success": True,
            "time_median_s": times,
            "step_s": steps if steps is not None else [t + 1e-5 for t in times],
            "round": 0,
        }
    )


def test_the_fastest_other_backend_is_taken_over_every_formulation():
    from walkqp.report.forms import fastest_per_formulation
    from walkqp.report.spread import fastest
    from walkqp.report.tables import with_forms

    w = with_forms(
        pd.concat(
            [
                _rows("walkqp", "guess", "condensed", [1e-5] * 4),
                _rows("quadprog", "hot", "condensed", [4e-4] * 4),
                _rows("piqp", "cold", "partial:5", [3e-4] * 4),
                _rows("osqp", "hot", "sparse", [5e-4] * 4, [2e-4] * 4),
                _rows("clarabel", "cold", "sparse", [9e-4] * 4),
            ],
            ignore_index=True,
        )
    )
    assert set(w["variant"]) == {"guess", "hot", "cold partial:5", "hot sparse", "cold sparse"}
    assert fastest(w) == "piqp/cold partial:5"
    assert fastest(w, variants=("hot",)) == "quadprog/hot"
    assert fastest(w, "step_s") == "osqp/hot sparse"  # the step counts the form's own build
    t = fastest_per_formulation(w, "high_accuracy").set_index("formulation")
    assert list(t.index) == ["condensed", "sparse", "partial:5"]
    assert t.loc["sparse", "fastest_solve"] == "osqp/hot" and t.loc["sparse", "entries"] == 2
    assert t.loc["sparse", "fastest_step"] == "osqp/hot"
    assert t.loc["condensed", "fastest_solve"] == "walkqp/guess"


def test_the_per_formulation_figure_is_drawn_from_the_entry_medians(tmp_path):
    from walkqp.report.figures import fig_forms
    from walkqp.report.forms import entry_medians
    from walkqp.report.tables import with_forms

    w = with_forms(
        pd.concat(
            [
                _rows("quadprog", "cold", "condensed", [1e-3] * 3),
                _rows("piqp", "cold", "sparse", [2e-3] * 3),
            ]
        )
    )
    e = entry_medians(w, "high_accuracy")
    assert set(zip(e["variant"], e["formulation"], strict=True)) == {
        ("cold", "condensed"),
        ("cold", "sparse"),
    }
    p = fig_forms(e, tmp_path / "forms.png", title="t")
    assert p.is_file() and p.stat().st_size > 1000


@pytest.mark.parametrize("backend", ["osqp", "piqp"])
def test_a_hot_adapter_on_formed_windows_solves_them_repeatably(rollouts, backend):
    from walkqp.backends.registry import make_adapter

    ro = rollouts("fast")  # fixed jerks (16c): every sub-step its own equality rows
    form = "sparse" if backend == "osqp" else "partial:5"  # OSQP: fewer iterations on sparse
    extra = {"formulation": form, "max_iter": 50000, "eps_abs": 1e-6}
    if backend == "piqp":
        extra = {"formulation": form}
    ad = make_adapter(backend, "hot", "high_accuracy", 30.0, extra)
    fb = FormBuilder(ro.builder, form)
    prev = prev_F = None
    setups = []
    for rec in ro.windows[:6]:
        F = fb.rebuild(rec.qp)
        a, b = ad.solve(F, prev, prev_F), ad.solve(F, prev, prev_F)
        assert a.found, (backend, rec.qp.name, a.status, a.reason)
        if backend == "piqp":
            assert a.iterations == b.iterations  # repeatable
        else:  # OSQP's adaptive rho interval follows its clock: the same point, not the same count
            np.testing.assert_allclose(a.x, b.x, atol=1e-5)
        np.testing.assert_allclose(F.jerks(a.x), rec.x, atol=1e-4 if backend == "osqp" else 1e-6)
        ad.commit(F, a)
        setups.append(a.info["setup"])
        prev, prev_F = a, F
    assert setups[0] and not any(setups[4:])  # one setup per sequence and row space
