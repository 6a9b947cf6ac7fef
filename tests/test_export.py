import numpy as np
import pandas as pd
import pytest

from walkqp.cli import main


def test_export_writes_the_five_files_readable_like_qpbenchmark(tmp_path, capsys):
    scen = tmp_path / "short.toml"
    from pathlib import Path

    text = (Path(__file__).resolve().parent.parent / "scenarios" / "perturbed.toml").read_text()
    text = text.replace('name = "perturbed"', 'name = "short"').replace(
        "windows = 300", "windows = 140"
    )
    scen.write_text(text)
    assert main(["export", "--scenario", str(scen), "--out", str(tmp_path / "out")]) == 0
    out = tmp_path / "out"
    df = pd.read_parquet(out / "short.parquet", engine="pyarrow")
    assert list(df.columns) == ["P", "q", "G", "h", "A", "b", "lb", "ub", "name"]
    assert len(df) == 140 and df["name"].iloc[3] == "short_w3"
    # reshape as qpbenchmark's ParquetTestSet does and check the stored window solves like the reference
    row = df.iloc[132]
    n = row["q"].size
    P = (
        row["P"].copy().reshape(-1, n)
    )  # copies: pyarrow's arrays are read-only, as qpbenchmark notes
    G = row["G"].copy().reshape(-1, n)
    assert P.shape == (150, 150) and G.shape[0] == row["h"].size
    import qpsolvers

    x = qpsolvers.solve_qp(P, row["q"].copy(), G, row["h"].copy(), solver="quadprog")
    win = pd.read_csv(out / "short.windows.csv")
    assert list(win.columns) == [
        "window",
        "t",
        "n_vars",
        "n_ineq",
        "n_eq",
        "rows_per_sample",
        "intervals_ms",
        "sampling_id",
        "support",
        "status",
        "n_active",
        "active",
    ]
    active = [int(a) for a in win["active"].iloc[132].split()]
    assert win["n_active"].iloc[132] == len(active) == 12
    assert np.allclose(G[active] @ x, row["h"][active], atol=1e-8)
    rps = [int(v) for v in win["rows_per_sample"].iloc[0].split()]
    assert sum(rps) == win["n_ineq"].iloc[0] and len(rps) == 75
    tr = pd.read_csv(out / "short.trajectory.csv")
    assert {
        "t",
        "com_x",
        "com_y",
        "com_vx",
        "com_vy",
        "com_ax",
        "com_ay",
        "zmp_x",
        "zmp_y",
        "support",
    } <= set(tr.columns)
    assert set(tr["support"]) == {"left", "right", "double"}
    fs = pd.read_csv(out / "short.footsteps.csv")
    assert list(fs.columns) == ["index", "side", "x", "y", "t_start", "t_end", "yaw"]
    assert (out / "short.scenario.toml").read_text().count("[[pushes]]") == 1


def test_export_of_a_too_strong_push_keeps_the_windows_before(tmp_path, capsys):
    from pathlib import Path

    text = (Path(__file__).resolve().parent.parent / "scenarios" / "perturbed.toml").read_text()
    text = (
        text.replace("velocity = [0.0, 0.04]", "velocity = [0.0, 2.5]")
        .replace("window = 132", "window = 10")
        .replace("windows = 300", "windows = 40")
    )
    scen = tmp_path / "shove.toml"
    scen.write_text(text)
    code = main(["export", "--scenario", str(scen), "--out", str(tmp_path / "o")])
    assert code == 1
    err = capsys.readouterr().err
    assert "ended early" in err and "window" in err
    win = pd.read_csv(tmp_path / "o" / "perturbed.windows.csv")
    assert (win["status"].iloc[:10] == "optimal").all()
    assert win["status"].iloc[-1] in ("infeasible", "fall")


@pytest.mark.parametrize("name", ["nominal"])
def test_build_is_cheap_next_to_solve(rollouts, name):
    # not a timing assertion: the built window reuses the precomputed Hessian object
    ro = rollouts(name)
    assert all(w.qp.P is ro.windows[0].qp.P for w in ro.windows)
