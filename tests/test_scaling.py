"""The horizon study (walkqp.studies.scaling)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from walkqp.bench.plan import Combination, RunConfig
from walkqp.bench.solversets import parse_solver_set
from walkqp.mpc.scenario import load_scenario
from walkqp.studies.scaling import (
    CROSSOVER_COLUMNS,
    FIT_COLUMNS,
    SCALE_COLUMNS,
    crossover,
    fit_slopes,
    formulation_of,
    horizon_scenario,
    main_scale,
    scale,
)

SET_TOML = 'settings = ["default"]\n[[solver]]\nbackend = "walkqp"\nvariants = ["guess"]\n[[solver]]\nbackend = "quadprog"\nvariants = ["cold"]\n'


def _small_set():
    return parse_solver_set(
        {
            "settings": ["default"],
            "solver": [
                {"backend": "walkqp", "variants": ["guess"]},
                {"backend": "quadprog", "variants": ["cold"]},
            ],
        },
        "test-scale",
    )


def test_horizon_scenario():
    base = load_scenario("variable")
    sc = horizon_scenario(base, 40, 7)
    assert sc.sampling.scheme == "constant"
    assert sc.mpc.preview == pytest.approx(40 * base.sampling.period)
    assert sc.run.windows == 7 and sc.name == "variable_N40"
    assert base.mpc.preview != sc.mpc.preview  # the base is untouched


def test_small_scale_run(tmp_path):
    Ns = (16, 50, 75)
    cfg = RunConfig(settings=("default",), repeat=1, progress=False)
    df = scale(load_scenario("nominal"), Ns, _small_set(), cfg, tmp_path, windows=5)
    assert list(df.columns) == SCALE_COLUMNS
    assert len(df) == len(Ns) * 2
    assert set(zip(df["N"], df["backend"], df["variant"], strict=True)) == {
        (n, b, v) for n in Ns for b, v in (("walkqp", "guess"), ("quadprog", "cold"))
    }
    assert (df["n_vars"] == 2 * df["N"]).all()
    # a 0.32 s preview is too short to walk: the reference falls while settling, no windows, no crash
    short = df[df["N"] == 16]
    assert (short["reference_status"] == "fall").all() and (short["n_windows"] == 0).all()
    assert short["time_median_s"].isna().all()
    ok = df[df["N"] > 16]
    assert (ok["reference_status"] == "complete").all()
    assert (ok["n_windows"] == 5).all() and (ok["success_rate"] == 1.0).all()
    assert (ok["time_median_s"] > 0).all()
    # every sample has a 4-edge (single) or 6-edge (double support) polygon
    assert ((ok["n_ineq_mean"] >= 4 * ok["N"]) & (ok["n_ineq_mean"] <= 6 * ok["N"])).all()
    # both solve the same strictly convex QPs exactly: same active sets
    for _, g in ok.groupby("N"):
        assert g["n_active_mean"].nunique() == 1
    # the per-window rows back the table
    w = pd.read_csv(tmp_path / "scale_windows.csv")
    assert w["N"].tolist().count(50) == 10 and set(w["N"]) == {50, 75}
    for (n, b), g in w.groupby(["N", "backend"]):
        row = df[(df["N"] == n) & (df["backend"] == b)].iloc[0]
        assert row["time_median_s"] == pytest.approx(g["time_median_s"].median())
        assert row["n_active_mean"] == pytest.approx(g["n_active"].mean())
    assert pd.read_csv(tmp_path / "scale.csv").shape == df.shape


def test_fit_slopes_on_a_synthetic_table():
    Ns = np.array([16, 25, 50, 100, 300])
    rows = []
    for n in Ns:
        rows.append(
            {
                "N": n,
                "backend": "a",
                "variant": "cold",
                "settings": "default",
                "success_rate": 1.0,
                "time_median_s": 3e-6 * n**2,
            }
        )
        # a cubic law, except one point with failed windows and one without windows: both left out
        t = 1e-7 * n**3 if n != 50 else 1.0
        rows.append(
            {
                "N": n,
                "backend": "b",
                "variant": "hot",
                "settings": "default",
                "success_rate": 1.0 if n != 50 else 0.8,
                "time_median_s": t if n != 16 else math.nan,
            }
        )
    # a point whose reference walk fell is left out (rows without the column count as complete)
    rows.append(
        {
            "N": 8,
            "backend": "a",
            "variant": "cold",
            "settings": "default",
            "success_rate": 1.0,
            "time_median_s": 1.0,
            "reference_status": "fall",
        }
    )
    rows.append(
        {
            "N": 50,
            "backend": "c",
            "variant": "cold",
            "settings": "default",
            "success_rate": 1.0,
            "time_median_s": 1e-3,
        }
    )
    fits = fit_slopes(pd.DataFrame(rows)).set_index(["backend", "variant", "settings"])
    assert list(fits.reset_index().columns) == FIT_COLUMNS
    a = fits.loc[("a", "cold", "default")]
    assert a["slope"] == pytest.approx(2.0, abs=1e-10)
    assert a["intercept"] == pytest.approx(math.log(3e-6), abs=1e-9)
    assert a["r2"] == pytest.approx(1.0) and a["n_points"] == 5
    b = fits.loc[("b", "hot", "default")]
    assert b["slope"] == pytest.approx(3.0, abs=1e-10) and b["n_points"] == 3
    everything = fit_slopes(pd.DataFrame(rows), complete_only=False).set_index(
        ["backend", "variant", "settings"]
    )
    assert everything.loc[("a", "cold", "default"), "n_points"] == 6
    c = fits.loc[("c", "cold", "default")]
    assert c["n_points"] == 1 and math.isnan(c["slope"])
    # noisy data: r2 below 1, slope still the least-squares one
    noisy = pd.DataFrame(
        [
            {
                "N": n,
                "backend": "d",
                "variant": "cold",
                "settings": "default",
                "success_rate": 1.0,
                "time_median_s": n * f,
            }
            for n, f in zip(Ns, (1, 2, 1, 2, 1), strict=True)
        ]
    )
    d = fit_slopes(noisy).iloc[0]
    slope, _ = np.polyfit(np.log(Ns), np.log(noisy["time_median_s"]), 1)
    assert d["slope"] == pytest.approx(slope) and d["r2"] < 1.0


def test_main_scale_writes_everything(tmp_path, capsys):
    sset = tmp_path / "small.toml"
    sset.write_text(SET_TOML)
    code = main_scale((50, 75), str(sset), None, 1, tmp_path / "res", 2)
    assert code == 0
    folder = tmp_path / "res" / "scale"
    for name in (
        "scale.csv",
        "scale_fits.csv",
        "scale_windows.csv",
        "environment.json",
        "scale_time.png",
        "scale_step.png",
        "scale_active.png",
        "scale_crossover.csv",
    ):
        assert (folder / name).exists(), name
    fits = pd.read_csv(folder / "scale_fits.csv")
    assert set(fits["backend"]) == {"walkqp", "quadprog"} and (fits["n_points"] == 2).all()
    assert set(fits["quantity"]) == {"solve", "step"} and set(fits["formulation"]) == {"condensed"}
    cross = pd.read_csv(folder / "scale_crossover.csv")
    assert list(cross.columns) == CROSSOVER_COLUMNS
    assert cross["verdict"].iloc[0].startswith("no sparse-form entry")
    assert "slope" in capsys.readouterr().out
    assert main_scale((50,), "no-such-set", None, 1, tmp_path / "bad", 2) == 2
    assert main_scale((50,), str(sset), ["fastest"], 1, tmp_path / "bad", 2) == 2
    assert not (tmp_path / "bad").exists()


def test_formulation_of_a_combination():
    assert formulation_of(Combination("quadprog", "hot", "default")) == "condensed"
    osqp = Combination("osqp", "hot", "default", formulation="partial:5")
    assert formulation_of(osqp) == "partial:5"


def _table(guess_step, sparse_step, Ns=(25, 50, 150, 200, 300)):
    rows = []
    for n in Ns:
        for b, v, form, f in (
            ("walkqp", "guess", "condensed", guess_step),
            ("hpipm", "cold", "sparse", sparse_step),
            ("osqp", "hot", "sparse", lambda n: 10 * sparse_step(n)),
        ):
            rows.append(
                {
                    "N": n,
                    "backend": b,
                    "variant": v,
                    "settings": "default",
                    "formulation": form,
                    "success_rate": 1.0,
                    "time_median_s": 0.5 * f(n),
                    "step_median_s": f(n),
                    "reference_status": "complete",
                }
            )
    return pd.DataFrame(rows)


def test_crossover_measured_and_fitted():
    # guess ~ N^2, sparse ~ N: equal at N = 100, the sparse step lower beyond it
    df = _table(lambda n: 1e-8 * n**2, lambda n: 1e-6 * n)
    fits = fit_slopes(df)
    step = fits[fits["quantity"] == "step"].set_index(["backend", "formulation"])
    assert step.loc[("walkqp", "condensed"), "slope"] == pytest.approx(2.0)
    assert step.loc[("hpipm", "sparse"), "slope"] == pytest.approx(1.0)
    c = crossover(df, fits).iloc[0]
    assert c["best_sparse"] == "hpipm/cold (sparse)" and c["N_max"] == 300
    assert c["measured_crossover_N"] == 150  # the first horizon past N = 100
    assert c["fitted_crossover_N"] == pytest.approx(100.0)
    assert "from N = 150" in c["verdict"]


def test_crossover_none_up_to_the_largest_horizon():
    # both linear, sparse 100x dearer: no crossover, none fitted
    df = _table(lambda n: 1e-7 * n, lambda n: 1e-5 * n)
    c = crossover(df, fit_slopes(df)).iloc[0]
    assert math.isnan(c["measured_crossover_N"]) and math.isnan(c["fitted_crossover_N"])
    assert c["verdict"].startswith("no crossover up to N = 300")
    assert "does not grow more slowly" in c["verdict"]
    # sparse slower but growing more slowly: the fitted laws cross beyond N_max
    df = _table(lambda n: 1e-8 * n**2, lambda n: 1e-4 * n)
    c = crossover(df, fit_slopes(df)).iloc[0]
    assert math.isnan(c["measured_crossover_N"])
    assert c["fitted_crossover_N"] == pytest.approx(1e4)
    assert "would cross at N = 10000" in c["verdict"]
    # an entry with failed windows at the long horizons is not the best there: the one
    # valid up to N = 300 is (OSQP, 10x HPIPM's step here: it crosses at N = 1000 only)
    df = _table(lambda n: 1e-8 * n**2, lambda n: 1e-6 * n)
    df.loc[(df["backend"] == "hpipm") & (df["N"] >= 200), "success_rate"] = 0.5
    c = crossover(df, fit_slopes(df)).iloc[0]
    assert c["best_sparse"] == "osqp/hot (sparse)" and c["N_max"] == 300
    assert math.isnan(c["measured_crossover_N"])
    assert c["fitted_crossover_N"] == pytest.approx(1000.0)


@pytest.mark.skipif(
    ("hpipm", "cold") not in __import__("walkqp.backends", fromlist=["x"]).available(),
    reason="libhpipm.so not loadable",
)
def test_scale_runs_hpipm_in_its_sparse_form(tmp_path):
    sset = parse_solver_set(
        {
            "settings": ["default"],
            "solver": [
                {"backend": "walkqp", "variants": ["guess"]},
                {"backend": "hpipm", "variants": ["cold"], "formulations": ["sparse"]},
            ],
        },
        "test-scale-hpipm",
    )
    cfg = RunConfig(settings=("default",), repeat=1, progress=False)
    df = scale(load_scenario("nominal"), (50, 75), sset, cfg, tmp_path, windows=3)
    hp = df[df["backend"] == "hpipm"]
    assert (hp["formulation"] == "sparse").all() and (hp["success_rate"] == 1.0).all()
    assert (hp["step_median_s"] >= hp["time_median_s"]).all()
    c = crossover(df, fit_slopes(df)).iloc[0]
    assert c["best_sparse"] == "hpipm/cold (sparse)" and c["N_max"] == 75
