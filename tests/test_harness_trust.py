"""The harness trusts no backend's word and no command line (issue 14).

One test per case: an adapter that lies about its time, bad flags and files
refused before anything is written (exit 2), a write failure mid-run (exit 3,
the finished rows kept), and the help text.
"""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd
import pytest
from test_runner import bench_args

from walkqp.backends.contract import SolveOutcome
from walkqp.backends.harness import (
    FLAG_BELOW_HARNESS,
    busy_time,
    claimed_time,
    limit_time,
    run_queue_wait_ns,
    solve_repeats,
    time_flag,
    timed_solve,
)
from walkqp.cli import EXIT_UNTRUSTED_CLOCK, main

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def tiny_scenario(tmp_path: Path, windows: int = 3) -> Path:
    """The nominal scenario cut to ``windows`` recorded windows."""
    text = (ROOT / "scenarios" / "nominal.toml").read_text()
    text = text.replace('name = "nominal"', 'name = "tiny"').replace(
        "windows = 300", f"windows = {windows}"
    )
    p = tmp_path / "tiny.toml"
    p.write_text(text)
    return p


def solver_set(tmp_path: Path, body: str, name: str = "set.toml") -> Path:
    p = tmp_path / name
    p.write_text('settings = ["high_accuracy"]\n' + body)
    return p


QUADPROG = '[[solver]]\nbackend = "quadprog"\nvariants = ["cold"]\n'


def run_args(scen: Path, sset: Path, out: Path, *extra: str) -> list[str]:
    return bench_args(scen, sset, "--out", str(out), *extra)


def outcome(solve_s: float, wall_s: float, build_s: float | None = None) -> SolveOutcome:
    out = SolveOutcome.failure("failed", solve_s=solve_s, wall_s=wall_s)
    out.build_s = build_s
    return out


# ------------------------------------------------------------------ the harness clock


def test_the_flag_rule_separates_lies_from_honest_overhead():
    # an honest call: its own wall time covers the harness time less microseconds
    assert time_flag(claimed_time(outcome(40e-6, 52e-6)), 60e-6) == ""
    # a slow honest call: build (setup) outside solve_s but inside its wall time
    assert time_flag(claimed_time(outcome(1e-3, math.nan, build_s=20e-3)), 21.5e-3) == ""
    # below half the harness but only by microseconds: never flagged
    assert time_flag(claimed_time(outcome(10e-6, 10e-6)), 300e-6) == ""
    # the liar: 10 us claimed, 0.5 s measured
    assert time_flag(claimed_time(outcome(1e-5, 1e-5)), 0.5) == FLAG_BELOW_HARNESS
    # no finite time reported at all counts as claiming nothing
    assert claimed_time(outcome(math.nan, math.nan)) == 0.0
    assert time_flag(0.0, 5e-3) == FLAG_BELOW_HARNESS
    assert time_flag(0.0, math.nan) == ""


def test_time_spent_waiting_for_a_cpu_is_not_held_against_the_adapter():
    # an honest 0.5 ms call preempted for 5.5 ms between the two clocks
    honest = outcome(0.5e-3, 0.5e-3)
    honest.harness_s, honest.info["harness_wait_s"] = 6e-3, 5.5e-3
    assert busy_time(honest) == pytest.approx(0.5e-3)
    assert time_flag(claimed_time(honest), busy_time(honest)) == ""
    # the same harness time without any wait: 5.5 ms the adapter does not account for
    liar = outcome(0.5e-3, 0.5e-3)
    liar.harness_s = 6e-3
    liar.info["harness_wait_s"] = 0.0
    assert time_flag(claimed_time(liar), busy_time(liar)) == FLAG_BELOW_HARNESS
    # the kernel's counter, where there is one, never runs backwards
    a = run_queue_wait_ns()
    b = run_queue_wait_ns()
    assert a is None or (isinstance(a, int) and b >= a)


def test_limit_time_is_the_slower_clock():
    out = outcome(1e-5, 1e-5)
    out.harness_s = 0.3
    assert limit_time(out) == 0.3
    out.harness_s = math.nan
    assert limit_time(out) == 1e-5
    out.solve_s = 0.7
    out.harness_s = 0.2
    assert limit_time(out) == 0.7


class _Sleeper:
    """An in-process adapter that sleeps, claims 10 us and sets its own harness_s."""

    backend, variant, settings_profile = "sleeper", "cold", "default"

    def __init__(self, sleep: float, fail: bool = False) -> None:
        self.sleep, self.fail, self.calls = sleep, fail, 0

    def solve(self, qp, previous, previous_qp):
        import time

        self.calls += 1
        time.sleep(self.sleep)
        if self.fail:
            raise RuntimeError("boom")
        out = SolveOutcome.failure("optimal", solve_s=1e-5, wall_s=1e-5)
        out.x, out.found, out.harness_s = [0.0], True, 1e-9
        return out


def test_the_harness_clock_overwrites_the_adapter_and_drives_the_repeat_budget():
    liar = _Sleeper(0.02)
    out = timed_solve(liar, None, None, None)
    assert out.found and out.solve_s == 1e-5
    assert out.harness_s >= 0.02  # time.sleep sleeps at least that long: the lie is overwritten
    # the 10 ms repeat budget is spent by the harness clock: one repeat, not five
    outs = solve_repeats(liar, None, None, None, 5, 0.01)
    assert len(outs) == 1 and liar.calls == 2
    # with a budget the liar's own times would never exhaust, the harness clock still does
    # (each repeat costs at least 4 ms, so the 10 ms budget is spent after three at most)
    outs = solve_repeats(_Sleeper(0.004), None, None, None, 5, 0.01)
    assert 1 <= len(outs) <= 3
    crash = timed_solve(_Sleeper(0.0, fail=True), None, None, None)
    assert crash.status == "error" and "boom" in crash.reason and crash.harness_s > 0
    assert crash.solve_s == crash.harness_s


def test_only_walkqp_reference_variants_prepare_outside_the_clock():
    """``prepare`` runs outside the repeats' clock (solve_repeats): no backend adapter
    but walkqp's may define it, and there only the reference variants do work in it."""
    import importlib
    import inspect
    import pkgutil

    import walkqp.backends as pkg
    from walkqp.backends.walkqp import HomegrownAdapter

    found = []
    for info in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + "."):
        try:
            mod = importlib.import_module(info.name)
        except ImportError:  # an optional solver that is not installed
            continue
        for _, cls in inspect.getmembers(mod, inspect.isclass):
            if cls.__module__ == mod.__name__ and hasattr(cls, "solve") and hasattr(cls, "prepare"):
                found.append(cls)
    assert found == [HomegrownAdapter]
    guess = HomegrownAdapter("guess", {})
    guess._oracle_set = None  # a controller variant never looks the answer up
    guess.prepare(None)


def test_the_oracle_reference_solve_is_outside_the_repeats_and_recorded():
    """walkqp oracle on a free-step window: the true active set (a quadprog solve of a
    few ms) is found once, outside the repeats' clock, so the 2 ms budget buys the five
    repeats a 0.1 ms solve is owed; the time it took is in each outcome's info."""
    from walkqp.backends.walkqp import make_adapter
    from walkqp.mpc.closedloop import rollout
    from walkqp.mpc.scenario import load_scenario

    ro = rollout(load_scenario(ROOT / "scenarios" / "free-steps.toml"))
    qp = ro.windows[120].qp
    ad = make_adapter("oracle", {})
    outs = solve_repeats(ad, qp, None, None, 5, 0.002)
    assert all(o.found for o in outs) and len(outs) == 5
    prep = outs[0].info["prepare_s"]
    assert prep > max(o.harness_s for o in outs)  # the reference solve is not in any repeat
    assert all(o.info["prepare_s"] == prep for o in outs)


def test_a_lying_adapter_fails_the_time_limit_and_is_flagged(tmp_path, monkeypatch, capsys):
    """The issue's case: a correct answer after 0.3 s, reported as a 10 us solve."""
    monkeypatch.syspath_prepend(str(HERE))
    scen = tiny_scenario(tmp_path)
    sset = solver_set(
        tmp_path,
        QUADPROG
        + '[[solver]]\nbackend = "walkqp"\nvariants = ["guess"]\n'  # in process
        + '[[solver]]\nbackend = "fake_liar"\ncallable = "fake_backends:lying"\nvariants = ["cold"]\n'
        + '[[solver]]\nbackend = "fake_slow"\ncallable = "fake_backends:slow"\nvariants = ["cold"]\n',
    )
    out = tmp_path / "res"
    code = main(run_args(scen, sset, out, "--time-limit", "0.2", "--windows", "0:2"))
    assert code == EXIT_UNTRUSTED_CLOCK  # the liar's times cannot be trusted
    df = pd.read_csv(out / "tiny" / "windows.csv")
    df["time_flag"] = df["time_flag"].astype(object).fillna("")
    by = {b: g for b, g in df.groupby("backend")}
    liar, slow = by["fake_liar"], by["fake_slow"]
    assert len(liar) == 2 and set(liar["status"]) == {"time_limit"} and not liar["success"].any()
    assert (
        (liar["found"]).all() and (liar["objective_error"] < 1e-9).all()
    )  # right answer, too late
    assert (liar["time_median_s"] == 1e-5).all() and (liar["harness_s"] >= 0.3).all()
    assert set(liar["time_flag"]) == {FLAG_BELOW_HARNESS}
    assert liar["reason"].str.contains("by the harness clock").all()
    assert set(liar["failed_rule"]) == {"harness clock"}
    # slow but honest: the same time-limit failure, by its own clock too, no flag
    assert set(slow["status"]) == {"time_limit"} and set(slow["time_flag"]) == {""}
    assert set(slow["failed_rule"]) == {"time limit"}
    # honest backends, in a worker and in process, are neither failed nor flagged, and the
    # harness saw at least their solve
    for honest in (by["quadprog"], by["walkqp"]):
        assert honest["success"].all() and set(honest["time_flag"]) == {""}
        assert (honest["harness_s"] >= honest["time_median_s"]).all()
    summary = pd.read_csv(out / "tiny" / "summary.csv")
    assert "harness_median_s" in summary.columns
    q = summary[summary["backend"] == "quadprog"].iloc[0]
    assert q["harness_median_s"] >= q["time_median_s"]
    err = capsys.readouterr().err
    assert "fake_liar" in err and "far below the harness clock on 2 of 2 windows" in err
    assert "fake_slow (cold, high_accuracy): its own times" not in err


# ------------------------------------------------------------------ refused before anything runs


def assert_refused(code: int, capsys, out: Path, *words: str) -> str:
    """Exit 2, every word in the message, and nothing written."""
    err = capsys.readouterr().err
    assert code == 2, err
    for w in words:
        assert w in err, (w, err)
    assert not out.exists(), f"{out} was written"
    return err


def test_a_callable_whose_module_does_not_exist_is_refused(tmp_path, capsys):
    sset = solver_set(
        tmp_path,
        QUADPROG + '[[solver]]\nbackend = "mine"\ncallable = "no_such_module_x:make"\n',
    )
    out = tmp_path / "res"
    code = main(run_args(tiny_scenario(tmp_path), sset, out))
    assert_refused(code, capsys, out, str(sset), "solver[1].callable", "no_such_module_x")


@pytest.mark.parametrize(
    ("spec", "why"),
    [("os:no_such_function", "has no attribute"), ("os:sep", "is not callable")],
)
def test_a_callable_that_is_missing_or_not_callable_is_refused(tmp_path, capsys, spec, why):
    sset = solver_set(tmp_path, f'[[solver]]\nbackend = "mine"\ncallable = "{spec}"\n')
    out = tmp_path / "res"
    code = main(run_args(tiny_scenario(tmp_path), sset, out))
    assert_refused(code, capsys, out, "solver[0].callable", why)


@pytest.mark.parametrize(
    "body",
    [
        QUADPROG + '[[solver]]\nbackend = "quadprog"\nvariants = ["hot", "cold"]\n',
        '[[solver]]\nbackend = "walkqp"\nvariants = ["guess", "guess"]\n',
        QUADPROG.replace("quadprog", "qpmad") + QUADPROG.replace("quadprog", "pyqpmad"),
    ],
    ids=["two entries", "one entry", "alias"],
)
def test_a_solver_set_with_duplicate_entries_is_refused(tmp_path, capsys, body):
    sset = solver_set(tmp_path, body)
    out = tmp_path / "res"
    code = main(run_args(tiny_scenario(tmp_path), sset, out))
    assert_refused(code, capsys, out, str(sset), "duplicate entry")


BAD_FLAGS = [
    (["--windows", "5:2"], "empty range"),
    (["--windows", "a:b"], "cannot parse 'a:b'"),
    (["--windows", "1:2:3"], "cannot parse"),
    (["--windows", "0,,2"], "empty entry"),
    (["--windows=-1"], "negative"),
    (["--windows", "2:5"], "window 3 is out of range for scenario 'tiny'"),
    (["--repeat", "-3"], "--repeat: must be at least 1, got -3"),
    (["--repeat", "0"], "--repeat: must be at least 1"),
    (["--repeat", "two"], "--repeat: expected an integer"),
    (["--time-limit", "-1"], "--time-limit: must be a finite number of seconds > 0"),
    (["--time-limit", "0"], "--time-limit: must be a finite number"),
    (["--time-limit", "nan"], "--time-limit: must be a finite number"),
    (["--time-limit", "fast"], "--time-limit: expected a number of seconds or 'none', got 'fast'"),
    (["--give-up-after", "-1"], "--give-up-after: must be at least 0 (0: never give up), got -1"),
    (["--repeat-budget", "0"], "--repeat-budget: must be a finite number of seconds > 0"),
    (["--jobs", "0"], "--jobs: must be at least 1, got 0"),
    (["--settings", "ultra"], "unknown settings profile 'ultra'"),
    (["--settings", ","], "--settings ',': no profile given"),
    (["--mode", "open-loop"], "--mode: invalid choice"),
]


@pytest.mark.parametrize(("flags", "why"), BAD_FLAGS, ids=[" ".join(f) for f, _ in BAD_FLAGS])
def test_a_bad_flag_value_is_refused_with_the_reason(tmp_path, capsys, flags, why):
    sset = solver_set(tmp_path, QUADPROG)
    out = tmp_path / "res"
    code = main([*run_args(tiny_scenario(tmp_path), sset, out), *flags])
    assert_refused(code, capsys, out, why)


@pytest.mark.parametrize(
    ("content", "why"),
    [
        ("this is [not toml\n", "not valid TOML"),
        (b"\x89PNG\r\n\x1a\n\x00\xff\xfe", "not a text (UTF-8) file"),
        (None, "no such file"),
    ],
    ids=["syntax", "binary", "missing"],
)
def test_a_scenario_file_that_is_not_toml_is_refused(tmp_path, capsys, content, why):
    scen = tmp_path / "broken.toml"
    if isinstance(content, bytes):
        scen.write_bytes(content)
    elif content is not None:
        scen.write_text(content)
    out = tmp_path / "res"
    code = main(run_args(scen, solver_set(tmp_path, QUADPROG), out))
    assert_refused(code, capsys, out, str(scen), why)


@pytest.mark.parametrize(
    ("content", "why"),
    [
        ("[[solver]\nbackend = 1\n", "not valid TOML"),
        (b"\xff\xfe\x00binary", "not a text (UTF-8) file"),
        ("folder", "cannot be read"),
    ],
    ids=["syntax", "binary", "a folder"],
)
def test_a_solver_set_that_is_not_toml_is_refused(tmp_path, capsys, content, why):
    sset = tmp_path / "set.toml"
    if content == "folder":
        sset.mkdir()
    elif isinstance(content, bytes):
        sset.write_bytes(content)
    else:
        sset.write_text(content)
    out = tmp_path / "res"
    code = main(run_args(tiny_scenario(tmp_path), sset, out))
    assert_refused(code, capsys, out, str(sset), why)


def test_an_output_folder_that_cannot_be_written_is_refused(tmp_path, capsys, monkeypatch):
    scen, sset = tiny_scenario(tmp_path), solver_set(tmp_path, QUADPROG)
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    assert main(run_args(scen, sset, a_file)) == 2
    assert "exists and is not a folder" in capsys.readouterr().err
    assert a_file.read_text() == "x"
    assert main(run_args(scen, sset, a_file / "sub")) == 2
    assert "cannot write there" in capsys.readouterr().err
    # a folder the user may not write (this test may run as root, who may: the probe is made to fail)
    import walkqp.bench.preflight as preflight

    def denied(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(preflight.tempfile, "mkstemp", denied)
    out = tmp_path / "new" / "deeper"
    code = main(run_args(scen, sset, out))
    assert_refused(code, capsys, out, f"--out {out}", "Permission denied")
    assert not (tmp_path / "new").exists()  # the folders the probe created are removed again


def test_a_scenario_given_twice_is_refused(tmp_path, capsys):
    scen = tiny_scenario(tmp_path)
    copy = tmp_path / "copy.toml"
    copy.write_text(scen.read_text())  # another file, the same name = the same output folder
    sset, out = solver_set(tmp_path, QUADPROG), tmp_path / "res"
    args = run_args(scen, sset, out)
    assert main([*args, "--scenario", str(scen)]) == 2
    assert_refused(2, capsys, out, "scenario 'tiny' is given twice")
    assert main([*args, "--scenario", str(copy)]) == 2
    assert_refused(2, capsys, out, f"({scen} and {copy})")


def test_windows_with_closed_loop_is_refused_not_ignored(tmp_path, capsys):
    sset, out = solver_set(tmp_path, QUADPROG), tmp_path / "res"
    args = run_args(tiny_scenario(tmp_path), sset, out, "--mode", "closed-loop", "--windows", "0:2")
    assert_refused(main(args), capsys, out, "--windows 0:2: not used by --mode closed-loop")


def test_an_adapter_whose_factory_raises_is_failed_rows_not_a_traceback(tmp_path, capsys):
    sset = solver_set(
        tmp_path, QUADPROG + '[[solver]]\nbackend = "mine"\ncallable = "builtins:int"\n'
    )
    out = tmp_path / "res"
    assert main(run_args(scen := tiny_scenario(tmp_path), sset, out, "--windows", "0:2")) == 0
    df = pd.read_csv(out / scen.stem / "windows.csv")
    mine = df[df["backend"] == "mine"]
    assert len(mine) == 2 and set(mine["status"]) == {"error"}
    assert mine["reason"].str.contains("adapter could not be built: TypeError").all()
    assert df[df["backend"] == "quadprog"]["success"].all()
    assert "crash on 2 rows: mine (cold, high_accuracy) 2 of 2" in capsys.readouterr().err


def test_quick_keeps_to_the_windows_a_short_scenario_has(tmp_path):
    sset = solver_set(tmp_path, QUADPROG)
    out = tmp_path / "res"
    args = run_args(tiny_scenario(tmp_path), sset, out)
    assert main([*args, "--quick"]) == 0
    df = pd.read_csv(out / "tiny" / "windows.csv")
    assert sorted(df["window"]) == [0, 1, 2]


# ------------------------------------------------------------------ help


@pytest.mark.parametrize("argv", [["--help"], ["run", "--help"]])
def test_help_says_what_the_tool_does_and_shows_the_common_commands(capsys, argv):
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "benchmark QP solvers on the window QPs of a walking MPC" in text
    assert "the command line." not in text
    for cmd in (
        "walkqp-bench --scenario perturbed",
        "walkqp-bench --scenario all --solvers paper",
        "walkqp-bench --quick --scenario all --solvers quick",
    ):
        assert cmd in text
    for code in (
        "0  the run completed",
        "1  --strict only",
        "2  bad input",
        "3  an output file",
        "4  the run completed but its timings cannot be trusted",
    ):
        assert code in text


# ------------------------------------------------------------------ output that cannot be written


def test_a_disk_full_on_the_final_tables_keeps_every_row_in_the_journal(
    tmp_path, capsys, monkeypatch
):
    import errno

    scen = tiny_scenario(tmp_path)
    sset = solver_set(tmp_path, QUADPROG + '[[solver]]\nbackend = "walkqp"\nvariants = ["guess"]\n')
    out = tmp_path / "res"
    real_to_csv = pd.DataFrame.to_csv

    def full_disk(self, path=None, *args, **kwargs):
        if path is not None and Path(path).name.startswith(".windows.csv."):
            Path(path).write_text("scenario,win")  # a torn first block, then the disk is full
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_to_csv(self, path, *args, **kwargs)

    monkeypatch.setattr(pd.DataFrame, "to_csv", full_disk)
    code = main(run_args(scen, sset, out))
    err = capsys.readouterr().err
    assert code == 3, err
    folder = out / "tiny"
    assert f"cannot write {folder / 'windows.csv'}: No space left on device" in err
    assert "windows.partial.csv" in err and "--resume" in err
    journal = pd.read_csv(folder / "windows.partial.csv")
    assert len(journal) == 2 * 3 and set(journal["backend"]) == {"quadprog", "walkqp"}
    assert not (folder / "windows.csv").exists()
    assert not [p.name for p in folder.iterdir() if p.name.endswith(".tmp")]  # no temporary left
    assert (folder / "reference.csv").exists()  # written before the disk filled up
    # space again: --resume finishes from the journal without solving anything twice
    monkeypatch.setattr(pd.DataFrame, "to_csv", real_to_csv)
    assert main([*run_args(scen, sset, out), "--resume"]) == 0
    df = pd.read_csv(folder / "windows.csv")
    assert len(df) == 6 and not (folder / "windows.partial.csv").exists()
    pd.testing.assert_series_equal(
        df.sort_values(["backend", "window"])["objective"].reset_index(drop=True),
        journal.sort_values(["backend", "window"])["objective"].reset_index(drop=True),
    )


class _FillingFile:
    """A text file that accepts ``rows`` more writes, then writes half a row and fails like a full disk."""

    def __init__(self, fh, rows: int) -> None:
        self.fh, self.left = fh, rows

    def write(self, text: str) -> int:
        import errno

        if self.left <= 0:
            self.fh.write(text[: len(text) // 2])  # a torn line reaches the disk
            self.fh.flush()
            raise OSError(errno.ENOSPC, "No space left on device")
        self.left -= 1
        return self.fh.write(text)

    def flush(self) -> None:
        self.fh.flush()

    def fileno(self) -> int:
        return self.fh.fileno()

    def close(self) -> None:
        self.fh.close()


def test_a_disk_full_mid_run_stops_with_the_finished_rows_kept(tmp_path, capsys, monkeypatch):
    import walkqp.bench.journal as journal_module

    scen = tiny_scenario(tmp_path, windows=5)
    sset = solver_set(tmp_path, '[[solver]]\nbackend = "walkqp"\nvariants = ["guess"]\n')
    out = tmp_path / "res"
    # the header and three rows fit, the fourth row does not
    monkeypatch.setattr(
        journal_module,
        "open",
        lambda *a, **k: _FillingFile(open(*a, **k), 4),  # noqa: SIM115
        raising=False,
    )
    code = main(run_args(scen, sset, out))
    err = capsys.readouterr().err
    assert code == 3, err
    path = out / "tiny" / "windows.partial.csv"
    assert f"cannot write {path}: No space left on device" in err
    kept = pd.read_csv(path)
    assert list(kept["window"]) == [0, 1, 2] and kept["success"].all()  # the torn line is cut
    assert path.read_text().endswith("\n")
    assert not (out / "tiny" / "windows.csv").exists()
    # space again: the run resumes at window 3
    monkeypatch.undo()
    assert main([*run_args(scen, sset, out), "--resume"]) == 0
    assert list(pd.read_csv(out / "tiny" / "windows.csv")["window"]) == [0, 1, 2, 3, 4]


def test_an_output_that_cannot_be_written_before_the_run_is_exit_3(tmp_path, capsys, monkeypatch):
    import errno

    import walkqp.bench.files as files

    def full(path, text):
        raise files.OutputWriteError(path, OSError(errno.ENOSPC, "No space left on device"))

    monkeypatch.setattr("walkqp.bench.environment.write_text", full)
    out = tmp_path / "res"
    assert main(run_args(tiny_scenario(tmp_path), solver_set(tmp_path, QUADPROG), out)) == 3
    err = capsys.readouterr().err
    assert f"cannot write {out / 'environment.json'}" in err and "nothing was run" in err
    assert not (out / "tiny").exists()


def test_export_and_scale_refuse_bad_input_before_writing(tmp_path, capsys):
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    assert main(["export", "--scenario", "nominal", "--out", str(a_file)]) == 2
    assert "exists and is not a folder" in capsys.readouterr().err
    out = tmp_path / "scale"
    assert main(["scale", "--n", "0", "--out", str(out)]) == 2
    assert "must be positive" in capsys.readouterr().err and not out.exists()
    sset = solver_set(tmp_path, '[[solver]]\nbackend = "mine"\ncallable = "no_such_module_y:f"\n')
    assert main(["scale", "--solvers", str(sset), "--out", str(out)]) == 2
    assert "no_such_module_y" in capsys.readouterr().err and not out.exists()
    assert main(["scale", "--repeat", "0", "--out", str(out)]) == 2
    assert "--repeat: must be at least 1" in capsys.readouterr().err and not out.exists()


def test_give_up_after_k_windows_over_the_time_limit(tmp_path, monkeypatch):
    """--give-up-after K: a backend over the limit on each of its first K windows is recorded,
    not solved, on the others; a backend within the limit is solved everywhere."""
    monkeypatch.syspath_prepend(str(HERE))
    scen = tiny_scenario(tmp_path)
    sset = solver_set(
        tmp_path,
        QUADPROG
        + '[[solver]]\nbackend = "fake_slow"\ncallable = "fake_backends:slow"\nvariants = ["cold"]\n',
    )
    out = tmp_path / "res"
    args = run_args(scen, sset, out, "--time-limit", "0.2", "--windows", "0:3")
    code = main([*args, "--give-up-after", "1"])
    assert code == 0  # a documented limit stopped the rows: recorded, the run completed
    df = pd.read_csv(out / "tiny" / "windows.csv").sort_values("window")
    slow = df[df["backend"] == "fake_slow"]
    assert slow["status"].tolist() == ["time_limit", "skipped", "skipped"]
    assert not slow["success"].any()
    assert slow["reason"].iloc[1:].str.contains("first 1 window ").all()
    assert slow["time_median_s"].iloc[1:].isna().all()  # nothing was timed
    quad = df[df["backend"] == "quadprog"]
    assert len(quad) == 3 and quad["success"].all()
    import json

    run = json.loads((out / "tiny" / "run_time.json").read_text())
    assert run["wall_s"] > 0.3 and run["give_up_after"] == 1  # the slow window's 0.3 s at least
    # without the option every window is solved
    out2 = tmp_path / "res2"
    main(run_args(scen, sset, out2, "--time-limit", "0.2", "--windows", "0:3"))
    df2 = pd.read_csv(out2 / "tiny" / "windows.csv")
    assert set(df2[df2["backend"] == "fake_slow"]["status"]) == {"time_limit"}


def test_gurobi_numeric_statuses_are_words():
    """qpsolvers hands Gurobi's status as a number: 9 is its time limit, which the
    time-limit rules (and --give-up-after) must recognise."""
    from walkqp.backends.qpsolvers import _raw_status, classify_status

    assert classify_status(_raw_status("gurobi", {"status": 9})) == "timeout"
    assert classify_status(_raw_status("gurobi", {"status": 7})) == "iteration_limit"
    assert classify_status(_raw_status("gurobi", {"status": 3})) == "infeasible"
    assert _raw_status("gurobi", {"status": 99}) == "gurobi status 99"
