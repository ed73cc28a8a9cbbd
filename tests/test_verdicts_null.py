"""The verdict rule's calibration on simulated tables: identical encoders (the family-wise false-positive rate
after Holm correction is at most 5%) and one encoder truly better (it is found).

The design is the v2 sweep's (leaderboard/sweeps/v2.yaml): 11 encoders, 5 runs each, 5 tasks, 10 episodes per run
and task. A run's success
probability in a task is the task's mean (uniform in 0.1..0.9, one draw per table) plus a run effect of SD
0.18, clipped to 0..1; its score is its successes out of 10. One table is one condition of one setting: its
family is every pair, pooled over the tasks and in each task (55 × 6 = 330 tests), corrected together, as
`mvbench leaderboard` does (:func:`mvbench.reports.verdicts.correct` of :func:`~mvbench.reports.verdicts.comparisons`:
the whole decision, without the bootstrap effect sizes, which decide nothing). v2's families hold its six
conditions together: more tests under one Holm correction, whose family-wise bound holds for any number of valid
p-values, so the one-condition table checks what can fail (the p-values and the correction).
"""

import numpy as np
import scipy.stats

from mvbench.reports import verdicts
from mvbench.reports.aggregate import ScoreMatrix

ENCODERS, RUNS, TASKS, EPISODES, RUN_SD = 11, 5, 5, 10, 0.18
#: Simulated tables under the null; the family-wise rate is checked against the 99.9% quantile of
#: Binomial(TABLES, 0.05), so a rule that holds 5% passes whatever the seed, and one at 15% cannot.
TABLES = 400


def table(rng, lift=0.0):
    """The success matrices of one simulated table: encoder e0 lifted by ``lift`` in every task."""
    means = rng.uniform(0.1, 0.9, TASKS)
    tasks = tuple(f"task-{t}" for t in range(TASKS))
    runs = tuple(f"p{r}/s0" for r in range(RUNS))
    out = []
    for e in range(ENCODERS):
        p = np.clip(means + (lift if e == 0 else 0.0) + rng.normal(0.0, RUN_SD, (RUNS, TASKS)), 0.0, 1.0)
        values = rng.binomial(EPISODES, p) / EPISODES
        out.append(ScoreMatrix(setting={"protocol": "bc"}, score="success",
                               condition={"condition": "front / none", "eval_view": "front", "eval_jitter": "none",
                                          "shift_deg": 0.0, "in_distribution": True, "heldout": False},
                               label=f"e{e}", encoder=f"e{e}", encoder_version="1", pretrain_steps=None, tasks=tasks,
                               runs=runs, values=values, runs_dropped=(), excluded_zero_in_view=0, missing_in_view=0,
                               note=""))  # fmt: skip
    return out


def decide(matrices):
    return verdicts.correct(verdicts.comparisons(matrices))


def test_identical_encoders_get_a_verdict_in_at_most_5_percent_of_tables():
    rng = np.random.default_rng(20260101)
    wrong = uncorrected = 0
    for _ in range(TABLES):
        rows = decide(table(rng))
        assert len(rows) == ENCODERS * (ENCODERS - 1) // 2 * (TASKS + 1) and rows[0]["family_size"] == len(rows)
        wrong += any(r["verdict"] == verdicts.BETTER for r in rows)
        uncorrected += any(r["p"] < verdicts.ALPHA for r in rows)
    bound = scipy.stats.binom.ppf(0.999, TABLES, verdicts.ALPHA)
    print(f"family-wise false-positive rate: {wrong / TABLES:.3f} after Holm, {uncorrected / TABLES:.3f} without")
    assert wrong <= bound, f"{wrong} of {TABLES} null tables had a verdict (at most {bound:.0f} for 5%)"
    assert uncorrected > TABLES / 2  # without the correction the same tests would fire in most tables


def test_a_truly_better_encoder_is_found_pooled():
    """e0 is 0.4 better in every task (before clipping at 1): found against each of the others, pooled."""
    rng = np.random.default_rng(7)
    found = false = 0
    n = 20
    for _ in range(n):
        rows = decide(table(rng, lift=0.4))
        found += sum(r["verdict"] == verdicts.BETTER and r["x"] == "e0" for r in rows if r["task"] == verdicts.POOLED)
        false += sum(r["verdict"] == verdicts.BETTER and "e0" not in (r["x"], r["y"]) for r in rows)
    assert found >= 0.9 * n * (ENCODERS - 1), f"e0 beat the others in {found} of {n * (ENCODERS - 1)} pooled pairs"
    assert false <= 2  # the others are identical
