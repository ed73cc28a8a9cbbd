"""What a design of v2 costs on this machine, per encoder, from v2's own cost lines and the budget sweep's.

    from v2_cost_model import load_model, wall_s
    model = load_model()                       # the kept archives in docs/evidence
    wall_s(model, runs=5, seeds_per_checkpoint=1, episodes=10)

The power analysis (scripts/power_analysis.py --v2-costs) prices its designs with it. For every encoder of
leaderboard/sweeps/v2.yaml it takes, in worker-seconds:

* **per episode**: the ``episodes`` stage of its units over the episodes they ran. From v2's lines (units with
  ``cells_run``) where it has any; otherwise from the budget sweep's units at the chosen budget, which ran in
  view only, scaled by :func:`_length_ratio` (every off-view episode taken to fail and run to the time limit:
  an upper bound);
* **per task and run** (``fixed``): the other stages but pretraining (demos, envs, encoding, policy training), over the
  policies the units trained; a per-task pretraining (``pretrain_per_task``) is counted here too. From v2's lines
  these are amortised as v2 amortises them (an encoder whose features do not change across runs encodes each
  task's demos once); from the budget sweep's, each stage is taken once per policy, as each v2 run has a new
  checkpoint;
* **per run** (``pretrain``): one multi-task pretraining (``pretrain_on: all``): v2's mean where it has ended units,
  otherwise the budget sweep's slowest pace (seconds per step, over both budgets' pretrainings) times the chosen
  steps (a resumed pretraining logs only its remainder, so the slowest pace is the whole run's; v2's mean
  leans low while its units resume).

An encoder that neither has measured is reported as missing, and a design's wall time is then a lower bound.
"""

from __future__ import annotations

import json
import re
from collections import defaultdict
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
EVIDENCE = REPO / "docs" / "evidence"
V2 = REPO / "leaderboard" / "sweeps" / "v2.yaml"
WORKERS = 2
EPISODE_STAGES = ("episodes",)


def _lines(path: Path) -> list[dict]:
    return [json.loads(x) for x in path.read_text().splitlines() if x.strip()] if path.exists() else []


def _top(stages: dict) -> dict[str, tuple[float, int]]:
    return {k: (float(v["s"]), int(v["calls"])) for k, v in stages.items() if "/" not in k}


def _length_ratio(budget_cells: list[dict], v2_cells: list[dict], encoder: str, conditions: int) -> float | None:
    """How much longer ``encoder``'s v2 episodes will be than its in-view budget-sweep ones, at most: an episode's
    cost is its steps (rendering and physics), and an off-view episode that fails runs to the time limit. Per task,
    the in-view mean length of the budget sweep against (in-view + (conditions - 1) x the task's longest episode in
    v2's cells) / conditions, i.e. every off-view episode failing; averaged over the tasks."""
    longest: dict[str, int] = {}
    for c in v2_cells:
        longest[c["env"]] = max(longest.get(c["env"], 0), *(o["length"] for o in c["outcomes"]))
    inview: dict[str, list[float]] = defaultdict(list)
    for c in budget_cells:
        if c["encoder"] == encoder and c["env"] in longest:
            inview[c["env"]].append(c["mean_length"])
    if not inview:
        return None
    now = sum(sum(v) / len(v) for v in inview.values())
    then = sum((sum(v) / len(v) + (conditions - 1) * longest[env]) / conditions for env, v in inview.items())
    return then / now


def load_model(v2_dir: Path = EVIDENCE / "v2-sweep", budget_dir: Path = EVIDENCE / "v2-budgets-sweep",
               config: Path = V2) -> dict:  # fmt: skip
    from mvbench.reports.archive import iter_cells

    cfg = yaml.safe_load(config.read_text())
    chosen = cfg.get("pretrain_steps") or {}
    n_v2 = int(cfg["episodes"])
    v2_cells = list(iter_cells(v2_dir / "cells.jsonl.gz")) if (v2_dir / "cells.jsonl.gz").exists() else []
    budget_cfg = yaml.safe_load((REPO / "leaderboard" / "sweeps" / "v2-budgets.yaml").read_text())
    n_budget = int(budget_cfg["episodes"])
    budget_cells = list(iter_cells(budget_dir / "cells.jsonl.gz")) if (budget_dir / "cells.jsonl.gz").exists() else []
    conditions = {}
    for ev in cfg["evaluations"]:
        k = len(ev["eval_views"].split(","))
        for enc in ev.get("encoders") or cfg["encoders"]:
            conditions[enc] = conditions.get(enc, 0) + k
    model: dict[str, dict] = {}

    per_task = set(cfg.get("pretrain_per_task") or [])
    acc: dict[str, dict] = defaultdict(lambda: {"episode_s": 0.0, "episodes": 0, "fixed_s": 0.0, "policies": 0,
                                                 "pretrain_s": 0.0, "pretrainings": 0, "units": 0})  # fmt: skip
    for line in _lines(v2_dir / "sweep-cost.jsonl"):
        for u in line.get("per_unit") or []:
            if not u.get("cells_run"):
                continue
            st, a = _top(u["stages"]), acc[u["encoder"]]
            a["units"] += 1
            a["episode_s"] += sum(st.get(k, (0.0, 0))[0] for k in EPISODE_STAGES)
            a["episodes"] += u["cells_run"] * n_v2
            shared = u["encoder"] not in per_task and "pretraining" in st  # one multi-task pretraining per run
            a["fixed_s"] += sum(s for k, (s, _) in st.items() if k not in EPISODE_STAGES and not
                                (shared and k == "pretraining"))  # fmt: skip
            a["policies"] += st.get("policy training", (0.0, 0))[1]
            if shared:
                a["pretrain_s"] += st["pretraining"][0]
                a["pretrainings"] += st["pretraining"][1]
    for enc, a in acc.items():
        if a["episodes"] and a["policies"]:
            model[enc] = {"source": "v2", "units": a["units"], "episode_s": a["episode_s"] / a["episodes"],
                          "fixed_s": a["fixed_s"] / a["policies"],
                          "pretrain_s": a["pretrain_s"] / a["pretrainings"] if a["pretrainings"] else 0.0}  # fmt: skip

    pattern = re.compile(r"^(?P<enc>\S+) \(pretrain seed \d+, (?P<steps>\d+) steps\)")
    per: dict[str, dict] = defaultdict(lambda: {"episode_s": 0.0, "episodes": 0, "stage": defaultdict(lambda: [0.0, 0]),
                                                 "pretrain": [], "units": 0})  # fmt: skip
    for line in _lines(budget_dir / "sweep-cost.jsonl"):
        for u in line.get("per_unit") or []:
            m = pattern.match(u["unit"])
            if not m or m["enc"] not in chosen:
                continue
            st, p = _top(u["stages"]), per[m["enc"]]
            if chosen[m["enc"]] != int(m["steps"]):  # the other budget: its pretraining's pace only
                if "pretraining" in st and st["pretraining"][0] > 60:
                    p["pretrain"].append(st["pretraining"][0] / int(m["steps"]))
                continue
            if "pretraining" in st and st["pretraining"][0] > 60:  # a real pretraining, not a cached checkpoint
                p["pretrain"].append(st["pretraining"][0] / int(m["steps"]))  # seconds per step
            runs = st.get("episodes", (0.0, 0))[1]  # one call per cell computed
            if not runs:
                continue
            p["units"] += 1
            p["episode_s"] += sum(st.get(k, (0.0, 0))[0] for k in EPISODE_STAGES)
            p["episodes"] += runs * n_budget
            for k, (s, calls) in st.items():
                if k not in (*EPISODE_STAGES, "pretraining"):
                    p["stage"][k][0] += s
                    p["stage"][k][1] += calls
    for enc, p in per.items():
        if enc in model or not p["episodes"]:
            continue
        ratio = _length_ratio(budget_cells, v2_cells, enc, conditions[enc])
        fixed = sum(s / calls for k, (s, calls) in p["stage"].items() if calls and k in ("encoding", "policy training",
                                                                                     "envs"))  # fmt: skip
        model[enc] = {"source": "budget sweep", "units": p["units"], "in_view_episode_s": p["episode_s"] / p["episodes"],
                      "length_ratio": ratio, "episode_s": p["episode_s"] / p["episodes"] * (ratio or 1.0), "fixed_s": fixed,
                      "pretrain_s": max(p["pretrain"], default=0.0) * chosen[enc]}  # fmt: skip
    return {"encoders": cfg["encoders"], "tasks": len(cfg["envs"]), "conditions": conditions,
            "per_encoder": model, "missing": [e for e in cfg["encoders"] if e not in model],
            "sources": {"v2": _shown(v2_dir / "sweep-cost.jsonl"), "budget": _shown(budget_dir / "sweep-cost.jsonl")}}


def _shown(path: Path) -> str:
    """A path as the evidence names it: relative to the repository when inside it."""
    return str(path.relative_to(REPO)) if path.is_relative_to(REPO) else str(path)


def wall_s(model: dict, runs: int, seeds_per_checkpoint: int, episodes: int, workers: int = WORKERS) -> float:
    """Wall seconds of v2 with ``runs`` checkpoints, ``seeds_per_checkpoint`` policy seeds each and ``episodes``
    per cell, on ``workers`` (encoders without a pretraining count each policy seed as a run of their own)."""
    total = 0.0
    for enc, m in model["per_encoder"].items():
        policies = runs * seeds_per_checkpoint
        per_task = policies * (m["fixed_s"] + model["conditions"][enc] * episodes * m["episode_s"])
        total += model["tasks"] * per_task + runs * m["pretrain_s"]
    return total / workers
