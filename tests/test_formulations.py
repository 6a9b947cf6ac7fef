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
