"""The probe-as-proxy study: runs are read per checkpoint and task, and the rank correlation's interval is honest."""

import numpy as np
import pytest

from mvbench.reports.proxy import predicts, probe_metrics, run_table, spearman_interval


def _row(encoder, seed, view, success, **kw):
    return {"encoder": encoder, "weights_hash": f"w{seed}", "pretrain_seed": seed, "env": "E", "seed": seed,
            "eval_view": view, "eval_jitter": "none", "success": success, "checkpoint": f"ck{seed}", **kw}  # fmt: skip


def test_runs_pair_each_checkpoint_with_its_off_view_success():
    rows = [_row("tcn", 0, "front", 0.9), _row("tcn", 0, "left", 0.2), _row("tcn", 0, "front@+20", 0.4),
            _row("tcn", 0, "left", 0.9, conditioning="plucker"),  # a remedy row is not the plain protocol
            _row("state", 0, "left", 1.0), _row("tcn", 1, "front", 0.8), _row("tcn", 1, "left", 0.6)]  # fmt: skip
    runs = run_table(rows)
    assert [(r["pretrain_seed"], r["in_view"], r["at_off_view"]) for r in runs] == [(0, 0.9, 0.2), (1, 0.8, 0.6)]
    assert runs[0]["off_view_mean"] == pytest.approx(0.3) and runs[0]["checkpoint"] == "ck0"


def test_missing_seeds_and_checkpoints_are_none_as_a_frames_records_give_them():
    # load_rows(...).to_dict("records") gives NaN for a missing checkpoint or seed; the probe proxy tests `is None`
    nan = float("nan")
    rows = [_row("random-cnn", 3, v, 0.5, checkpoint=nan) for v in ("front", "left")]
    rows += [_row("pixels", 0, v, 0.5, pretrain_seed=nan, checkpoint=nan, weights_hash="wp") for v in ("front", "left")]
    runs = {r["encoder"]: r for r in run_table(rows)}
    assert runs["random-cnn"]["checkpoint"] is None and runs["random-cnn"]["pretrain_seed"] == 3
    assert runs["pixels"]["pretrain_seed"] is None and len(runs) == 2


def test_spearman_interval_covers_a_strong_and_a_null_relation():
    rng = np.random.default_rng(0)
    x = rng.normal(size=40)
    rho, lo, hi = spearman_interval(x, x + 0.3 * rng.normal(size=40))
    assert rho > 0.8 and lo > 0.6 and hi <= 1.0 and predicts(rho, lo)
    rho, lo, hi = spearman_interval(x, rng.normal(size=40))
    assert lo < 0 < hi and not predicts(rho, lo)
    with pytest.raises(ValueError, match=">= 3 pairs"):
        spearman_interval([1, 2], [1, 2])


def test_probe_metrics_average_both_directions():
    views = ("front", "left")
    grid = lambda a, b: {u: {v: (a if (u, v) == views else b if (v, u) == views else 1.0) for v in views} for u in views}  # noqa: E731
    result = {"cosine": {"centred": grid(0.2, 0.4)}, "linear_probe": {"r2": grid(-1.0, 0.0)},
              "retrieval": {"top1": grid(0.1, 0.3)}}  # fmt: skip
    assert probe_metrics(result) == pytest.approx({"centred_cosine": 0.3, "probe_r2": -0.5, "retrieval_top1": 0.2})
