"""Timed rounds: spread over the scenario's run, fresh worker processes per round, untimed on every core."""

from __future__ import annotations

import multiprocessing as mp
import os
from pathlib import Path

import pandas as pd
import pytest
from test_runner import bench_args, tiny_scenario

from walkqp.bench.replay import round_marks
from walkqp.bench.solving import fresh_fork_server
from walkqp.cli import main


def test_round_marks_spread_the_middle_rounds_evenly_over_the_untimed_rows():
    # five rounds: 0 before the pool, 4 after it, 1-3 at a quarter, half, three quarters
    assert round_marks(5, 100) == [(1, 25), (2, 50), (3, 75)]
    assert round_marks(3, 7) == [(2 - 1, 4)]
    assert round_marks(2, 100) == [] and round_marks(1, 100) == []


def _log_rows(path: Path) -> pd.DataFrame:
    rows = [line.split() for line in path.read_text().splitlines()]
    return pd.DataFrame(rows, columns=["name", "pid", "ppid", "cores", "window"])


@pytest.mark.skipif(not hasattr(os, "sched_getaffinity"), reason="no affinity API")
def test_each_round_has_fresh_workers_and_the_untimed_pool_every_core(tmp_path):
    scen = tiny_scenario(tmp_path, windows=3, push=1)
    log = tmp_path / "solves.log"
    sset = tmp_path / "set.toml"
    entry = (
        '[[solver]]\nbackend = "{0}"\ncallable = "fake_backends:process_recording"\n'
        'variants = ["cold"]\nsettings = {{ log = "{1}", name = "{0}" }}\n'
    )
    sset.write_text(
        'settings = ["high_accuracy"]\ntimed = ["rec"]\nrounds = 3\n'
        + entry.format("rec", log)
        + entry.format("other", log)
    )
    out = tmp_path / "res"
    assert main(bench_args(scen, sset, "--out", str(out), "--jobs", "2")) in (0, 1)
    df = _log_rows(log)
    rec, other = df[df["name"] == "rec"], df[df["name"] == "other"]
    # three rounds of 3 windows, plus the priming solve per round
    assert len(rec) == 3 * 4 and len(other) == 4
    per_round = [rec.iloc[4 * k : 4 * (k + 1)] for k in range(3)]
    pids = [set(r["pid"]) for r in per_round]
    assert all(len(p) == 1 for p in pids)  # one worker per round ...
    assert len(set.union(*pids)) == 3  # ... a new one each round
    # each round's worker is forked from a fork server of its own (a new process image)
    assert len({p for r in per_round for p in r["ppid"]}) == 3
    cores = sorted(os.sched_getaffinity(0))
    if len(cores) >= 2:
        assert set(rec["cores"]) == {str(cores[-1])}  # timed: pinned to a core of its own
        # untimed: every core, although its fork server was started by the pinned parent
        assert set(other["cores"]) == {",".join(str(c) for c in cores)}
    assert os.sched_getaffinity(0) == set(cores)  # the parent is unpinned again
    # round 0 first, round 1 with the untimed pool parked half-way (2 of its 3 windows
    # done, after its priming solve), round 2 last
    order = "".join("r" if n == "rec" else "o" for n in df["name"])
    assert order == "rrrr" + "ooo" + "rrrr" + "o" + "rrrr"
    w = pd.read_csv(out / "tiny" / "windows.csv")
    assert sorted(w[w["backend"] == "rec"]["round"].unique()) == [0, 1, 2]


def test_fresh_fork_server_stops_only_an_idle_server():
    from walkqp.backends.isolation import IsolatedAdapter

    a = IsolatedAdapter("quadprog", "cold", "high_accuracy", 1.0)
    try:
        assert a.pid is not None
        assert fresh_fork_server() is False  # a live worker: the server is kept
    finally:
        a.close()
    if mp.active_children():
        pytest.skip("another test left a worker running")
    assert fresh_fork_server() is True
    assert fresh_fork_server() is False  # none running any more
    b = IsolatedAdapter("quadprog", "cold", "high_accuracy", 1.0)  # starts a new one
    b.close()


def test_the_run_time_limit_reaches_every_time_honouring_backend_natively():
    """``--time-limit`` is each backend's native time limit, the same one a time budget sets.

    So a solve that cannot meet the 20 ms of ``make bench`` is stopped by the
    backend at 20 ms (a recorded ``time_limit`` row) instead of running on.
    """
    from walkqp import backends as B
    from walkqp.backends.budget import honours

    for b in {b for b, _ in B._REGISTRY}:
        if "time" in honours(b) and b != "walkqp":
            assert b in B.NATIVE_TIME_LIMIT, b  # the budget's time option is the run's
    checked = 0
    for b, v in B.available():
        if b not in B.NATIVE_TIME_LIMIT:
            continue
        try:
            adapter = B.make_adapter(b, v, "high_accuracy", 0.02)
        except Exception:  # noqa: BLE001 - a licence refused (gurobi): not this test's subject
            continue
        kwargs = getattr(adapter, "solver_kwargs", None)
        assert kwargs is not None, (b, v)
        assert kwargs[B.NATIVE_TIME_LIMIT[b]] == pytest.approx(0.02), (b, v)
        checked += 1
    assert checked > 0


def test_a_commit_is_not_waited_for_but_reaches_the_worker_before_the_next_solve(rollouts):
    import sys

    from walkqp.backends.isolation import IsolatedAdapter

    sys.path.insert(0, str(Path(__file__).parent))
    qp = rollouts("nominal").windows[0].qp
    with IsolatedAdapter("fake_backends:commit_counting", "cold", "high_accuracy", 1.0) as a:
        first = a.solve(qp, None, None)
        assert first.iterations == 0
        for _ in range(3):
            a.commit(qp, first)  # sent, not acknowledged yet
        assert a._unacked == 3
        assert a.solve(qp, None, None).iterations == 3  # in order: the commits came first
        assert a._unacked == 0  # their acknowledgements were read with the outcomes
        a.commit(qp, first)
        a.reset()  # reads the pending acknowledgement first, then its own
        assert a._unacked == 0
        assert a.solve(qp, None, None).iterations == 0


def test_a_worker_compiling_on_its_first_solve_is_not_killed_on_every_window(tmp_path):
    """A backend whose first solve in a fresh worker outlasts the per-window deadline (a
    numba kernel compiling with a cold cache: 0.05 s x 1 + 2 s margin here) is given its
    start-up time on the untimed priming solve, so the recorded windows are answered;
    before, every fresh worker was killed mid-compile and every window timed out."""
    scen = tiny_scenario(tmp_path, windows=3, push=1)
    sset = tmp_path / "set.toml"
    sset.write_text(
        'settings = ["high_accuracy"]\ntimed = ["slow"]\nrounds = 1\n'
        '[[solver]]\nbackend = "slow"\ncallable = "fake_backends:slow_first_call"\n'
        'variants = ["cold"]\n'
    )
    out = tmp_path / "res"
    main(bench_args(scen, sset, "--out", str(out), "--time-limit", "0.05", "--jobs", "2"))
    df = pd.read_csv(out / "tiny" / "windows.csv")
    assert len(df) == 3
    assert (df["status"] != "timeout").all(), df[["window", "status", "reason"]]
