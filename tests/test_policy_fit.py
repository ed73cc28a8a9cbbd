"""scripts/policy_fit.py: the fit loss of each stored policy beside the in-view success of the same policy."""

import importlib.util
from pathlib import Path


def _module():
    path = Path(__file__).parents[1] / "scripts" / "policy_fit.py"
    spec = importlib.util.spec_from_file_location("policy_fit", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _identity(encoder: str, seed: int) -> dict:
    return {"env": "E", "encoder": encoder, "weights_hash": f"w-{encoder}-{seed}", "seed": seed, "protocol": "bc",
            "train_views": ["front"], "train_jitter": "small", "demos": 10, "budget": 3000}  # fmt: skip


def _cell(encoder: str, seed: int, view: str, success: float, split: str = "test", jitter: str = "none") -> dict:
    ident = _identity(encoder, seed)
    return {**ident, "train_views": "front", "eval_view": view, "eval_jitter": jitter, "split": split,
            "success": success}  # fmt: skip


def test_fit_loss_is_the_mean_of_the_last_five_logged_losses_and_joins_only_its_own_in_view_test_cells():
    mod = _module()
    history = [{"step": 100 * i, "loss": float(i)} for i in range(1, 8)]  # losses 1..7: the last five are 3..7
    assert mod.fit_loss(history) == 5.0 and mod.fit_loss([]) is None
    policies = [
        {"identity": _identity("a", 0), "history": history},
        {"identity": _identity("a", 1), "history": [{"step": 100, "loss": 1.0}]},
        {"identity": _identity("b", 0), "history": []},
    ]  # an online policy: no loss history, left out
    rows = [_cell("a", 0, "front", 0.2), _cell("a", 1, "front", 0.6),
            _cell("a", 0, "left", 1.0),  # off-view
            _cell("a", 0, "front", 1.0, split="validation"),
            _cell("a", 0, "front", 1.0, jitter="small-heldout"),
            _cell("a", 2, "front", 1.0)]  # a policy not stored  # fmt: skip
    for r in rows:
        r["pretrain_steps"] = 300
    (row,) = mod.fit_table(policies, rows)
    assert row == {"env": "E", "encoder": "a", "pretrain_steps": 300, "policies": 2, "fit_loss_median": 3.0,
                   "in_view_success": 0.4, "in_view_cells": 2}  # fmt: skip
    # a second budget of the same encoder is a row of its own; a policy with no cell found has no budget: left out
    policies.append({"identity": {**_identity("a", 3), "weights_hash": "w-a-600"}, "history": history})
    rows.append({**_cell("a", 3, "front", 0.9), "weights_hash": "w-a-600", "pretrain_steps": 600})
    policies.append({"identity": _identity("a", 7), "history": history})
    labels = [(r["encoder"], r["policies"]) for r in mod.fit_table(policies, rows)]
    assert labels == [("a (300 steps)", 2), ("a (600 steps)", 1)]
    page = mod.to_markdown({"git_sha": "0" * 40, "source": "runs/x", "policies": 3, "table": [row]})
    assert "| a | 2 | 3.0e+00 | 0.40 (2 cells) |" in page
