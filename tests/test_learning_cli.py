"""`qubot-fleet experiment qrl` end to end on a tiny map (in-process: no zenoh involved)."""

from __future__ import annotations

import csv

import pytest

from qubot_fleet.cli import main

TINY = "# tiny\n.....\n.###.\nS...G\n"


def test_experiment_qrl_table_csv_and_plot(tmp_path, capsys) -> None:
    pytest.importorskip("matplotlib")
    world = tmp_path / "tiny.txt"
    world.write_text(TINY)
    out_csv, out_png = tmp_path / "r.csv", tmp_path / "r.png"
    code = main(
        [
            "experiment",
            "qrl",
            "--map",
            str(world),
            "--seeds",
            "3",
            "--episodes",
            "40",
            "--alphas",
            "0.1",
            "0.2",
            "--algorithms",
            "qrl",
            "q-learning",
            "--max-steps",
            "200",
            "--csv",
            str(out_csv),
            "--plot",
            str(out_png),
        ]
    )
    assert code == 0
    out, err = capsys.readouterr()
    assert "optimum 4 moves" in out
    lines = [ln for ln in out.splitlines() if ln.startswith(("qrl ", "q-learning "))]
    assert len(lines) == 3  # qrl at two alphas, q-learning at its tuned alpha
    assert "episodes" in err  # progress went to stderr
    rows = list(csv.DictReader(out_csv.open()))
    assert len(rows) == 3 * 3 * 40
    assert {r["algorithm"] for r in rows} == {"qrl", "q-learning"}
    assert out_png.stat().st_size > 1000


@pytest.mark.parametrize(
    "argv, words",
    [
        (["--map", "no_such_world"], "no shipped world"),
        (["--alphas", "1.5"], "stepsize"),
        (["--algorithms", "dqn"], "unknown algorithm"),
        (["--seeds", "0"], "--seeds: must be >= 1, got 0"),
        (["--episodes", "0"], "--episodes: must be >= 1"),
        (["--preset", "quick", "--slip", "1.5"], "--slip: every slip must be in [0, 1]"),
        (["--preset", "quick", "--window", "0"], "--window: must be >= 1, got 0"),
        (["--preset", "quick", "--jobs", "999"], "--jobs: must be between 1 and"),
    ],
)
def test_bad_arguments_are_one_line_errors(argv, words, capsys) -> None:
    assert main(["experiment", "qrl", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0]


def test_malformed_map_names_line_and_column(tmp_path, capsys) -> None:
    bad = tmp_path / "bad.txt"
    bad.write_text("S..\n.x.\n..G\n")
    assert main(["experiment", "qrl", "--map", str(bad)]) == 2
    assert "line 2, column 2" in capsys.readouterr().err


def test_experiments_name_their_values_not_the_flags() -> None:
    """The experiment says which value and why in its own terms (a notebook has no
    flags); only the command maps the name to its flag (above)."""
    from qubot_fleet.experiments.errors import BadValue
    from qubot_fleet.experiments.qrl import fig4_main
    from qubot_fleet.experiments.qrl_config import PRESETS, with_overrides

    with pytest.raises(BadValue) as bad:
        fig4_main("two_routes", None, 0, 10, ["qrl"])
    assert bad.value.name == "seeds" and "--" not in str(bad.value) and "got 0" in bad.value.why
    with pytest.raises(BadValue) as bad:
        with_overrides(PRESETS["quick"], coop_sizes=(0,)).check()
    assert bad.value.name == "coop_sizes" and isinstance(bad.value, ValueError)
