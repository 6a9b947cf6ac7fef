from pathlib import Path

import pytest

from walkqp.cli import main
from walkqp.mpc.scenario import (
    ScenarioError,
    builtin_scenarios,
    load_scenario,
    parse_scenario,
    to_toml,
)

NOMINAL = (Path(__file__).resolve().parent.parent / "scenarios" / "nominal.toml").read_text()


def test_builtin_scenarios_load():
    names = builtin_scenarios()
    assert {"nominal", "perturbed", "variable", "variable-perturbed", "fast"} <= set(names)
    for n in names:
        sc = load_scenario(n)
        assert sc.name == n


def test_resolved_toml_round_trips():
    import tomllib

    sc = load_scenario("perturbed")
    again = parse_scenario(tomllib.loads(to_toml(sc)), "x.toml")
    assert again.replace_run() == sc.replace_run() or again.pushes == sc.pushes
    assert again.gait == sc.gait and again.pushes == sc.pushes and again.sampling == sc.sampling


BAD = [
    ("[gait]\nstepp_length = 0.2\n", "gait.stepp_length", "unknown key"),
    ("[gait]\nstep_length = 'long'\n", "gait.step_length", "must be a number"),
    ("[gait]\nsingle_support = -0.7\n", "gait.single_support", "positive"),
    ("[gait]\ndouble_support = 0.13\n", "gait.double_support", "multiple"),
    ("[mpc]\npreview = 1.51\n", "mpc.preview", "multiple"),
    ("[gait]\nstep_width = 0.05\n", "gait.step_width", "overlap"),
    ("[sampling]\nscheme = 'weird'\n", "sampling.scheme", "one of"),
    ("[sampling]\nscheme = 'variable'\nn_intervals = 10\n", "sampling.n_intervals", "cannot sum"),
    ("[[pushes]]\nwindow = 400\n", "pushes[0].window", "past the last"),
    ("[[gait.footsteps]]\nside = 'left'\nx = 0.0\ny = 0.0\n", "gait.footsteps[0]", "overlaps"),
    ("colour = 'red'\n", "colour", "unknown key"),
]


@pytest.mark.parametrize("text,key,words", BAD)
def test_malformed_scenarios_are_refused_naming_file_and_key(tmp_path, text, key, words, capsys):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ScenarioError) as exc:
        load_scenario(f)
    assert exc.value.key == key and str(f) in str(exc.value) and words in str(exc.value)
    out = tmp_path / "out"
    assert main(["export", "--scenario", str(f), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert str(f) in err and key in err
    assert not out.exists()


def test_toml_syntax_error_and_unknown_name(tmp_path, capsys):
    f = tmp_path / "broken.toml"
    f.write_text("[gait\n")
    assert main(["export", "--scenario", str(f), "--out", str(tmp_path / "o")]) == 2
    assert "broken.toml" in capsys.readouterr().err
    assert main(["export", "--scenario", "no-such-scenario", "--out", str(tmp_path / "o")]) == 2
    assert "nominal" in capsys.readouterr().err  # the message lists the valid names
    assert not (tmp_path / "o").exists()
