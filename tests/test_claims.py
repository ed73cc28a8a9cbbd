"""`mvbench claims`: each claim's runs, its test and verdict, claims that cannot be measured yet, and the page."""

import json

import numpy as np
import pytest
import yaml

from mvbench.errors import MvbenchError
from mvbench.evaluation.results import write_row
from mvbench.reports import claims
from tests.test_leaderboard import make_row


def _cells(root, successes: dict[str, list[int]], n=10, env="MultiView-ButtonPress-v0"):
    """One in-view cell per run: run i of an encoder is pretraining seed i with policy seed i."""
    for enc, ks in successes.items():
        for i, k in enumerate(ks):
            write_row(root, make_row(enc, i, "front", k, n=n, env=env, pretrain_seed=i))


def _claim(**over):
    base = {"id": "a-beats-b", "paper": "A et al.", "figure": "Table 1", "claim": "a is better than b",
            "paper_result": "0.6 vs 0.4", "kind": "cells", "source": "eval", "x": {"encoder": "enc-a"},
            "y": {"encoder": "enc-b"}, "expect": "better", "differences": "smaller models."}  # fmt: skip
    return base | over


def _write(tmp_path, *entries, **top):
    path = tmp_path / "claims.yaml"
    path.write_text(yaml.safe_dump({"claims": list(entries), **top}))
    return path


def test_a_clear_difference_holds_and_a_reversed_one_does_not(tmp_path):
    _cells(tmp_path / "eval", {"enc-a": [9, 9, 10, 8, 9], "enc-b": [3, 2, 4, 3, 2]})
    path = _write(tmp_path, _claim(), _claim(id="b-beats-a", x={"encoder": "enc-b"}, y={"encoder": "enc-a"}))
    table = claims.evaluate_claims(claims.load_config(path), tmp_path).set_index("id")
    a, b = table.loc["a-beats-b"], table.loc["b-beats-a"]
    assert (a.n_x, a.n_y, a.n_tasks) == (5, 5, 1)
    assert a.mean_x == pytest.approx(0.9) and a.mean_y == pytest.approx(0.28)
    # 5 runs against 5 in one task: the permutation test's smallest two-sided p is 2 / 252; Holm over 2 claims
    assert a.p == pytest.approx(2 / 252) and a.p_adjusted == pytest.approx(4 / 252)
    assert a.verdict == claims.HOLDS and b.verdict == claims.DOES_NOT_HOLD
    assert a.difference_low > 0 and a.level == pytest.approx(1 - 0.05 / 2)


def test_overlapping_runs_are_inconclusive_and_few_runs_are_not_measured(tmp_path):
    _cells(tmp_path / "eval", {"enc-a": [6, 4, 7, 5, 3], "enc-b": [5, 6, 3, 4, 5], "enc-c": [9, 9]})
    path = _write(tmp_path, _claim(), _claim(id="c-beats-b", x={"encoder": "enc-c"}))
    table = claims.evaluate_claims(claims.load_config(path), tmp_path).set_index("id")
    assert table.loc["a-beats-b"].verdict == claims.INCONCLUSIVE
    c = table.loc["c-beats-b"]
    assert c.verdict == claims.NOT_MEASURED and c.reason == "2 and 5 runs; needs 5 each" and np.isnan(c.p)


def test_not_worse_holds_within_the_margin_and_fails_beyond_it(tmp_path):
    _cells(tmp_path / "eval", {"enc-a": [5, 6, 5, 6, 5, 6], "enc-b": [6, 5, 6, 5, 6, 6], "enc-c": [1, 0, 1, 0, 1, 0]})
    matches = _claim(id="a-matches-b", expect="not-worse", margin=0.15)
    worse = _claim(id="c-matches-b", expect="not-worse", margin=0.15, x={"encoder": "enc-c"})
    table = claims.evaluate_claims(claims.load_config(_write(tmp_path, matches, worse)), tmp_path).set_index("id")
    assert table.loc["a-matches-b"].verdict == claims.HOLDS
    assert table.loc["c-matches-b"].verdict == claims.DOES_NOT_HOLD


def test_values_claims_pair_their_seeds(tmp_path):
    (tmp_path / "ev.json").write_text(json.dumps({"m": {"x": [0.5, 0.6, 0.4, 0.7, 0.55], "y": [0.1, 0.2, 0.0, 0.3, 0.1]}}))
    c = _claim(kind="values", source="ev.json", x="m.x", y="m.y", paired=True)
    (row,) = claims.evaluate_claims(claims.load_config(_write(tmp_path, c)), tmp_path).to_dict("records")
    assert row["p"] == pytest.approx(2 / 32)  # every difference positive: 2 of the 2^5 sign patterns are as extreme
    assert row["verdict"] == claims.INCONCLUSIVE  # p 0.0625: five seeds cannot pass 0.05 two-sided when paired
    assert "no p can pass here: the smallest this test gives with these runs is 0.0625" in row["reason"]
    assert row["difference"] == pytest.approx(0.41)


def test_an_error_score_is_better_lower(tmp_path):
    # VANP's offline metric is an error: x ahead means x below y, and the difference is y - x
    errors = {"m": {"x": [1.0, 1.1, 0.9, 1.05, 0.95], "y": [2.0, 2.2, 1.9, 2.1, 2.05]}}
    (tmp_path / "ev.json").write_text(json.dumps(errors))
    lower = _claim(kind="values", source="ev.json", x="m.x", y="m.y", better="lower")
    higher = _claim(id="as-if-higher", kind="values", source="ev.json", x="m.x", y="m.y", paper="B et al.")
    table = claims.evaluate_claims(claims.load_config(_write(tmp_path, lower, higher)), tmp_path).set_index("id")
    a, b = table.loc["a-beats-b"], table.loc["as-if-higher"]
    assert (a.mean_x, a.mean_y) == (pytest.approx(1.0), pytest.approx(2.05))
    assert a.difference == pytest.approx(1.05) and a.difference_low > 0
    assert a.p == pytest.approx(2 / 252) and a.verdict == claims.HOLDS and a.better == "lower"
    assert b.difference == pytest.approx(-1.05) and b.verdict == claims.DOES_NOT_HOLD
    page = claims.to_markdown(table.reset_index(), {"alpha": 0.05, "min_runs": 5}, "claims.yaml")
    assert "(value, lower is better)" in page and "+1.050 [" in page
    with pytest.raises(MvbenchError, match="unknown better of claim 'a-beats-b' 'smaller'"):
        claims.load_config(_write(tmp_path, _claim(better="smaller")))


def test_sign_flip_p_counts_every_sign_pattern():
    assert claims.sign_flip_p([1.0, 1.0, 1.0]) == pytest.approx(2 / 8)
    assert claims.sign_flip_p([1.0, -1.0]) == pytest.approx(1.0)


def test_a_missing_source_says_what_to_run_and_the_page_is_deterministic(tmp_path):
    path = _write(tmp_path, _claim(source="docs/none.jsonl.gz", sweep="leaderboard/sweeps/claims-x.yaml"))
    table, paths = claims.write_claims(path, tmp_path / "out", root=tmp_path)
    assert table.verdict.tolist() == [claims.NOT_MEASURED]
    assert table.reason.tolist() == ["no docs/none.jsonl.gz yet: run `mvbench sweep leaderboard/sweeps/claims-x.yaml`"]
    first = [p.read_bytes() for p in paths]
    claims.write_claims(path, tmp_path / "out", root=tmp_path)
    assert [p.read_bytes() for p in paths] == first
    assert "| a is better than b | A et al., Table 1 |" in paths[1].read_text()


@pytest.mark.parametrize(
    ("entry", "message"),
    [({"kind": "cell"}, "unknown kind of claim 'a-beats-b' 'cell'"), ({"expect": "worse"}, "unknown expect"),
     ({"colour": 1}, "unknown field of claim 'a-beats-b' 'colour'")],
)  # fmt: skip
def test_bad_claims_files_fail_in_one_line(tmp_path, entry, message):
    with pytest.raises(MvbenchError, match=message):
        claims.load_config(_write(tmp_path, _claim(**entry)))
    incomplete = {k: v for k, v in _claim().items() if k != "paper"}
    with pytest.raises(MvbenchError, match="lacks paper"):
        claims.load_config(_write(tmp_path, incomplete))


def test_the_kept_claims_page_is_what_the_command_writes(tmp_path, monkeypatch):
    from pathlib import Path

    monkeypatch.chdir(Path(__file__).resolve().parents[1])
    _, paths = claims.write_claims("leaderboard/claims.yaml", tmp_path)
    for path in paths:
        kept = Path("leaderboard") / path.name
        assert path.read_bytes() == kept.read_bytes(), f"regenerate {kept}: mvbench claims"


def test_each_paper_is_a_family_of_its_own(tmp_path):
    _cells(tmp_path / "eval", {"enc-a": [9, 9, 10, 8, 9], "enc-b": [3, 2, 4, 3, 2]})
    path = _write(tmp_path, _claim(), _claim(id="other-paper", paper="B et al."))
    table = claims.evaluate_claims(claims.load_config(path), tmp_path)
    assert (table.p_adjusted == table.p).all() and (table.level == 0.95).all()  # one claim per family
    assert (table.verdict == claims.HOLDS).all()
