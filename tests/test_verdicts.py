"""Which differences are significant: the verdict rule on small fixtures, and the files the leaderboard writes."""

import pandas as pd

from mvbench.reports import aggregate as agg
from mvbench.reports import verdicts
from mvbench.reports.leaderboard import write_leaderboard
from tests.test_aggregate import A, B, C, matrices_of, row, write

TASKS = (A, B, C)


def fixture():
    """strong: 5 pretraining seeds near 18/20; weak: 5 near 4/20; twin: 5 seeds scoring like weak but
    shuffled; one-a and one-b: one draw each (nothing pretrained). In view only."""
    strong = [(18, 17, 19), (19, 18, 17), (17, 19, 18), (18, 18, 18), (19, 17, 19)]
    weak = [(4, 3, 5), (5, 4, 3), (3, 5, 4), (4, 4, 4), (5, 3, 5)]
    rows = []
    for seed, (s, w, t) in enumerate(zip(strong, weak, weak[::-1])):
        for env, a, b, c in zip(TASKS, s, w, t):
            rows += [row("strong", env, "front", a, pretrain_seed=seed), row("weak", env, "front", b, pretrain_seed=seed),
                     row("twin", env, "front", c, pretrain_seed=seed)]  # fmt: skip
    for env in TASKS:
        rows += [row("one-a", env, "front", 12), row("one-b", env, "front", 2)]
    return rows


def judged(tmp_path):
    m = matrices_of(tmp_path, fixture())
    return verdicts.verdicts(agg.improvement(m), agg.aggregate(m))


def get(table, a, b):
    sel = table[((table.x == a) & (table.y == b)) | ((table.x == b) & (table.y == a))]
    assert len(sel) == 1, (a, b)
    return sel.iloc[0]


def test_every_unordered_pair_once_oriented_to_the_winner(tmp_path):
    t = judged(tmp_path)
    assert len(t) == 10  # 5 encoders, one condition, one score (the in-view reference has no relative score)
    assert (t.p >= 0.5).all()
    r = get(t, "strong", "weak")
    assert (r.x, r.y) == ("strong", "weak")
    assert r.p == 1.0 and r.p_low == 1.0  # every strong run beats every weak run in every task
    assert r.verdict == verdicts.BETTER and r.iqm_disjoint and not r.one_draw


def test_equal_distributions_are_not_significant(tmp_path):
    r = get(judged(tmp_path), "weak", "twin")  # the same scores, other seeds: P(X > Y) = 0.5 exactly
    assert r.p == 0.5 and r.p_low < 0.5 < r.p_high
    assert r.verdict == verdicts.NOT_SIGNIFICANT and not r.iqm_disjoint


def test_one_draw_sides_are_flagged_and_two_single_draws_get_no_verdict(tmp_path):
    t = judged(tmp_path)
    r = get(t, "strong", "one-a")  # 5 runs against one: a verdict, flagged
    assert r.one_draw and r.verdict == verdicts.BETTER
    r = get(t, "one-a", "one-b")  # a zero-width interval from two single runs
    assert r.one_draw and (r.p_low, r.p_high) == (1.0, 1.0) and r.verdict == verdicts.NO_VERDICT


def test_iqm_columns_are_the_aggregates(tmp_path):
    m = matrices_of(tmp_path, fixture())
    aggs = agg.aggregate(m)
    r = get(verdicts.verdicts(agg.improvement(m), aggs), "strong", "weak")
    strong = aggs[(aggs.label == "strong") & (aggs.score == "success")].iloc[0]
    assert (r.iqm_x, r.iqm_x_low, r.iqm_x_high) == (strong.iqm, strong.iqm_low, strong.iqm_high)


def test_leaderboard_writes_the_verdicts(tmp_path):
    write(tmp_path / "eval", fixture())
    write_leaderboard(tmp_path / "eval", tmp_path / "lb", name="t")
    table = pd.read_csv(tmp_path / "lb" / "t-verdicts.csv")
    assert list(table.columns) == list(verdicts.VERDICT_FIELDS) and len(table) == 10
    md = (tmp_path / "lb" / "t-verdicts.md").read_text()
    line = next(x for x in md.splitlines() if x.startswith("- `front / none`"))
    assert line.startswith(
        "- `front / none` (0°): significant: `strong` > `twin` (P 1.00 [1.00, 1.00], IQM intervals "
        "disjoint); `strong` > `weak` (P 1.00 [1.00, 1.00], IQM intervals disjoint)"
    )
    assert "not significant (1): `twin`–`weak`" in line
    assert "no verdict, one draw each (1): `one-a`–`one-b`" in line
    assert "10 pairs were compared (3 between encoders with several runs each)" in md


def test_leaderboard_draws_a_one_run_encoder_with_no_successes(tmp_path):
    """wilson(0, 50)'s lower bound is 1.7e-18, not 0: the shift plot's error bar for a one-run encoder that
    never succeeds must not come out negative (matplotlib refused it, and `mvbench leaderboard` crashed)."""
    from mvbench.evaluation.results import wilson

    assert wilson(0, 50)[0] > 0  # the rounding this test is about; if wilson is made exact, it is moot
    rows = [row("never", env, v, 0, n=50) for env in TASKS for v in ("front", "front@+10")]
    rows += [row("strong", env, v, 40, n=50, pretrain_seed=s) for env in TASKS for v in ("front", "front@+10")
             for s in (0, 1)]  # fmt: skip
    write(tmp_path / "eval", rows)
    paths = write_leaderboard(tmp_path / "eval", tmp_path / "lb", name="t")
    assert tmp_path / "lb" / "t-shift.png" in paths
