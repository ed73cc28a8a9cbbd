"""Which differences hold: the permutation test, Holm's correction, one-run rows, per-task verdicts, the words
and the files the leaderboard writes."""

import itertools

import numpy as np
import pandas as pd
import pytest

from mvbench.reports import verdicts, verdicts_text
from mvbench.reports.leaderboard import write_leaderboard
from mvbench.reports.permutation import permutation_p, smallest_p
from mvbench.reports.verdicts import BETTER, NOT_SIGNIFICANT, ONE_RUN, POOLED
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


def judged(tmp_path, rows=None):
    return verdicts.verdicts(matrices_of(tmp_path, fixture() if rows is None else rows))


def get(table, a, b, task=POOLED, condition="front / none"):
    sel = table[(((table.x == a) & (table.y == b)) | ((table.x == b) & (table.y == a))) & (table.task == task)
                & (table.condition == condition)]  # fmt: skip
    assert len(sel) == 1, (a, b, task)
    return sel.iloc[0]


# ------------------------------------------------------------------------------------ the permutation test


def brute_force(x, y):
    """The two-sided p over every relabelling of each task's runs, enumerated."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    z, nx = np.vstack([x, y]), len(x)
    per_task = []
    for t in range(z.shape[1]):
        ds = []
        for chosen in itertools.combinations(range(len(z)), nx):
            mask = np.zeros(len(z), bool)
            mask[list(chosen)] = True
            ds.append(z[mask, t].mean() - z[~mask, t].mean())
        per_task.append(np.array(ds))
    total = np.zeros(1)
    for ds in per_task:
        total = (total[:, None] + ds[None, :]).ravel()
    observed = (x.mean(axis=0) - y.mean(axis=0)).sum()
    return float(np.mean(np.abs(total) >= abs(observed) - 1e-12))


@pytest.mark.parametrize("seed", range(8))
def test_the_p_value_counts_every_relabelling_within_tasks(seed):
    rng = np.random.default_rng(seed)
    nx, ny, tasks = rng.integers(2, 5), rng.integers(2, 5), rng.integers(1, 4)
    x = rng.binomial(50, rng.uniform(0.2, 0.8), (nx, tasks)) / 50  # success rates: on the grid 1/50, exact
    y = rng.binomial(50, rng.uniform(0.2, 0.8), (ny, tasks)) / 50
    assert permutation_p(x, y) == pytest.approx(brute_force(x, y), abs=1e-12)


@pytest.mark.parametrize("seed", range(4))
def test_scores_off_any_grid_give_an_upper_bound(seed):
    rng = np.random.default_rng(100 + seed)
    x, y = rng.uniform(0, 1.4, (4, 2)), rng.uniform(0, 1.4, (3, 2))  # relative scores: no common grid
    exact = brute_force(x, y)
    assert exact <= permutation_p(x, y) <= exact + 0.01


def test_the_smallest_p_is_the_two_extreme_relabellings():
    assert permutation_p(np.ones((5, 1)), np.zeros((5, 1))) == pytest.approx(smallest_p(5, 5)) == pytest.approx(2 / 252)
    assert permutation_p(np.ones((5, 3)), np.zeros((5, 3))) == pytest.approx(smallest_p(5, 5, 3))
    assert permutation_p(np.ones((5, 1)), np.zeros((4, 1))) == pytest.approx(smallest_p(5, 4)) == pytest.approx(1 / 126)
    assert permutation_p(np.full((3, 2), 0.4), np.full((4, 2), 0.4)) == 1.0


def test_holm_is_statsmodels_holm():
    from statsmodels.stats.multitest import multipletests

    p = np.random.default_rng(3).uniform(0, 0.02, 40)
    p[[4, 9]] = p[2]  # ties
    np.testing.assert_allclose(verdicts.holm(p), multipletests(p, method="holm")[1], rtol=0, atol=1e-15)


# ------------------------------------------------------------------------------------------- the table


def test_every_pair_once_per_condition_and_task_oriented_to_the_higher_mean(tmp_path):
    t = judged(tmp_path)
    assert list(t.columns) == list(verdicts.VERDICT_FIELDS)
    assert len(t) == 10 * 4  # 5 encoders; pooled and in each of 3 tasks; the in-view reference has no relative score
    assert list(dict.fromkeys(t.task)) == [POOLED, *TASKS] and (t.difference >= 0).all()
    r = get(t, "strong", "weak")
    assert (r.x, r.y, r.n_tasks) == ("strong", "weak", 3) and r.difference == pytest.approx(r.mean_x - r.mean_y)
    assert r.p == pytest.approx(smallest_p(5, 5, 3)) and r.verdict == BETTER
    assert r.p_improvement == 1.0  # every strong run beats every weak run in every task


def test_holm_corrects_every_pair_of_the_family_together(tmp_path):
    t = judged(tmp_path)
    tested = t[t.p.notna()]
    assert len(tested) == 12 and (t.family_size == 12).all()  # 3 pairs of 5-run encoders × (pooled + 3 tasks)
    np.testing.assert_allclose(tested.p_adjusted, verdicts.holm(tested.p.to_numpy()))
    assert ((tested.p_adjusted < verdicts.ALPHA) == (tested.verdict == BETTER)).all()
    r = get(t, "strong", "weak", task=A)  # 5 runs against 5 in one task: p 2/252, too big for Holm over 12
    assert r.p == pytest.approx(2 / 252) and r.p_adjusted > verdicts.ALPHA and r.verdict == NOT_SIGNIFICANT


def test_identical_distributions_are_not_significant(tmp_path):
    r = get(judged(tmp_path), "weak", "twin")  # the same scores, other seeds
    assert r.difference == 0 and r.p == 1.0 and r.verdict == NOT_SIGNIFICANT


def test_a_one_run_side_gets_no_p_and_no_verdict(tmp_path):
    t = judged(tmp_path)
    for a, b in (("strong", "one-a"), ("one-a", "one-b")):
        r = get(t, a, b)
        assert r.verdict == ONE_RUN and pd.isna(r.p) and pd.isna(r.p_adjusted) and not pd.isna(r.p_improvement)
    assert (t[t.verdict == ONE_RUN][["n_runs_x", "n_runs_y"]].min(axis=1) == 1).all()


def test_an_encoder_missing_a_condition_is_left_out_of_its_comparisons(tmp_path):
    rows = fixture() + [row(e, env, "front@+10", 9, pretrain_seed=s) for e in ("strong", "weak") for env in TASKS
                        for s in range(5)]  # fmt: skip
    t = judged(tmp_path, rows)
    for score in ("success", "relative"):
        shifted = t[(t.condition == "front@+10 / none") & (t.score == score)]
        assert {frozenset(p) for p in zip(shifted.x, shifted.y)} == {frozenset(("strong", "weak"))}
        assert list(shifted.task) == [POOLED, *TASKS]


def opposite_effects():
    """a far ahead of b on A, far behind on B: pooled they are even, per task each wins one."""
    rows = []
    for s in range(5):
        for env, ka, kb in ((A, 17 + s % 3, 3 + s % 2), (B, 2 + s % 2, 16 + s % 3)):
            rows += [row("a", env, "front", ka, pretrain_seed=s), row("b", env, "front", kb, pretrain_seed=s)]
    return rows


def test_opposite_effects_in_two_tasks_are_two_per_task_verdicts_not_one_pooled(tmp_path):
    t = judged(tmp_path, opposite_effects())
    assert len(t) == 3 and (t.family_size == 3).all()
    pooled = get(t, "a", "b")
    assert pooled.difference == pytest.approx(0) and pooled.verdict == NOT_SIGNIFICANT
    on_a, on_b = get(t, "a", "b", task=A), get(t, "a", "b", task=B)
    assert (on_a.x, on_a.verdict, on_b.x, on_b.verdict) == ("a", BETTER, "b", BETTER)
    assert on_a.p_adjusted == pytest.approx(3 * 2 / 252)  # Holm: the smallest of 3 p-values times 3
    text = verdicts_text.summary(t)
    assert f"On {A} at `front` (0°): a > b (+0.72)." in text
    assert f"On {B} at `front` (0°): b > a (+0.72)." in text
    assert "Nothing else differs after Holm correction across 3 pairs." in text


def test_a_pooled_verdict_names_the_tasks_where_the_other_encoder_is_ahead(tmp_path):
    rows = []
    for s in range(5):
        for env, ka, kb in ((A, 17 + s % 3, 3 + s % 2), (B, 9 + s % 2, 9 + 2 * s % 3), (C, 18 - s % 2, 4 + s % 3)):
            rows += [row("a", env, "front", ka, pretrain_seed=s), row("b", env, "front", kb, pretrain_seed=s)]
    t = judged(tmp_path, rows)
    assert get(t, "a", "b").verdict == BETTER and get(t, "a", "b", task=B).x == "b"
    assert get(t, "a", "b", task=B).verdict == NOT_SIGNIFICANT
    text = verdicts_text.summary(t)
    assert f"a > b (+0.44; b ahead on {B} by 0.03, not significantly)." in text


def test_a_tied_task_is_not_named_as_one_where_the_other_encoder_is_ahead(tmp_path):
    rows = []
    for s in range(5):  # b is better on A and B; on C both succeed equally often (a tie is ordered a first)
        for env, ka, kb in ((A, 3 + s % 2, 17 + s % 3), (B, 4 + s % 2, 15 + s % 3), (C, 10, 10)):
            rows += [row("a", env, "front", ka, pretrain_seed=s), row("b", env, "front", kb, pretrain_seed=s)]
    t = judged(tmp_path, rows)
    assert get(t, "a", "b").x == "b" and get(t, "a", "b", task=C).x == "a"  # the tie's row is a over b
    text = verdicts_text.summary(t)
    assert "b > a (+" in text and "ahead on" not in text


def test_one_task_has_its_rows_under_its_name(tmp_path):
    t = judged(
        tmp_path, [row(e, A, "front", k + s, pretrain_seed=s) for e, k in (("a", 14), ("b", 2)) for s in range(5)]
    )
    assert list(t.task) == [A] and t.iloc[0].verdict == BETTER  # family of 1: p 2/252 holds


# ------------------------------------------------------------------------------------------- the words


def test_the_summary_names_only_the_verdicts_that_hold(tmp_path):
    text = verdicts_text.summary(judged(tmp_path))
    assert text.startswith("## Summary\n")
    assert "**Success.** `x > y`: x's mean success is higher, after Holm correction" in text
    assert "Pooled over the 3 tasks at `front` (0°): strong > twin (+0.70), weak (+0.70)." in text
    assert "Nothing else differs after Holm correction across 12 pairs." in text
    assert "No verdict involves one-a or one-b: they have one run each." in text
    assert "a task's permutation test cannot give p below 0.0079, and Holm's first threshold is 0.05/12" in text
    assert "weak >" not in text and "twin >" not in text


def test_a_cell_that_beats_every_other_encoder_says_all_others():
    beaten = verdicts_text._beaten_text
    assert beaten(["a", "b", "c"], {"a", "b", "c"}) == "all others"
    assert beaten(["a", "b"], {"a", "b"}) == "a, b"  # two: named
    assert beaten(["a", "b", "c"], {"a", "b", "c", "d", "e"}) == "all but d, e"
    assert beaten(["a"], {"a", "b", "c", "d"}) == "a"  # most are not beaten: name the beaten one


def test_the_compact_table_marks_the_verdicts_and_one_run_rows(tmp_path):
    from mvbench.reports import aggregate as agg

    m = matrices_of(tmp_path, fixture())
    pooled, per_task = agg.aggregate(m), agg.aggregate(verdicts.task_matrices(m))
    table = verdicts_text.compact_table(pooled, per_task, verdicts.verdicts(m, pd.concat([pooled, per_task])), "t")
    lines = table.splitlines()
    assert "| task | encoder | runs | front / none † (0°) |" in lines
    strong = next(x for x in lines if x.startswith("| all (3 tasks) |"))  # the first encoder of the pooled rows
    assert strong == "| all (3 tasks) | one-a | 1, no verdict | 0.60 |"  # one run: no interval
    assert any(x.startswith("|  | strong | 5 | 0.90 [") and x.endswith("**> twin, weak** |") for x in lines)
    assert sum(x.startswith(f"| {env} | one-a |") for x in lines for env in TASKS) == 3


def test_leaderboard_writes_the_verdicts_and_opens_with_the_summary(tmp_path):
    write(tmp_path / "eval", fixture())
    write_leaderboard(tmp_path / "eval", tmp_path / "lb", name="t", plots=False)
    table = pd.read_csv(tmp_path / "lb" / "t-verdicts.csv")
    assert list(table.columns) == list(verdicts.VERDICT_FIELDS) and len(table) == 40
    md = (tmp_path / "lb" / "t.md").read_text()
    heads = [x for x in md.splitlines() if x.startswith("## ")]
    assert heads == ["## Summary", "## Success by condition", "## Off-view above in view", "## Success per checkpoint",
                     "## Aggregates over runs"]  # fmt: skip
    vmd = (tmp_path / "lb" / "t-verdicts.md").read_text()
    assert "12 pairs corrected together; 2 hold." in vmd
    line = next(x for x in vmd.splitlines() if x.startswith("- `front` (0°), pooled over 3 tasks:"))
    assert "**`strong` > `twin`** (difference 0.70, p 1.2e-07, p_adj 1.5e-06; P(X > Y) 1.00 [1.00, 1.00])" in line
    assert line.endswith("not significant: 1; no verdict, one run: 7.")


def test_leaderboard_draws_a_one_run_encoder_with_no_successes(tmp_path):
    """A one-run encoder that never succeeds (a zero-width interval at 0) beside one with two runs: the shift
    plot draws it (the earlier plot's Wilson error bar for it came out negative, and `mvbench leaderboard` crashed)."""
    rows = [row("never", env, v, 0, n=50) for env in TASKS for v in ("front", "front@+10")]
    rows += [row("strong", env, v, 40, n=50, pretrain_seed=s) for env in TASKS for v in ("front", "front@+10")
             for s in (0, 1)]  # fmt: skip
    write(tmp_path / "eval", rows)
    paths = write_leaderboard(tmp_path / "eval", tmp_path / "lb", name="t")
    assert tmp_path / "lb" / "t-shift.png" in paths
