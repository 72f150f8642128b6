"""``dhc-plan local`` (planner_core.commands.local)."""
import json

import pytest

from planner_core import cli

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def json_run():
    import contextlib
    import io
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        status = cli.main(["local", "--preset", "paper-vi-a", "--json", "--no-figures"])
    return status, out.getvalue(), err.getvalue()


def test_json_output_is_exactly_the_contract(json_run):
    status, out, _ = json_run
    assert status == 0
    doc = json.loads(out)                       # nothing else on stdout
    assert set(doc) == {"states", "solve_seconds", "rewards"}
    assert doc["states"] == 68676 and isinstance(doc["states"], int)
    assert isinstance(doc["solve_seconds"], float) and 0 < doc["solve_seconds"] < 30
    assert set(doc["rewards"]) == {"optimal", "closer", "static", "circle", "random"}
    for name in ("closer", "static", "circle", "random"):
        assert doc["rewards"]["optimal"] >= doc["rewards"][name] - 1e-9


def test_table_and_figures(tmp_path, capsys):
    status = cli.main(["local", "--preset", "paper-vi-a", "--out", str(tmp_path / "figs"), "--rho", "0.002"])
    assert status == 0
    text = capsys.readouterr().out
    assert "states: 68676" in text and "Table I (rho = 0.002" in text
    assert "optimal >= every heuristic: yes" in text
    for name in ("optimal", "closer", "static", "circle", "random"):
        assert any(line.startswith(name) for line in text.splitlines())
    assert "3.15" in text and "2.74" in text                        # the paper's column
    for name in ("fig4_rho_sweep.png", "fig5_trajectory.png"):
        assert (tmp_path / "figs" / name).read_bytes()[:8] == PNG


def test_bad_rho_is_a_clean_error(capsys):
    assert cli.main(["local", "--rho", "1.5", "--no-figures"]) == 2
    assert "rho" in capsys.readouterr().err


def test_scored_table_next_to_the_paper(capsys):
    status = cli.main(["local", "--preset", "paper-vi-a", "--no-figures", "--score", "empirical",
                       "--noise", "rounded", "--horizon", "6", "--runs", "20"])
    assert status == 0
    text = capsys.readouterr().out
    assert "Table I scored by the empirical rule (noise rounded, 6 steps" in text
    assert "optimal / closer: ours" in text and "paper 1.145" in text


def test_scored_json_and_bad_score_arguments(capsys):
    import contextlib
    import io
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert cli.main(["local", "--json", "--no-figures", "--score", "exact", "--horizon",
                         "5"]) == 0
    doc = json.loads(out.getvalue())
    assert doc["scored"]["rule"] == "exact" and doc["scored"]["horizon"] == 5
    assert set(doc["scored"]["rewards"]) == {"optimal", "closer", "static", "circle", "random"}
    assert cli.main(["local", "--no-figures", "--score", "exact", "--horizon", "0"]) == 2
    assert "--horizon" in capsys.readouterr().err
