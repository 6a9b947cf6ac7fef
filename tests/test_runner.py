import json
from pathlib import Path

import numpy as np
import pandas as pd

from walkqp import backends
from walkqp.bench.rows import COLUMNS, SUMMARY_COLUMNS, summarize
from walkqp.cli import main

ROOT = Path(__file__).resolve().parent.parent


def tiny_scenario(tmp_path: Path, base: str = "perturbed", windows: int = 6, push: int = 3) -> Path:
    text = (ROOT / "scenarios" / f"{base}.toml").read_text()
    text = text.replace(f'name = "{base}"', 'name = "tiny"').replace(
        "windows = 300", f"windows = {windows}"
    )
    text = text.replace("window = 132", f"window = {push}")
    p = tmp_path / "tiny.toml"
    p.write_text(text)
    return p


#: the run options the tests were written for, pinned (the plain command's defaults follow the
#: scenario and the machine: tests/test_first_command.py): one job, a 1 s limit that a loaded
#: test machine does not reach, never giving up, a 10 ms repeat budget
PINNED = ["--jobs", "1", "--time-limit", "1", "--give-up-after", "0", "--repeat-budget", "0.01"]


def bench_args(scen: Path, sset: Path, *extra: str) -> list[str]:
    """``walkqp-bench`` arguments of a one-repeat test run without progress bar or report.

    :data:`PINNED` come first, so that ``extra`` overrides them (argparse keeps the last).
    """
    return [
        "--scenario",
        str(scen),
        "--solvers",
        str(sset),
        "--repeat",
        "1",
        "--no-progress",
        "--no-report",
        *PINNED,
        *extra,
    ]


def test_every_installed_backend_on_a_tiny_scenario(tmp_path, capsys):
    scen = tiny_scenario(tmp_path)
    sset = tmp_path / "all.toml"
    sset.write_text(
        'settings = ["high_accuracy"]\n[[solver]]\nbackend = "walkqp"\nvariants = ["cold", "guess", "oracle", "floor"]\n[[solver]]\nbackend = "*"\nvariants = ["cold", "warm", "hot"]\n'
    )
    out = tmp_path / "res"
    code = main(bench_args(scen, sset, "--out", str(out)))
    df = pd.read_csv(out / "tiny" / "windows.csv")
    assert list(df.columns) == COLUMNS
    summary = pd.read_csv(out / "tiny" / "summary.csv")
    assert list(summary.columns) == SUMMARY_COLUMNS
    pairs = set(backends.available())
    expected = {(b, v) for b, v in pairs if b in backends.QPSOLVERS_BACKENDS or b == "walkqp"}
    got = set(zip(df["backend"], df["variant"], strict=True))
    assert expected <= got
    assert (df.groupby(["backend", "variant"]).size() == 6).all()
    # independent check of the rows: recompute objective and residual from the exported reference
    ref = pd.read_csv(out / "tiny" / "reference.csv")
    assert len(ref) == 6
    exact = df[df["backend"].isin(["walkqp", "quadprog", "daqp", "pyqpmad"])]
    assert exact["success"].all(), exact[~exact["success"]][
        ["backend", "variant", "status", "reason"]
    ]
    assert (exact["objective_error"] < 1e-8).all() and (exact["primal_residual"] < 1e-9).all()
    ok = df[df["success"]]
    assert (ok["objective_error"] < 1e-6).all()
    assert (ok["zmp_violation_m"] < 1e-6).all()
    env = json.loads((out / "environment.json").read_text())
    assert env["cores"] >= 1 and "quadprog" in env["solvers"]
    assert code in (0, 1)


def test_faulty_backends_are_failed_rows_and_the_run_completes(tmp_path, capsys, monkeypatch):
    monkeypatch.syspath_prepend(str(Path(__file__).resolve().parent))
    scen = tiny_scenario(tmp_path, windows=3, push=1)
    sset = tmp_path / "faulty.toml"
    sset.write_text(
        'settings = ["high_accuracy"]\n'
        '[[solver]]\nbackend = "quadprog"\nvariants = ["cold"]\n'
        '[[solver]]\nbackend = "fake_raise"\ncallable = "fake_backends:raising"\nvariants = ["cold"]\n'
        '[[solver]]\nbackend = "fake_nan"\ncallable = "fake_backends:nan"\nvariants = ["cold"]\n'
        '[[solver]]\nbackend = "fake_hang"\ncallable = "fake_backends:hanging"\nvariants = ["cold"]\n'
    )
    out = tmp_path / "res"
    code = main(
        bench_args(scen, sset, "--time-limit", "0.5", "--windows", "0:2", "--out", str(out))
    )
    assert code == 0  # failed rows are results: the run completed
    df = pd.read_csv(out / "tiny" / "windows.csv")
    assert len(df) == 8  # 4 backends x 2 windows, nothing lost
    by = {b: g for b, g in df.groupby("backend")}
    assert by["quadprog"]["success"].all()
    assert (
        set(by["fake_raise"]["status"]) == {"error"}
        and by["fake_raise"]["reason"].str.contains("always crashes").all()
    )
    assert set(by["fake_nan"]["status"]) == {
        "non_finite"
    }  # not "nan": CSV readers would parse it as a missing value
    assert set(by["fake_hang"]["status"]) == {"timeout"}
    assert not df[df["backend"].str.startswith("fake")]["success"].any()
    summary = pd.read_csv(out / "tiny" / "summary.csv")
    assert set(summary["backend"]) == {"quadprog", "fake_raise", "fake_nan", "fake_hang"}
    assert not (out / "tiny" / "windows.partial.csv").exists()
    rules = {b: set(g["failed_rule"]) for b, g in by.items() if b.startswith("fake")}
    assert rules == {
        "fake_raise": {"crash"},
        "fake_nan": {"no answer"},
        "fake_hang": {"time limit"},
    }
    assert by["fake_nan"]["reason"].str.contains("residuals not computable").all()
    err = capsys.readouterr().err
    assert "time limit on 2 rows: fake_hang (cold, high_accuracy) 2 of 2" in err
    assert "timeout" in err


def test_unknown_names_are_refused_with_the_valid_ones(tmp_path, capsys):
    assert main(["--scenario", "nope", "--out", str(tmp_path / "a")]) == 2
    assert "nominal" in capsys.readouterr().err
    assert main(["--solvers", "nope", "--out", str(tmp_path / "b")]) == 2
    assert "default" in capsys.readouterr().err
    assert main(["--settings", "ultra", "--out", str(tmp_path / "c")]) == 2
    assert "high_accuracy" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text('[[solver]]\nbackend = "nosuchsolver"\nvariants = ["cold"]\n')
    assert main(["--solvers", str(bad), "--out", str(tmp_path / "d")]) == 2
    assert "osqp" in capsys.readouterr().err
    assert not (tmp_path / "a").exists() and not (tmp_path / "d").exists()


def test_resume_continues_an_interrupted_run(tmp_path):
    scen = tiny_scenario(tmp_path, windows=4)
    sset = tmp_path / "one.toml"
    sset.write_text(
        'settings = ["high_accuracy"]\n[[solver]]\nbackend = "walkqp"\nvariants = ["guess"]\n'
    )
    out = tmp_path / "res"
    args = bench_args(scen, sset, "--out", str(out))
    assert main(args) == 0
    full = pd.read_csv(out / "tiny" / "windows.csv")
    # simulate an interruption after two rows: the journal has them, the final tables do not exist
    partial = full.iloc[:2]
    (out / "tiny" / "windows.csv").unlink()
    partial.to_csv(out / "tiny" / "windows.partial.csv", index=False)
    assert main([*args, "--resume"]) == 0
    again = pd.read_csv(out / "tiny" / "windows.csv")
    assert list(again["window"]) == [0, 1, 2, 3]
    assert "resumed" in again["reason"].iloc[2]
    np.testing.assert_allclose(again["objective"], full["objective"], rtol=1e-9)


def test_shifted_geometric_mean_and_failures():
    df = pd.DataFrame(
        {
            "backend": ["a"] * 4,
            "variant": ["cold"] * 4,
            "settings": ["default"] * 4,
            "success": [True, True, True, False],
            "time_median_s": [1e-4, 1e-4, 4e-4, np.nan],
            "iterations": [1, 2, 3, np.nan],
            "objective_error": [0, 1e-9, 0, np.nan],
        }
    )
    s = summarize(df, time_limit=1.0).iloc[0]
    assert s["success_rate"] == 0.75 and s["time_max_s"] == 4e-4
    expected = np.exp(np.mean(np.log(np.array([1e-4, 1e-4, 4e-4, 1.0]) + 1e-5))) - 1e-5
    assert np.isclose(s["time_shgeom_s"], expected)
    assert s["iterations_max"] == 3


def test_a_correct_but_too_slow_solve_is_a_time_limit_failure(rollouts):
    from walkqp.backends import SolveOutcome
    from walkqp.bench.plan import Combination
    from walkqp.bench.rows import make_row

    w = rollouts("nominal").windows[0]
    out = SolveOutcome(
        x=w.x,
        y=None,
        z=None,
        status="optimal",
        found=True,
        solve_s=0.5,
        build_s=None,
        wall_s=0.5,
        iterations=3,
        active_set_changes=None,
        n_active=None,
        working_set=None,
    )
    combo = Combination("slow", "cold", "high_accuracy")
    fast = make_row("s", w.qp, combo, [out], w.x, "replay", time_limit=1.0)
    slow = make_row("s", w.qp, combo, [out], w.x, "replay", time_limit=0.1)
    assert fast["status"] == "optimal" and fast["found"] and fast["objective_error"] < 1e-12
    assert slow["status"] == "time_limit" and slow["found"] and not slow["success"]
    assert "over the 0.1 s time limit" in slow["reason"]


def test_parallel_jobs_give_the_same_rows(tmp_path):
    scen = tiny_scenario(tmp_path, windows=4)
    sset = tmp_path / "two.toml"
    sset.write_text(
        'settings = ["high_accuracy"]\n[[solver]]\nbackend = "walkqp"\nvariants = ["guess", "cold"]\n[[solver]]\nbackend = "quadprog"\nvariants = ["cold", "hot"]\n'
    )
    base = bench_args(scen, sset)
    assert main([*base, "--out", str(tmp_path / "one")]) == 0
    assert main([*base, "--out", str(tmp_path / "two"), "--jobs", "2"]) == 0
    a = pd.read_csv(tmp_path / "one" / "tiny" / "windows.csv")
    b = pd.read_csv(tmp_path / "two" / "tiny" / "windows.csv")
    cols = ["backend", "variant", "settings", "window", "status", "success", "active_set_changes"]
    pd.testing.assert_frame_equal(a[cols], b[cols])
    np.testing.assert_allclose(a["objective"], b["objective"], rtol=1e-10)
    assert json.loads((tmp_path / "two" / "environment.json").read_text())["jobs"] == 2


def test_replay_is_window_major_within_a_backend(tmp_path, monkeypatch):
    """A backend's combinations solve a piece of windows (all repeats) before any solves the
    next piece (replay.RUN_WINDOWS, 2 here); each combination in window order; backends in turn."""
    import walkqp.bench.replay as replay_mod

    monkeypatch.setattr(replay_mod, "RUN_WINDOWS", 2)
    monkeypatch.syspath_prepend(str(Path(__file__).resolve().parent))
    scen = tiny_scenario(tmp_path, windows=4, push=1)
    log = tmp_path / "solves.log"
    sset = tmp_path / "rec.toml"
    sset.write_text(
        'settings = ["high_accuracy", "default"]\n'
        + "".join(
            f'[[solver]]\nbackend = "rec_{c}"\ncallable = "fake_backends:recording"\nvariants = ["cold"]\n'
            f'settings = {{ log = "{log}", name = "{c}" }}\n'
            for c in "ab"
        )
    )
    args = bench_args(scen, sset, "--out", str(tmp_path / "res"))
    args[args.index("--repeat") + 1] = "2"
    main(args)
    lines = [(n, int(w)) for n, w in (ln.split() for ln in log.read_text().splitlines())]
    names = [n for n, _ in lines]
    # backends one after another: every rec_a solve precedes every rec_b solve
    assert max(i for i, n in enumerate(names) if n.startswith("a/")) < min(
        i for i, n in enumerate(names) if n.startswith("b/")
    )
    for c in "ab":
        mine = [(n, w) for n, w in lines if n.startswith(c + "/")]
        assert [w for _, w in mine[:2]] == [-1, -1]  # the untimed solve of the settling window
        timed = mine[2:]
        assert len(timed) == 2 * 4 * 2  # 2 profiles x 4 windows x 2 repeats
        # piece-major: both profiles solve windows 0-1 before either solves 2-3 ...
        assert [w // 2 for _, w in timed] == sorted(w // 2 for _, w in timed)
        # ... and each profile's windows come in order
        for prof in ("high_accuracy", "default"):
            ws = [w for n, w in timed if n == f"{c}/{prof}"]
            assert ws == sorted(ws) and len(ws) == 4 * 2
        assert {n for n, _ in timed} == {f"{c}/high_accuracy", f"{c}/default"}
        # the repeats of one combination are back to back
        assert all(timed[i][0] == timed[i + 1][0] for i in range(0, len(timed), 2))
