"""The nested variance study recovers the pretraining- and policy-seed components it is given."""

import numpy as np
import pytest

from mvbench.reports.variance import group_components, nested_components


def _rows(rng, groups=400, checkpoints=2, seeds=2, n=50, sd_pretrain=0.15, sd_policy=0.08, p=0.5):
    rows = []
    for g in range(groups):
        for c in range(checkpoints):
            pc = p + rng.normal(0, sd_pretrain)
            for s in range(seeds):
                rate = float(np.clip(pc + rng.normal(0, sd_policy), 0.02, 0.98))
                k = int(rng.binomial(n, rate))
                rows.append({"encoder": f"e{g}", "env": "E", "eval_view": "front", "pretrain_seed": c, "seed": s,
                             "n": n, "successes": k})  # fmt: skip
    return rows


def test_components_are_recovered_from_a_simulated_cross():
    out = nested_components(_rows(np.random.default_rng(0)))
    assert out["groups"] == 400
    assert out["sd_pretrain"] == pytest.approx(0.15, abs=0.025)
    assert out["sd_policy"] == pytest.approx(0.08, abs=0.025)
    assert out["sd_binomial"] == pytest.approx(np.sqrt(0.25 / 50), abs=0.01)
    assert 0.1 < out["policy_share"] < 0.4  # 0.08^2 / (0.08^2 + 0.15^2) = 0.22


def test_no_policy_seed_effect_gives_a_share_near_zero():
    out = nested_components(_rows(np.random.default_rng(1), sd_policy=0.0))
    assert abs(out["var_policy"]) < 0.002 and out["policy_share"] < 0.1


def test_an_incomplete_cross_or_a_pinned_group_is_left_out():
    rows = _rows(np.random.default_rng(2), groups=1)
    assert group_components(rows[:-1]) is None  # one (checkpoint, seed) run missing
    assert group_components([r for r in rows if r["seed"] == 0]) is None  # one policy seed: nothing nested
    pinned = [{**r, "successes": r["n"]} for r in rows]  # every episode succeeds: no information
    assert nested_components(pinned) == {"groups": 0, "skipped": 1}
