"""Aggregates over runs × tasks: hand-checked IQM, mean and P(X > Y), intervals, relative scores, balance, files."""

import csv
import io
import json

import matplotlib.image
import numpy as np
import pandas as pd
import pytest
import scipy.stats
from rliable import metrics

from mvbench.evaluation.results import ROW_FIELDS, wilson, write_row
from mvbench.reports import aggregate as agg
from mvbench.reports import verdicts
from mvbench.reports.leaderboard import load_rows, summarise, write_leaderboard
from mvbench.storage import stable_hash

A, B, C = "MultiView-ButtonPress-v0", "MultiView-PickPlace-v0", "MultiView-Reach-v0"
#: eval view -> (azimuth offset, shift_deg); `left` is not an azimuth offset of the train view.
VIEWS = {"front": (0.0, 0.0), "front@+10": (10.0, 10.0), "front@+30": (30.0, 30.0), "left": (0.0, 60.0)}


def row(encoder, env, eval_view, successes, n=20, pretrain_seed=None, seed=0, eval_jitter="none", pretrain_steps=None,
        **over):  # fmt: skip
    """One complete result row (schema 4). A pretrained encoder's seeds and budgets have their own weights hash."""
    offset, shift = VIEWS[eval_view]
    weights = f"{encoder}-{env}-p{pretrain_seed}" if pretrain_seed is not None else f"{encoder}-fixed"
    weights += "" if pretrain_steps is None else f"-n{pretrain_steps}"
    config = {"env": env, "encoder": encoder, "weights_hash": stable_hash(weights, 64), "protocol": "bc",
              "train_views": "front", "eval_view": eval_view, "train_jitter": "small", "eval_jitter": eval_jitter,
              "azimuth_offset": offset, "seed": seed, "demos": 50, "budget": 3000, "n": n, "width": 64,
              "quality": "fast", "harness_version": 1, "encoder_version": f"{encoder}=1",
              "policy_version": "BCPolicy=1,Policy=1"} | over  # fmt: skip
    lo, hi = wilson(successes, n)
    return config | {
        "env_version": "v0", "shift_deg": shift, "in_distribution": eval_view == "front" and eval_jitter == "none",
        "pretrain_seed": pretrain_seed, "pretrain_steps": pretrain_steps, "successes": successes,
        "success": successes / n, "ci_low": lo, "ci_high": hi, "auc": None, "max": None, "last4": None,
        "mean_length": 100.0, "mvbench_version": "0.1.0",
        "git_sha": "abc", "cpu_model": "a test CPU", "cpu_capability": "AVX2", "config_hash": stable_hash(config),
        "cell_hash": stable_hash(config),
        "date": "2026-01-01T00:00:00+00:00", "wall_s": 1.0, "schema": 4,
    }  # fmt: skip


def write(root, rows):
    """The rows as cell files; a row of an older schema lacking newer columns is written as that version wrote it."""
    import json

    from mvbench.evaluation.results import ROW_FIELDS, cell_path

    for r in rows:
        if all(k in r for k in ROW_FIELDS):
            write_row(root, r)
        else:
            path = cell_path(root, r["cell_hash"])
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(r))
    return root


def matrices_of(tmp_path, rows):
    return agg.score_matrices(agg.run_scores(load_rows(write(tmp_path / "eval", rows))))


def pick(frame, **where):
    sel = frame
    for k, v in where.items():
        sel = sel[sel[k] == v]
    assert len(sel) == 1, where
    return sel.iloc[0]


# enc-a: pretrain seeds 0..3 (policy seed 0); enc-b: not pretrained, policy seeds 0..2; three tasks.
SUCC_A = {0: (4, 10, 18), 1: (7, 7, 20), 2: (0, 12, 15), 3: (9, 3, 16)}
SUCC_B = {0: (5, 9, 18), 1: (7, 11, 14), 2: (2, 10, 20)}


def hand_fixture():
    rows = []
    for p, ks in SUCC_A.items():
        rows += [row("enc-a", env, "front@+30", k, pretrain_seed=p) for env, k in zip((A, B, C), ks)]
    for s, ks in SUCC_B.items():
        rows += [row("enc-b", env, "front@+30", k, seed=s) for env, k in zip((A, B, C), ks)]
    return rows


def test_iqm_mean_and_improvement_match_a_hand_computation(tmp_path):
    ms = matrices_of(tmp_path, hand_fixture())
    xa = np.array([[k / 20 for k in ks] for ks in SUCC_A.values()])  # runs x tasks, by hand
    xb = np.array([[k / 20 for k in ks] for ks in SUCC_B.values()])
    ma = next(m for m in ms if m.label == "enc-a" and m.score == "success")
    assert ma.tasks == (A, B, C) and ma.runs == ("p0/s0", "p1/s0", "p2/s0", "p3/s0")
    np.testing.assert_array_equal(ma.values, xa)
    table = agg.aggregate(ms)
    for label, x in (("enc-a", xa), ("enc-b", xb)):
        r = pick(table, label=label, score="success")
        assert r.iqm == pytest.approx(scipy.stats.trim_mean(x.ravel(), 0.25))
        assert r["mean"] == pytest.approx(x.mean())
        assert (r.n_runs, r.n_tasks) == x.shape
    # P(a > b): per task, the mean over run pairs of [x > y] + 0.5 [x = y], then the mean over tasks.
    per_task = [np.mean([(x > y) + 0.5 * (x == y) for x in xa[:, t] for y in xb[:, t]]) for t in range(3)]
    poi = agg.improvement(ms)
    ab = pick(poi, x="enc-a", y="enc-b", score="success")
    assert ab.p == pytest.approx(np.mean(per_task)) and (ab.n_runs_x, ab.n_runs_y, ab.n_tasks) == (4, 3, 3)
    assert pick(poi, x="enc-b", y="enc-a", score="success").p == pytest.approx(1 - ab.p)


def test_one_task_improvement_by_hand(tmp_path):
    rows = [row("enc-a", A, "front", k, pretrain_seed=p) for p, k in enumerate((10, 12, 12))]
    rows += [row("enc-b", A, "front", k, seed=s) for s, k in enumerate((12, 8))]
    # pairs (a, b): (10,12) 0, (10,8) 1, (12,12) ½, (12,8) 1, (12,12) ½, (12,8) 1  ->  4 / 6
    assert pick(agg.improvement(matrices_of(tmp_path, rows)), x="enc-a").p == pytest.approx(4 / 6)


def test_vectorised_bootstrap_statistics_equal_rliable():
    rng = np.random.default_rng(3)
    for _ in range(20):
        x = rng.integers(0, 6, size=(rng.integers(1, 6), 3)) / 5  # coarse values: many ties
        y = rng.integers(0, 6, size=(rng.integers(1, 6), 3)) / 5
        assert agg._improvement(x[None], y[None])[0] == pytest.approx(metrics.probability_of_improvement(x, y))
        assert agg._iqm(x[None])[0] == pytest.approx(metrics.aggregate_iqm(x))
        assert agg._mean(x[None])[0] == pytest.approx(metrics.aggregate_mean(x))


def test_intervals_contain_the_estimate_and_are_reproducible(tmp_path):
    rng = np.random.default_rng(0)
    rows = hand_fixture()
    for p in range(5):  # a third encoder with varied rates, so that another seed moves some bound
        rows += [row("enc-c", env, "front@+30", int(rng.integers(0, 38)), n=37, pretrain_seed=p) for env in (A, B, C)]
    ms = matrices_of(tmp_path, rows)
    first, again, other = agg.aggregate(ms), agg.aggregate(ms), agg.aggregate(ms, seed=1)
    pd.testing.assert_frame_equal(first, again)
    assert first[first.score == "relative"].iqm.isna().all()  # no in-view cells here: relative is skipped
    first, other = first[first.score == "success"], other[other.score == "success"]
    for m in ("iqm", "mean"):
        assert (first[f"{m}_low"] <= first[m]).all() and (first[m] <= first[f"{m}_high"]).all()
        assert (first[f"{m}_high"] > first[f"{m}_low"]).all()  # several runs: never a zero-width interval here
    assert not first[["iqm_low", "iqm_high"]].equals(other[["iqm_low", "iqm_high"]])
    poi = agg.improvement(ms)
    pd.testing.assert_frame_equal(poi, agg.improvement(ms))
    assert ((poi.p_low <= poi.p) & (poi.p <= poi.p_high)).all() and len(poi) == 6
    prof = agg.profiles(ms)
    assert ((prof.fraction_low <= prof.fraction) & (prof.fraction <= prof.fraction_high)).all()
    assert len(prof) == 3 * len(agg.TAUS)
    # an interval is drawn from its own generator: dropping an encoder leaves the others' intervals as they were
    alone = agg.aggregate([m for m in ms if m.label != "enc-b"])
    pd.testing.assert_frame_equal(alone.reset_index(drop=True),
                                  again[again.label != "enc-b"].reset_index(drop=True))  # fmt: skip


def test_pretrain_seeds_are_runs_never_pooled_episodes(tmp_path):
    rows = [row("enc-a", A, "front", 0, pretrain_seed=0), row("enc-a", A, "front", 20, pretrain_seed=1)]
    r = pick(agg.aggregate(matrices_of(tmp_path, rows)), score="success")
    assert (r.n_runs, r.runs) == (2, "p0/s0;p1/s0")
    # two runs at 0 and 1: the bootstrap means are 0, 0.5 and 1, so the interval is [0, 1] ...
    assert (r["mean"], r.mean_low, r.mean_high) == (0.5, 0.0, 1.0)
    # ... not the narrow Wilson interval of 20 successes in 40 pooled episodes
    lo, hi = wilson(20, 40)
    assert hi - lo < 0.35 and r.mean_high - r.mean_low == 1.0
    assert r.note == ""  # two runs: no one-draw note


def test_an_encoder_without_a_checkpoint_is_one_run_across_envs(tmp_path):
    """``state`` on two envs whose state sizes differ has two weights hashes but one draw: one run, two tasks
    (labelled by weights hash, it was two runs with a score in one task each, and was skipped)."""
    rows = [row("state", env, "front", k, checkpoint=None, weights_hash=stable_hash(f"state-{env}", 64))
            for env, k in ((A, 16), (B, 12))]  # fmt: skip
    rows += [row("enc-a", A, "front", 10, checkpoint="ckpt/a", weights_hash=stable_hash("a", 64)),
             row("enc-a", B, "front", 10, checkpoint="ckpt/b", weights_hash=stable_hash("b", 64))]  # fmt: skip
    ms = matrices_of(tmp_path, rows)
    state = next(m for m in ms if m.label == "state")
    assert state.runs == ("fixed/s0",) and state.values.shape == (1, 2)
    assert pick(agg.aggregate(ms), label="state")["mean"] == pytest.approx((16 + 12) / 40)
    # checkpoints that record no pretraining seed are still told apart by their weights: two runs, one task each
    enc = next(m for m in ms if m.label == "enc-a")
    assert enc.values is None and len(enc.runs_dropped) == 2 and all(r.startswith("w") for r in enc.runs_dropped)


def test_pretraining_budgets_are_entries_of_their_own_never_pooled_runs(tmp_path):
    succ = {600: {"front": (10, 12), "front@+30": (4, 6)}, 1200: {"front": (16, 18), "front@+30": (12, 14)}}
    rows = [row("enc-a", A, v, ks[p], pretrain_seed=p, pretrain_steps=n) for n, views in succ.items()
            for v, ks in views.items() for p in (0, 1)]  # fmt: skip
    old = row("enc-a", A, "front@+10", 8, pretrain_seed=0, pretrain_steps=600)  # the 600-step checkpoint of seed 0 ...
    del old["pretrain_steps"]
    rows.append(old | {"schema": 3})  # ... in a row written before budgets were a column
    runs = agg.run_scores(load_rows(write(tmp_path / "eval", rows)))
    assert set(runs.label) == {"enc-a (600 steps)", "enc-a (1200 steps)"}
    assert pick(runs, eval_view="front@+10").pretrain_steps == 600  # matched by its weights hash
    shifted = runs[runs.eval_view == "front@+30"].set_index(["pretrain_steps", "run"])
    # relative to the same budget's in-view success, never to the other budget's
    assert shifted.loc[(1200, "p0/s0"), "relative"] == pytest.approx(12 / 16)
    assert shifted.loc[(600, "p1/s0"), "relative"] == pytest.approx(6 / 12)
    table = agg.aggregate(agg.score_matrices(runs))
    for steps, mean in ((600, (4 + 6) / 40), (1200, (12 + 14) / 40)):
        r = pick(table, label=f"enc-a ({steps} steps)", score="success", eval_view="front@+30")
        assert (r.pretrain_steps, r.n_runs, r.runs, r["mean"]) == (steps, 2, "p0/s0;p1/s0", pytest.approx(mean))
    assert len(table[(table.score == "success") & (table.eval_view == "front@+30")]) == 2  # not one pooled entry
    unknown = row("enc-a", A, "front", 9, pretrain_seed=5)  # no budget recorded, and no other row of its weights
    del unknown["pretrain_steps"]
    runs = agg.run_scores(load_rows(write(tmp_path / "eval2", [*rows, unknown | {"schema": 3}])))
    assert pick(runs, run="p5/s0").label == "enc-a (? steps)" and pd.isna(pick(runs, run="p5/s0").pretrain_steps)


def test_tasks_with_their_own_demo_counts_pool_but_a_demo_ladder_does_not(tmp_path):
    # v2: each task has the demo count its admission chose; the tasks still form one setting and one pooled matrix
    own = {A: 300, B: 600, C: 2000}
    rows = [row("enc-a", env, "front", 10 + p, pretrain_seed=p, demos=d) for env, d in own.items() for p in (0, 1)]
    runs = agg.run_scores(load_rows(write(tmp_path / "eval", rows)))
    assert set(runs.demos) == {agg.PER_TASK}
    (m,) = [m for m in agg.score_matrices(runs) if m.score == "success"]
    assert m.tasks == tuple(sorted(own)) and m.values.shape == (2, 3)
    assert "demos per task" in agg.setting_text(m.setting)
    table = agg.aggregate([m])
    assert list(table.demos) == [agg.PER_TASK]
    # a ladder (one task at two demo counts) keeps each count a setting of its own, with integer counts
    ladder = [row("enc-a", A, "front", 10 + p, pretrain_seed=p, demos=d) for d in (50, 300) for p in (0, 1)]
    runs = agg.run_scores(load_rows(write(tmp_path / "ladder", [*ladder, *rows[2:4]])))
    assert sorted(set(runs.demos.astype(int))) == [50, 300, 600]
    assert str(runs.demos.dtype) == "Int64"


def test_one_pretraining_budget_keeps_the_plain_label(tmp_path):
    rows = [row("enc-a", A, "front", 10 + p, pretrain_seed=p, pretrain_steps=600) for p in (0, 1)]
    r = pick(agg.aggregate(matrices_of(tmp_path, rows)), score="success")
    assert (r.label, r.pretrain_steps, r.n_runs) == ("enc-a", 600, 2)


def test_relative_score_is_per_run_and_excludes_zero_in_view(tmp_path):
    in_view = {0: 10, 1: 0, 2: 16}
    shifted = {0: 5, 1: 3, 2: 4, 3: 7}  # pretrain seed 3 has no in-view cell
    rows = [row("enc-a", A, "front", k, pretrain_seed=p) for p, k in in_view.items()]
    rows += [row("enc-a", A, "front@+10", k, pretrain_seed=p) for p, k in shifted.items()]
    runs = agg.run_scores(load_rows(write(tmp_path / "eval", rows)))
    rel = runs[runs.eval_view == "front@+10"].set_index("run")
    assert rel.loc["p0/s0", "relative"] == pytest.approx((5 / 20) / (10 / 20))
    assert rel.loc["p2/s0", "relative"] == pytest.approx((4 / 20) / (16 / 20))
    assert rel.loc[["p1/s0", "p3/s0"], "relative"].isna().all()
    assert rel.loc["p1/s0", "in_view_success"] == 0.0 and pd.isna(rel.loc["p3/s0", "in_view_success"])
    table = agg.aggregate(agg.score_matrices(runs))
    r = pick(table, score="relative", eval_view="front@+10")
    assert (r.n_runs, r.excluded_zero_in_view, r.missing_in_view) == (2, 1, 1)
    assert r["mean"] == pytest.approx((0.5 + 0.25) / 2)
    assert "1 run-task score(s) with in-view success 0" in r.note and "without an in-view cell" in r.note
    assert pick(table, score="success", eval_view="front@+10").n_runs == 4  # the absolute score keeps them all
    assert len(table[table.eval_view == "front"]) == 1  # no relative score of the reference itself


def test_unbalanced_runs_keep_the_common_runs_and_say_so(tmp_path):
    rows = [row("enc-a", env, "front", 10 + p, pretrain_seed=p) for p in (0, 1) for env in (A, B)]
    rows.append(row("enc-a", A, "front", 3, pretrain_seed=2))  # seed 2 never ran on task B
    rows.append(row("enc-c", A, "front", 9))  # enc-c has no cell in task B at all
    ms = matrices_of(tmp_path, rows)
    a = next(m for m in ms if m.label == "enc-a")
    assert a.runs == ("p0/s0", "p1/s0") and a.runs_dropped == ("p2/s0",) and a.values.shape == (2, 2)
    table = agg.aggregate(ms)
    ra, rc = pick(table, label="enc-a"), pick(table, label="enc-c")
    assert ra.runs_dropped == 1 and "dropped 1 run(s)" in ra.note and "p2/s0" in ra.note
    assert ra["mean"] == pytest.approx(np.mean([10, 10, 11, 11]) / 20)
    assert pd.isna(rc.iqm) and rc.n_runs == 0 and f"skipped: no cells in task(s) {B}" in rc.note
    assert agg.improvement(ms).empty  # a skipped encoder is compared with nobody
    md = agg.to_markdown(table)
    assert "| enc-c | 0 × 2 | skipped |" in md and "enc-c, `front / none`, success: skipped" in md


def test_the_iqm_table_shows_means_where_the_matrices_differ_in_shape(tmp_path):
    """An IQM trims a quarter of each end of its matrix's scores: a 3 × 2 matrix's and a 1 × 2 matrix's do not
    compare, so such a table shows the mean and says why; matrices of one shape keep the IQM."""
    rows = [row("enc-a", env, "front", 10 + p + i, pretrain_seed=p) for p in (0, 1, 2) for i, env in enumerate((A, B))]
    rows += [row("enc-b", env, "front", 12) for env in (A, B)]
    table = agg.aggregate(matrices_of(tmp_path / "mixed", rows))
    md = agg.to_markdown(table)
    assert "Success, mean (not IQM: the matrices differ in shape, 3 × 2 and 1 × 2 runs × tasks," in md
    mean = pick(table, label="enc-a")
    assert f"| enc-a | 3 × 2 | {mean['mean']:.2f} [{mean.mean_low:.2f}, {mean.mean_high:.2f}] |" in md
    same = agg.to_markdown(agg.aggregate(matrices_of(tmp_path / "same", rows[:6])))
    assert "Success, IQM [95% interval]:" in same and "not IQM" not in same


def test_conditions_follow_shift_with_left_and_heldout_jitter(tmp_path):
    rows = [row("enc-a", A, v, 10, eval_jitter=j) for v, j in
            (("left", "none"), ("front@+10", "none"), ("front", "small-heldout"), ("front", "none"))]  # fmt: skip
    ms = [m for m in matrices_of(tmp_path, rows) if m.score == "success"]
    assert [m.condition["condition"] for m in ms] == ["front / none", "front / small-heldout", "front@+10 / none",
                                                      "left / none"]  # fmt: skip
    assert [m.condition["heldout"] for m in ms] == [False, True, False, False]
    assert ms[-1].condition["shift_deg"] == 60.0 and ms[0].condition["in_distribution"] is True
    assert all(m.note == agg.ONE_DRAW for m in ms)


def test_leaderboard_writes_aggregates_and_labels_pretrain_seeds(tmp_path):
    rows = [row("enc-a", A, v, k, pretrain_seed=p) for p in (0, 1) for v, k in (("front", 15 + p), ("left", 4))]
    rows += [row("enc-b", A, v, k) for v, k in (("front", 12), ("front@+10", 9))]
    paths = write_leaderboard(write(tmp_path / "eval", rows), tmp_path / "out")
    names = [p.name for p in paths]
    assert names == ["results.csv", "results-summary.csv", "results.md", "results-runs.csv", "results-aggregate.csv",
                     "results-improvement.csv", "results-profiles.csv", "results-verdicts.csv",
                     "results-verdicts.md", "results-heatmap-enc-a.png",
                     "results-heatmap-enc-b.png", "results-shift.png", "results-intervals.png",
                     "results-profiles.png"]  # fmt: skip
    heads = {p.name: next(csv.reader(io.StringIO(p.read_text()))) for p in paths if p.suffix == ".csv"}
    assert heads["results-runs.csv"] == list(agg.RUN_FIELDS)
    assert heads["results-aggregate.csv"] == list(agg.AGGREGATE_FIELDS)
    assert heads["results-improvement.csv"] == list(agg.IMPROVEMENT_FIELDS)
    assert heads["results-profiles.csv"] == list(agg.PROFILE_FIELDS)
    assert heads["results-verdicts.csv"] == list(verdicts.VERDICT_FIELDS)
    for p in paths[9:]:
        img = matplotlib.image.imread(p)
        assert img.ndim == 3 and min(img.shape[:2]) > 100
    md = paths[2].read_text()
    assert "| enc-a (pretrain seed 0) | 0.75 [0.53, 0.89] † |" in md and "| enc-a (pretrain seed 1) |" in md
    assert "| enc-b | 0.60 [0.39, 0.78] † |" in md and "† in distribution" in md
    assert "## Aggregates over runs" in md
    assert "**one draw: intervals over one run are not a verdict** (one run: enc-b)." in md
    assert "Success, mean (not IQM: the matrices differ in shape, 2 × 1 and 1 × 1 runs × tasks" in md
    aggs = list(csv.DictReader(io.StringIO(paths[4].read_text())))
    a_front = next(r for r in aggs if r["label"] == "enc-a" and r["condition"] == "front / none")
    assert (a_front["n_runs"], a_front["runs"], a_front["in_distribution"]) == ("2", "p0/s0;p1/s0", "True")


def test_schema_2_rows_without_the_new_columns_still_make_a_leaderboard(tmp_path):
    cells = tmp_path / "eval" / "cells"
    cells.mkdir(parents=True)
    for v, k in (("front", 14), ("front@+10", 9), ("left", 2)):
        r = {f: x for f, x in row("enc-a", A, v, k).items() if f not in ("pretrain_seed", "in_distribution")}
        (cells / f"{r['cell_hash']}.json").write_text(json.dumps(r | {"schema": 2}))
    loaded = load_rows(tmp_path / "eval")
    assert loaded.pretrain_seed.isna().all() and loaded.in_distribution.isna().all()
    assert summarise(loaded).pretrain_seed.isna().all()
    paths = write_leaderboard(tmp_path / "eval", tmp_path / "out")
    assert {"results-aggregate.csv", "results-shift.png", "results-intervals.png"} <= {p.name for p in paths}
    md = paths[2].read_text()
    assert "†" not in md and "every encoder here has one run" in md
    runs = list(csv.DictReader(io.StringIO(paths[3].read_text())))
    assert {r["run"] for r in runs} == {f"w{stable_hash('enc-a-fixed', 64)[:12]}/s0"}
    rel = {r["eval_view"]: r["relative"] for r in runs}
    assert float(rel["front@+10"]) == pytest.approx(9 / 14) and rel["front"] == "1.0"
    assert list(ROW_FIELDS) == next(csv.reader(io.StringIO(paths[0].read_text())))
