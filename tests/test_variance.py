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


def test_the_power_analysis_counts_policy_seeds_apart_from_checkpoints():
    """scripts/power_analysis.py: one policy seed per checkpoint is the one-level design with both SDs together;
    more policy seeds shrink only the policy seed's and the episodes' part."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).parents[1] / "scripts" / "power_analysis.py"
    spec = importlib.util.spec_from_file_location("power_analysis", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    one = mod.detectable_nested(0.15, 0.08, 10, 5, 1, 5, 300)
    assert one == pytest.approx(mod.detectable((0.15**2 + 0.08**2) ** 0.5, 10, 5, 5, 300))
    more = mod.detectable_nested(0.15, 0.08, 10, 5, 3, 5, 300)
    floor = mod.detectable_nested(0.15, 0.0, 10**9, 5, 10**9, 5, 300)  # only the checkpoints' spread left
    assert floor < more < one


def test_the_budget_page_says_when_no_seed_variance_is_resolved():
    """scripts/v2_budgets.py: when both seed components are estimated at or below 0 the policy seed's share is
    undefined, and the page says so instead of failing (the budget sweep's cells at 10 episodes did this)."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).parents[1] / "scripts" / "v2_budgets.py"
    spec = importlib.util.spec_from_file_location("v2_budgets", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    result = {"git_sha": "0" * 40, "source": "runs/x", "cells": 4,
              "budgets": {"tcn": {"budgets": {300: {"mean": 0.4, "sd_runs": None, "runs": 1, "cells": 2}}, "chosen": 300}},
              "variance": {"groups": 3, "skipped": 1, "sd_pretrain": 0.0, "sd_policy": 0.0, "sd_binomial": 0.13,
                           "policy_share": None}}  # fmt: skip
    page = mod.to_markdown(result)
    assert "share of the seeds' variance: undefined" in page and "| tcn | 300 | 1 | 0.400 |  | **yes** |" in page
    result["variance"]["policy_share"] = 0.25
    assert "share of the seeds' variance: 0.25." in mod.to_markdown(result)


def _script(name: str):
    import importlib.util
    import sys
    from pathlib import Path

    path = Path(__file__).parents[1] / "scripts" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def test_v2s_cost_model_prices_each_encoder_from_its_own_units(tmp_path):
    """scripts/v2_cost_model.py: a v2 unit is priced as it ran (per episode, per task and run, its multi-task
    pretraining per run); a budget-sweep unit only at the chosen budget, its pretraining at its slowest pace."""
    import json

    mod = _script("v2_cost_model")

    def unit(name, encoder, stages, **extra):
        return {"unit": name, "encoder": encoder, "ok": True, "seconds": 1.0, "cells": 30,
                "stages": {k: {"s": s, "calls": c} for k, (s, c) in stages.items()}, **extra}  # fmt: skip

    v2, budget = tmp_path / "v2", tmp_path / "budget"
    v2.mkdir(), budget.mkdir()
    v2_units = [unit("pixels on A", "pixels", {"episodes": (600.0, 30), "episodes/render": (400.0, 900),
                                                "encoding": (50.0, 1), "policy training": (100.0, 5)}, cells_run=30),
                unit("tcn (pretrain seed 0, 600 steps) on 5 tasks", "tcn",
                     {"episodes": (300.0, 30), "pretraining": (500.0, 1), "policy training": (50.0, 5)}, cells_run=30),
                unit("state on A", "state", {"episodes": (1.0, 1)}, cells_run=0)]  # kept: computed nothing
    (v2 / "sweep-cost.jsonl").write_text(json.dumps({"wall_s": 1.0, "per_unit": v2_units}) + "\n")
    b_units = [unit("vanp (pretrain seed 100, 800 steps) on 5 tasks", "vanp",
                    {"episodes": (200.0, 10), "pretraining": (1600.0, 1), "encoding": (40.0, 5),
                     "policy training": (60.0, 10), "envs": (10.0, 5)}),
               unit("vanp (pretrain seed 101, 800 steps) on 5 tasks", "vanp", {"pretraining": (30.0, 1)}),  # resumed
               unit("vanp (pretrain seed 100, 400 steps) on 5 tasks", "vanp",
                    {"episodes": (900.0, 10), "pretraining": (1000.0, 1)})]  # the other budget: its pace alone
    (budget / "sweep-cost.jsonl").write_text(json.dumps({"wall_s": 1.0, "per_unit": b_units}) + "\n")
    model = mod.load_model(v2, budget)
    px, tcn, vanp = (model["per_encoder"][e] for e in ("pixels", "tcn", "vanp"))
    assert (px["source"], px["episode_s"], px["fixed_s"], px["pretrain_s"]) == ("v2", 2.0, 30.0, 0.0)  # 300 episodes
    assert (tcn["episode_s"], tcn["fixed_s"], tcn["pretrain_s"]) == (1.0, 10.0, 500.0)  # pretraining once per run
    assert vanp["source"] == "budget sweep" and vanp["episode_s"] == 2.0  # 100 in-view episodes, no v2 ratio yet
    assert vanp["fixed_s"] == 40.0 / 5 + 60.0 / 10 + 10.0 / 5  # each stage once per v2 policy
    assert vanp["pretrain_s"] == pytest.approx(1000.0 / 400 * 800)  # the slower pace: 2.5 s a step
    assert "state" in model["missing"] and "pixels" not in model["missing"]
    wall = mod.wall_s(model, runs=5, seeds_per_checkpoint=1, episodes=10, workers=1)
    per_task = {e: 5 * (m["fixed_s"] + 6 * 10 * m["episode_s"]) for e, m in model["per_encoder"].items()}
    assert wall == pytest.approx(sum(5 * v for v in per_task.values()) + 5 * (500.0 + vanp["pretrain_s"]))


def test_the_budget_page_reads_each_task_apart():
    """scripts/v2_budgets.py's per-task table: each task's mean over its runs, validation in-view cells only."""
    mod = _script("v2_budgets")
    row = {"encoder": "tcn", "pretrain_steps": 300, "split": "validation", "train_views": "front", "eval_view": "front"}
    rows = [{**row, "env": "A", "success": 0.2}, {**row, "env": "A", "success": 0.4}, {**row, "env": "B", "success": 1.0},
            {**row, "env": "B", "success": 0.0, "split": "test"}, {**row, "env": "B", "success": 0.0, "eval_view": "left"}]  # fmt: skip
    tasks = mod.per_task(rows)
    assert tasks == {"tcn": {300: {"A": pytest.approx(0.3), "B": 1.0}}}
    assert "| tcn | 300 | 0.30 | 1.00 |" in mod._task_lines(tasks)
