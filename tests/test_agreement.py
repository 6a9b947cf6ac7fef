"""walkqp.report.agreement: two runs' project-target ratios and whether their spreads agree."""

from __future__ import annotations

import numpy as np
import pandas as pd

from walkqp.bench.rows import COLUMNS
from walkqp.report.agreement import agreement, main

TIMES = {  # median solve time (s) per entry; builds 5 us (structured) and 15 us (dense)
    ("walkqp", "guess"): 10e-6,
    ("walkqp", "oracle"): 8e-6,
    ("walkqp", "floor"): 6e-6,
    ("pyqpmad", "hot"): 200e-6,
}


def _run(folder, guess_factor: float = 1.0, seed: int = 0) -> None:
    rng = np.random.default_rng(seed)
    rows = []
    for (b, v), t in TIMES.items():
        for r in range(3):
            for w in range(40):
                tt = (
                    t * (guess_factor if v == "guess" else 1.0) * (1 + 0.01 * rng.standard_normal())
                )
                build = 5e-6 if b == "walkqp" else 15e-6
                rows.append(
                    {"scenario": "nominal", "window": w, "backend": b, "variant": v,
                     "settings": "high_accuracy", "status": "optimal", "found": True,
                     "success": True, "time_median_s": tt, "round": r,
                     "window_build_s": build, "step_s": build + tt, "iterations": 1,
                     "objective_error": 0.0}
                )  # fmt: skip
    d = folder / "nominal"
    d.mkdir(parents=True)
    df = pd.DataFrame(rows)
    for col in COLUMNS:  # the table's every column, as a run writes it
        if col not in df:
            df[col] = np.nan
    df[COLUMNS].to_csv(d / "windows.csv", index=False)


def test_identical_runs_agree_and_a_shifted_one_does_not(tmp_path, capsys):
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    _run(a, seed=1)
    _run(b, seed=1)  # the same run again
    _run(c, guess_factor=1.5, seed=1)
    rows = {r["target"]: r for r in agreement(a, b)}
    key = "Median time walkqp guess / oracle (nominal)"
    assert key in rows and rows[key]["overlap"]
    assert abs(rows[key]["a"].measured - 1.25) < 0.02
    assert main([str(a), str(b)]) == 0
    shifted = {r["target"]: r for r in agreement(a, c)}
    assert not shifted[key]["overlap"] and not shifted[key]["inside"]
    assert abs(shifted[key]["b"].measured - 1.875) < 0.03
    out = tmp_path / "agree.md"
    assert main([str(a), str(c), "--out", str(out)]) == 1
    text = out.read_text()
    assert "guess / oracle (nominal)" in text and "**no**" in text
    assert main([str(a), str(tmp_path / "missing")]) == 2
