"""Cells off view above in view beyond the intervals: found per task, explained by hand, shown on the page."""

import pytest

from mvbench.errors import MvbenchError
from mvbench.evaluation.results import write_row
from mvbench.reports import aggregate, off_view
from mvbench.reports.leaderboard import load_rows, write_leaderboard
from tests.test_leaderboard import make_row

N = 50


def _results(root):
    # enc-a: 10 of 50 in view and 40 of 50 at +30, in both runs: far beyond the intervals; enc-b: 25 vs 28
    for enc, front, shifted in (("enc-a", 10, 40), ("enc-b", 25, 28)):
        for seed in (0, 1):
            write_row(root, make_row(enc, seed, "front", front, n=N))
            write_row(root, make_row(enc, seed, "front@+30", shifted, n=N))
    return root


def test_only_the_cell_beyond_both_intervals_is_found(tmp_path):
    runs = aggregate.run_scores(load_rows([_results(tmp_path / "eval")]))
    (found,) = off_view.off_view_above(runs)
    assert (found["encoder"], found["condition"], found["runs"]) == ("enc-a", "front@+30 / none", 2)
    assert (found["k_in"], found["n_in"], found["k_off"], found["n_off"]) == (20, 100, 80, 100)
    assert found["off_low"] > found["in_high"]


def test_the_page_shows_the_explanation_or_says_unexplained(tmp_path):
    root = _results(tmp_path / "eval")
    out = tmp_path / "lb"
    write_leaderboard([root], out, name="t", plots=False)
    page = (out / "t.md").read_text()
    assert "## Off-view above in view" in page and "| enc-a | front@+30 / none | 2 | 0.20 [" in page
    assert "**unexplained**" in page
    (out / "t-explanations.yaml").write_text(
        "- {env: MultiView-ButtonPress-v0, encoder: enc-a, condition: front@+30 / none, explanation: the camera sees it}\n"
    )
    write_leaderboard([root], out, name="t", plots=False)
    page = (out / "t.md").read_text()
    assert "| the camera sees it |" in page and "**unexplained**" not in page


def test_a_bad_explanations_file_is_one_line(tmp_path):
    path = tmp_path / "x.yaml"
    path.write_text("- {env: a, encoder: b}\n")
    with pytest.raises(MvbenchError, match="entry 0 must have exactly the keys env, encoder, condition, explanation"):
        off_view.load_explanations(path)
    assert off_view.load_explanations(tmp_path / "none.yaml") == []
