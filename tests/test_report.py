"""The reporting layer: claims, figures, markdown reports, and the CI check of a results folder.

A small synthetic results folder (three scenarios, 20 windows each: windows
120-139 so the paper's window 132 is in it) is written by :func:`make_run`;
the real core is used only for Fig. 1.
"""

from __future__ import annotations

import json
import os
import re
import shutil
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pandas as pd
import pytest

from walkqp import report as R
from walkqp.mpc.scenario import load_scenario, to_toml
from walkqp.report import figures as F
from walkqp.report import verify as V

FIRST, N_WIN = 120, 20
WINDOWS = list(range(FIRST, FIRST + N_WIN))
SIZES = {"nominal": 75, "perturbed": 75, "variable": 32}  # samples per window (2 x = variables)
PNG = b"\x89PNG\r\n\x1a\n"


def _reference(name: str, rng: np.random.Generator) -> pd.DataFrame:
    N = SIZES[name]
    rows = []
    for w in WINDOWS:
        sixes = 8 if w % 3 == 0 else 10  # windows 120, 123, ..., 138 have 8 double-support samples
        rps = [4] * N
        for k in range(sixes):
            rps[20 + k] = 6
        n_act = 12 if (name == "perturbed" and w == 132) else 4 if w % 4 == 1 else 5
        act = sorted(rng.choice(sum(rps), n_act, replace=False).tolist())
        rows.append({
            "window": w, "t": 1.6 + 0.02 * w, "n_vars": 2 * N, "n_ineq": sum(rps), "n_eq": 0,
            "rows_per_sample": " ".join(map(str, rps)), "intervals_ms": " ".join(["20"] * N),
            "sampling_id": 0, "support": "left", "status": "optimal", "n_active": n_act,
            "active": " ".join(map(str, act)),
        })  # fmt: skip
    return pd.DataFrame(rows)


def _windows(name: str, ref: pd.DataFrame, rng: np.random.Generator) -> pd.DataFrame:
    scale = 1.0 if name != "variable" else 0.3
    base = {
        "walkqp/cold": 2e-3,
        "walkqp/guess": 4e-4,
        "walkqp/oracle": 3e-4,
        "walkqp/floor": 1e-4,
        "quadprog/cold": 1e-3,
        "quadprog/hot": 6e-4,
        "daqp/cold": 1.5e-3,
    }
    rows = []
    profiles = ("high_accuracy", "default") if name == "nominal" else ("high_accuracy",)
    for settings in profiles:
        for entry, t0 in base.items():
            backend, variant = entry.split("/")
            for w, n_act in zip(ref["window"], ref["n_active"], strict=True):
                t = t0 * scale * float(np.exp(rng.normal(0, 0.2)))
                ok = not (entry == "daqp/cold" and settings == "default" and w == 130)
                if backend == "walkqp":
                    changes = (
                        (n_act if w != 127 else n_act + 2)
                        if variant == "cold"
                        else (1 if w in (125, 131) else 2 if w == 133 else 0)
                    )
                    it, nact = changes + 1, n_act
                else:
                    changes, it, nact = np.nan, np.nan, np.nan
                rows.append({
                    "scenario": name, "window": w, "backend": backend, "variant": variant, "settings": settings,
                    "status": "optimal" if ok else "max_iter", "found": ok, "success": ok,
                    "time_median_s": t, "time_min_s": 0.9 * t, "wall_s": 3 * t, "build_s": 1e-4,
                    "iterations": it, "active_set_changes": changes, "n_active": nact, "objective": 10.0,
                    "objective_error": 1e-12 * rng.random() if ok else 1e-3, "primal_residual": 1e-14 * rng.random(),
                    "dual_residual": np.nan, "duality_gap": np.nan, "zmp_violation_m": 0.0,
                    "mode": "replay", "repeats": 3, "reason": "" if ok else "iteration limit reached",
                    "round": 0, "window_build_s": 2e-4, "step_s": t + 2e-4, "harness_s": 1.1 * t,
                })  # fmt: skip
    return pd.DataFrame(rows)


def make_run(
    root: Path, scenarios: tuple[str, ...] = ("nominal", "perturbed", "variable"), seed: int = 1
) -> Path:
    """A small synthetic results folder with every table of the runner's contract."""
    rng = np.random.default_rng(seed)
    root.mkdir(parents=True, exist_ok=True)
    env = {
        "date": "2025-01-01T12:00:00",
        "commit": "abc1234",
        "cpu": "Test CPU",
        "cores": 2,
        "python": "3.11.9",
        "numpy": "2.0",
        "blas": "openblas",
        "solvers": {"quadprog": "0.1.13", "daqp": "0.6.0"},
        "settings": ["high_accuracy", "default"],
        "repeat": 3,
        "mode": "replay",
        "time_limit": 1.0,
        "machine_note": "shared 2-core VM",
    }
    (root / "environment.json").write_text(json.dumps(env))
    for name in scenarios:
        d = root / name
        d.mkdir(exist_ok=True)
        ref = _reference(name, rng)
        ref.to_csv(d / "reference.csv", index=False)
        win = _windows(name, ref, rng)
        win.to_csv(d / "windows.csv", index=False)
        R.summarize_windows(win).to_csv(d / "summary.csv", index=False)
        t = np.arange(0.0, 1.6 + 0.02 * (FIRST + N_WIN), 0.02)
        phase = np.floor(t / 0.4).astype(int)
        traj = pd.DataFrame({
            "t": t, "com_x": 0.25 * t, "com_y": 0.02 * np.sin(np.pi * t / 0.8), "com_vx": 0.25, "com_vy": 0.0,
            "com_ax": 0.0, "com_ay": 0.0, "zmp_x": 0.25 * t, "zmp_y": 0.05 * np.sin(np.pi * t / 0.8),
            "support": np.where(phase % 2 == 0, "double", np.where(phase % 4 == 1, "right", "left")),
        })  # fmt: skip
        traj.to_csv(d / "trajectory.csv", index=False)
        feet = pd.DataFrame(
            {
                "index": range(8),
                "side": ["right", "left"] * 4,
                "x": [0, 0, 0.2, 0.4, 0.6, 0.8, 1.0, 1.0],
                "y": [-0.095, 0.095] * 4,
                "t_start": [0, 0, 1.5, 2.3, 3.1, 3.9, 4.7, 5.5],
                "t_end": [1.6, 0.8, 2.4, 3.2, 4.0, 4.8, np.inf, np.inf],
            }
        )
        feet.to_csv(d / "footsteps.csv", index=False)
        (d / "scenario.toml").write_text(to_toml(load_scenario(name)))
    if "perturbed" in scenarios:  # a closed-loop summary, as --mode closed-loop writes it
        pd.DataFrame(
            [
                ["walkqp", "guess", "high_accuracy", "complete", 20, np.nan, "", 0.0, 1e-9],
                ["daqp", "cold", "high_accuracy", "fall", 7, 1.9, "CoM outside", 2e-3, 0.2],
            ],
            columns=["backend", "variant", "settings", "status", "windows_completed", "first_failure",
                     "failure_reason", "max_zmp_violation_m", "max_com_deviation_m"],
        ).to_csv(root / "perturbed/rollouts.csv", index=False)  # fmt: skip
    return root


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> Path:
    root = make_run(tmp_path_factory.mktemp("run") / "results")
    R.write_report(root, rollouts=False)
    return root


def _links(md: Path) -> list[Path]:
    return [md.parent / t for t in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md.read_text())]


# ---------------------------------------------------------------- claims


def test_claims_equal_values_recomputed_from_the_csv(run: Path) -> None:
    cl = R.claims(run).set_index("claim")
    assert list(R.claims(run).columns[:4]) == ["claim", "paper", "measured", "source"]

    def measured(key: str) -> float:
        rows = cl[cl.index.str.contains(key, regex=False)]
        assert len(rows) == 1, key
        return float(rows["measured"].iloc[0])

    nom_ref = pd.read_csv(run / "nominal/reference.csv")
    per_ref = pd.read_csv(run / "perturbed/reference.csv")
    var_ref = pd.read_csv(run / "variable/reference.csv")
    nom_win = pd.read_csv(run / "nominal/windows.csv")
    var_win = pd.read_csv(run / "variable/windows.csv")
    assert measured("constant sampling, nominal") == nom_ref["n_vars"].mode()[0] == 150
    assert measured("variable sampling, variable") == var_ref["n_vars"].mode()[0] == 64
    eight = nom_ref[[s.split().count("6") == 8 for s in nom_ref["rows_per_sample"]]]
    assert measured("8 double-support samples") == eight["n_ineq"].iloc[0] == 316
    assert measured("no push, nominal") == nom_ref.set_index("window").loc[132, "n_active"] == 5
    assert (
        measured("with push, perturbed") == per_ref.set_index("window").loc[132, "n_active"] == 12
    )

    def entry(df: pd.DataFrame, b: str, v: str) -> pd.DataFrame:
        return df[(df.backend == b) & (df.variant == v) & (df.settings == "high_accuracy")]

    g = entry(nom_win, "walkqp", "guess")
    g = g["active_set_changes"]  # every window counts: the runner primes the first one
    assert measured("zero active-set changes with the guess (%, nominal)") == pytest.approx(
        100 * (g == 0).mean()
    )
    vg = entry(var_win, "walkqp", "guess")["active_set_changes"]
    assert len(vg) and measured("(%, variable)") == pytest.approx(100 * (vg == 0).mean())
    assert measured("Most active-set changes") == g.max() == 2
    cold = entry(nom_win, "walkqp", "cold").merge(
        nom_ref[["window", "n_active"]], on="window", suffixes=("", "_ref")
    )
    assert (
        measured("without guess equal m^a")
        == pytest.approx(100 * (cold.active_set_changes == cold.n_active_ref).mean())
        == pytest.approx(95.0)
    )

    def med(df: pd.DataFrame, b: str, v: str) -> float:
        e = entry(df, b, v)
        return float(e[e.success]["time_median_s"].median())

    for solver in ("quadprog", "daqp"):
        assert measured(f"({solver}, cold)") == pytest.approx(
            med(var_win, solver, "cold") / med(nom_win, solver, "cold")
        )
    assert measured("walkqp cold / guess") == pytest.approx(
        med(nom_win, "walkqp", "cold") / med(nom_win, "walkqp", "guess")
    )
    # the project's speed targets, recomputed
    g = med(nom_win, "walkqp", "guess")
    fastest = min(med(nom_win, "quadprog", "cold"), med(nom_win, "daqp", "cold"))
    assert measured("guess / fastest qpsolvers") == pytest.approx(g / fastest)
    assert measured("guess / fastest factorized") == pytest.approx(
        g / med(nom_win, "quadprog", "hot")
    )
    assert measured("guess / oracle (nominal)") == pytest.approx(
        g / med(nom_win, "walkqp", "oracle")
    )
    assert measured("oracle / bare") == pytest.approx(
        med(nom_win, "walkqp", "oracle") / med(nom_win, "walkqp", "floor")
    )
    verdict = cl["verdict"]
    assert verdict[verdict.index.str.contains("Most active-set")].iloc[0] == "no"  # 2 > 1
    assert (verdict[verdict.index.str.contains("variables per window")] == "yes").all()
    # the paper report shows the same table
    paper = (run / "paper/report.md").read_text()
    assert (
        "| Active constraints m^a at window 132 (with push, perturbed) | 12 | 12 | yes |" in paper
    )


# ---------------------------------------------------------------- reports and figures


def test_every_linked_figure_exists_and_is_a_valid_png(run: Path) -> None:
    reports = [run / n / "report.md" for n in ("nominal", "perturbed", "variable")] + [
        run / "paper/report.md"
    ]
    n_figs = 0
    for md in reports:
        text = md.read_text()
        assert "could not be drawn" not in text, md
        links = _links(md)
        assert links, md
        for p in links:
            data = p.read_bytes()
            assert data.startswith(PNG) and len(data) > 5000, p
            img = mpimg.imread(p)
            assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 300
            n_figs += 1
    # nominal: 2 profiles x (times, profile, forms) + accuracy, changes, active, walk x 2 = 11;
    # perturbed and variable have one profile (8 each); the paper: Figs. 2-4 (Fig. 1 needs rollouts)
    assert n_figs == 11 + 8 + 8 + 3
    readme = (run / "README.md").read_text()
    for n in ("nominal", "perturbed", "variable"):
        assert f"]({n}/report.md)" in readme
    assert "](paper/report.md)" in readme


def test_scenario_report_contents(run: Path) -> None:
    text = (run / "nominal/report.md").read_text()
    for needle in (
        "2025-01-01T12:00:00",
        "abc1234",
        "Test CPU",
        "2 cores",
        "3.11.9",
        "numpy 2.0",
        "BLAS openblas",
        "quadprog 0.1.13",
        "daqp 0.6.0",
        "high_accuracy, default",
        "repeats per window: 3",
        "mode: replay",
        "only comparable as ratios",
        "20 windows of 300 planned",
    ):
        assert needle in text, needle
    assert text.index("### Settings `high_accuracy`") < text.index("### Settings `default`")
    # the high_accuracy table is sorted by median time, the fastest has ratio 1.00
    section = text.split("### Settings `high_accuracy`")[1].split("###")[0]
    rows = [r for r in section.splitlines() if r.startswith("| ") and "/" in r.split("|")[1]]
    med = [float(r.split("|")[3]) for r in rows]
    assert med == sorted(med)
    # the ratio reference is the fastest real solver: floor and oracle come first but are not it
    names = [r.split("|")[1].strip() for r in rows]
    assert names[:3] == ["walkqp/floor", "walkqp/oracle", "walkqp/guess"]
    assert rows[2].split("|")[4].strip() == "1.00" and float(rows[0].split("|")[4]) < 1
    perturbed = (run / "perturbed/report.md").read_text()
    assert (
        "### Closed-loop rollouts" in perturbed
        and "| daqp | cold | high_accuracy | fall | 7 |" in perturbed
    )
    # the failed daqp window (default profile) is listed, with its rule (a table without the
    # failed_rule column, as an older run wrote: unexplained)
    row = "| daqp/cold | default | 1 | max_iter x1 | unexplained x1 | iteration limit reached |"
    assert row in text


def test_ranked_summary_ignores_oracle_and_failing_entries() -> None:
    s = pd.DataFrame(
        {
            "backend": ["walkqp", "a", "b", "c"],
            "variant": ["oracle", "cold", "cold", "cold"],
            "settings": ["high_accuracy"] * 4,
            "n_windows": 10,
            "success_rate": [1.0, 0.5, 1.0, 1.0],
            "time_median_s": [0.1, 0.2, 0.4, 0.8],
            "time_p95_s": 1.0,
            "time_max_s": 1.0,
            "time_shgeom_s": 1.0,
            "iterations_mean": np.nan,
            "iterations_max": np.nan,
            "objective_error_max": 0.0,
        }
    )
    ranked, note = R.ranked_summary(s, "high_accuracy")
    assert list(ranked["backend"]) == ["walkqp", "a", "b", "c"]
    assert ranked["ratio"].tolist() == pytest.approx([0.25, 0.5, 1.0, 2.0])
    assert "b/cold" in note


def test_performance_profile_counts_failures_as_never_solved() -> None:
    times = np.array([[1.0, 2.0], [2.0, 1.0], [1.0, np.nan], [np.nan, np.nan]])
    taus, rho = F.performance_profile(times, np.array([1.0, 1.9, 2.0, 100.0]))
    assert rho[:, 0].tolist() == pytest.approx([0.5, 0.5, 0.75, 0.75])
    assert rho[:, 1].tolist() == pytest.approx([0.25, 0.25, 0.5, 0.5])


# ---------------------------------------------------------------- verify


def test_verify_accepts_the_report_and_names_each_problem(
    run: Path, tmp_path: Path, capsys
) -> None:
    assert V.main([str(run)]) == 0
    assert "OK" in capsys.readouterr().out

    bad = shutil.copytree(run, tmp_path / "missing_fig")
    fig = _links(bad / "perturbed/report.md")[0]
    fig.unlink()
    assert V.main([str(bad)]) == 1
    out = capsys.readouterr().out
    assert f"perturbed/figures/{fig.name}" in out and "missing" in out
    assert len(out.strip().splitlines()) == 1

    bad = shutil.copytree(run, tmp_path / "missing_column")
    w = pd.read_csv(bad / "variable/windows.csv").drop(columns=["objective_error"])
    w.to_csv(bad / "variable/windows.csv", index=False)
    (bad / "paper/fig1.png").write_bytes(b"not a png")
    with (bad / "paper/report.md").open("a") as f:
        f.write("\n![broken](fig1.png)\n")
    (bad / "environment.json").write_text("{not json")
    assert V.main([str(bad)]) == 1
    lines = capsys.readouterr().out.strip().splitlines()
    assert any("variable/windows.csv" in ln and "objective_error" in ln for ln in lines)
    assert any("paper/fig1.png" in ln and "signature" in ln for ln in lines)
    assert any(ln.startswith("environment.json") for ln in lines)
    assert len(lines) == 3

    bad = shutil.copytree(run, tmp_path / "unlinked")
    readme = (
        (bad / "README.md").read_text().replace("](variable/report.md)", "](variable/other.md)")
    )
    (bad / "README.md").write_text(readme)
    (bad / "nominal/summary.csv").write_text(",".join(R.SUMMARY_COLUMNS) + "\n")
    assert V.main([str(bad)]) == 1
    lines = capsys.readouterr().out.strip().splitlines()
    assert any("README.md" in ln and "variable/report.md" in ln for ln in lines)
    assert any("nominal/summary.csv" in ln and "no rows" in ln for ln in lines)


# ---------------------------------------------------------------- partial runs and the real core


def test_missing_scenario_is_stated_not_fatal(tmp_path: Path) -> None:
    root = make_run(tmp_path / "quick", scenarios=("nominal",), seed=2)
    (root / "nominal/trajectory.csv").unlink()
    paths = R.write_report(
        root, ["nominal", "fast"], rollouts=True
    )  # Fig. 1: perturbed from the built-in file
    assert all(p.is_file() for p in paths)
    cl = R.claims(root)
    var = cl[cl["claim"].str.contains("variable sampling|variable /")]
    assert len(var) == 3
    assert var["measured"].isna().all() and (var["verdict"] == "n/a").all()
    assert var["source"].str.contains("scenario variable is not in this run").all()
    assert cl[cl["claim"].str.contains("no push, nominal")]["measured"].iloc[0] == 5
    paper = (root / "paper/report.md").read_text()
    assert (
        "scenario perturbed is not in this run" in paper
        and "scenario variable is not in this run" in paper
    )
    assert (
        "](fig1_preview_window.png)" in paper
        and "the built-in `perturbed` scenario (not in this run)" in paper
    )
    assert "Fig. 3: curves missing" in paper and "Fig. 2: panel(s) missing" in paper
    readme = (root / "README.md").read_text()
    assert "not in this run: perturbed, variable, variable-perturbed, fast" in readme
    assert "Requested but absent from the results folder: fast" in readme
    nominal = (root / "nominal/report.md").read_text()
    assert "trajectory.csv is missing" in nominal and "Walk figures: skipped" in nominal
    assert V.main([str(root)]) == 0


def test_fig1_from_real_rollouts(rollouts, tmp_path: Path) -> None:
    nom, per = rollouts("nominal"), rollouts("perturbed")
    data = R.preview_window_data(nom, per, 132)
    assert (data.n_active, data.n_active_pushed) == (5, 12)  # the paper's m^a without and with push
    qp = nom.windows[132].qp
    assert data.zmp.shape == data.zmp_pushed.shape == (qp.layout.n_samples, 2)
    # the predicted ZMP of the optimal solution is inside each sample's polygon
    for k, p in enumerate(qp.layout.sample_polygon):
        assert nom.timeline.phases[int(p)].polygon.distance_outside(data.zmp[k]) <= 1e-7
    kinds = {k for _, k in data.polygons}
    assert kinds >= {"double"} and kinds & {"left", "right"}
    assert len(data.polygons) == len(set(qp.layout.sample_polygon.tolist()))
    # each feasible initial ZMP point lies on a guessed edge
    assert len(data.guessed_edges) and len(data.feasible_points)
    for z in data.feasible_points:
        d = [
            abs((s[1, 0] - s[0, 0]) * (z[1] - s[0, 1]) - (s[1, 1] - s[0, 1]) * (z[0] - s[0, 0]))
            / np.linalg.norm(s[1] - s[0])
            for s in data.guessed_edges
        ]
        assert min(d) < 1e-7
    out = F.fig_preview_window(data, tmp_path / "fig1.png")
    assert out.read_bytes().startswith(PNG) and mpimg.imread(out).shape[1] > 600


def test_solver_times_figure_draws_one_point_per_window_from_the_rounds() -> None:
    """A combination timed in rounds: the median of its successful rounds per window;
    a window is failed only when no round succeeded (then at the median of all rounds)."""
    from walkqp.report.figures.solvers import _per_window

    rows = pd.DataFrame(
        {
            "window": [0, 0, 0, 1, 1, 2, 2],
            "time_median_s": [1.0, 3.0, 100.0, 2.0, 4.0, 5.0, 7.0],
            "success": [True, True, False, True, True, False, False],
        }
    )
    out = _per_window(rows.sample(frac=1.0, random_state=0))  # any row order
    assert out["window"].tolist() == [0, 1, 2]
    assert out["time_median_s"].tolist() == [2.0, 3.0, 6.0]
    assert out["success"].tolist() == [True, True, False]


def test_report_in_two_processes_writes_what_one_writes(run: Path, tmp_path: Path) -> None:
    """write_report(jobs=2) runs the scenario and paper parts in other processes: the same
    files, the same markdown, every figure a file; a write error raised in a part reaches
    the caller as OutputWriteError."""
    from walkqp.bench.files import OutputWriteError

    copy = tmp_path / "results"
    shutil.copytree(run, copy)
    for md in copy.rglob("*.md"):
        md.unlink()
    paths = R.write_report(copy, rollouts=False, jobs=2)
    assert sorted(p.relative_to(copy) for p in paths) == sorted(
        p.relative_to(run) for p in R.write_report(run, rollouts=False)
    )
    for md in run.rglob("*.md"):
        assert (copy / md.relative_to(run)).read_text() == md.read_text(), md
    assert all(p.is_file() for p in paths)
    # a part that cannot write (its report.md is a folder): its error, pickled across the
    # process boundary
    (copy / "nominal" / "report.md").unlink()
    (copy / "nominal" / "report.md").mkdir()
    (copy / "nominal" / "report.md" / "keep").write_text("")
    with pytest.raises(OutputWriteError, match="cannot write"):
        R.write_report(copy, rollouts=False, jobs=2)


def test_entry_cost_sums_harness_time_times_repeats_over_the_scenarios() -> None:
    """entry_cost.csv: per entry, the sum of harness_s x repeats over every scenario's rows;
    skipped rows counted apart; the costliest first, shares adding to 1."""
    from walkqp.report.cost import cost_lines, entry_costs

    def rows(entries):
        return pd.DataFrame(
            entries,
            columns=["backend", "variant", "settings", "harness_s", "repeats", "status", "success"],
        )

    a = rows(
        [
            ["quadprog", "hot", "high_accuracy", 1e-3, 4, "optimal", True],
            ["quadprog", "hot", "high_accuracy", 2e-3, 1, "optimal", True],
            ["ecos", "cold", "high_accuracy", 0.05, 1, "time_limit", False],
            ["ecos", "cold", "high_accuracy", np.nan, 1, "skipped", False],
        ]
    )
    b = rows([["quadprog", "hot", "high_accuracy", 3e-3, 2, "optimal", False]])
    c = entry_costs({"nominal": a, "fast": b})
    assert list(c["backend"]) == ["ecos", "quadprog"]  # 50 ms before 12 ms
    q = c[c["backend"] == "quadprog"].iloc[0]
    assert q["harness_cpu_s"] == pytest.approx(4e-3 + 2e-3 + 6e-3)
    assert q["scenarios"] == 2 and q["rows"] == 3 and q["success_rate"] == pytest.approx(2 / 3)
    e = c[c["backend"] == "ecos"].iloc[0]
    assert e["skipped_rows"] == 1 and e["harness_cpu_s"] == pytest.approx(0.05)
    assert c["share"].sum() == pytest.approx(1.0)
    text = "\n".join(cost_lines(c, ["nominal", "fast"]))
    assert "62 ms" not in text and "ecos | cold" in text and "0 s for 2 entries" in text


def test_index_writes_the_entry_costs_of_the_run(run: Path) -> None:
    costs = pd.read_csv(run / "entry_cost.csv")
    assert len(costs) and costs["harness_cpu_s"].is_monotonic_decreasing
    assert "## What each entry cost" in (run / "README.md").read_text()


def _affinity_part() -> list[Path]:
    """A report part that returns the cores it ran on (as a path, the parts' return type)."""
    return [Path(",".join(str(c) for c in sorted(os.sched_getaffinity(0))))]


@pytest.mark.skipif(
    not hasattr(os, "sched_setaffinity") or len(os.sched_getaffinity(0)) < 2,
    reason="needs the affinity API and two cores",
)
def test_report_parts_run_on_every_core_when_the_fork_server_was_pinned() -> None:
    """The benchmark starts fork servers while pinned to one core (a timed round); the
    report's processes forked from such a server must still get every core (they shared
    one before: a full run's report took 91 s instead of 35 s)."""
    from multiprocessing import forkserver

    from walkqp.bench.solving import fresh_fork_server
    from walkqp.report.index import _run_parts

    cores = sorted(os.sched_getaffinity(0))
    fresh_fork_server()
    os.sched_setaffinity(0, {cores[0]})
    try:
        forkserver.ensure_running()  # a fork server started by a pinned process
    finally:
        os.sched_setaffinity(0, set(cores))
    try:
        got = _run_parts([(_affinity_part, ()), (_affinity_part, ())], 2)
    finally:
        fresh_fork_server()  # later users start an unpinned one
    assert {str(p) for p in got} == {",".join(str(c) for c in cores)}
