"""Which tasks a table may use: ``mvbench tasks CONFIG`` measures every candidate and writes the admission table.

    mvbench tasks leaderboard/tasks.yaml --workers 2     # resumable; then leaderboard/tasks.csv and tasks.md

A task enters a table only if it needs the image and the image has what it needs. For each candidate (an env,
its train views and its demo count) the command measures, on the *validation* episodes
(:data:`~mvbench.evaluation.closed_loop.SPLITS`; never the test episodes a table reports) and over several
policy seeds, in view:

* ``state``: BC on the privileged state. It must reach :data:`STATE_MIN`: the task, its demos and the policy
  class are learnable.
* ``pixels``: BC on raw pixels from the train views. It must reach :data:`PIXELS_MIN`: the images carry what
  the policy needs.
* ``blind``: BC with no image at all. It must stay at or below :data:`BLIND_MAX`: the task is not solved by
  replaying the demos open loop from proprioception.
* ``visible``: every key point of the task (:mod:`mvbench.diagnostics.visibility`) is seen from every train
  view in at least :data:`VISIBLE_MIN` of the episodes: the train camera sees what the policy must reach.

The rule is :func:`admit`; the reasons a candidate is refused are written beside it. Cells are ordinary
``mvbench evaluate`` cells under the config's ``out`` (a re-run computes only the missing ones).
"""

from __future__ import annotations

import json
import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
from tqdm import tqdm

from mvbench import checks
from mvbench.cli_args import option
from mvbench.diagnostics.visibility import EARLY_STEPS
from mvbench.errors import MvbenchError, unknown
from mvbench.evaluation.results import wilson
from mvbench.storage import stable_hash, write_atomic

STATE_MIN, PIXELS_MIN, BLIND_MAX, VISIBLE_MIN = 0.9, 0.7, 0.15, 0.9
ENCODERS = ("state", "pixels", "blind")
VISIBILITY_VERSION = 2  # 2: seen within the expert's first steps, not at reset only
"""Bump when :mod:`mvbench.diagnostics.visibility` changes what it measures (its cached shares are keyed by it)."""
TOP_KEYS = ("out", "split", "seeds", "episodes", "visibility_episodes", "tasks")
TASK_KEYS = ("env", "demos", "train_views", "note")
#: Columns of ``tasks.csv``.
FIELDS = ("env", "backend", "train_views", "demos", "seeds", "episodes", "split", "state", "state_low", "state_high",
          "pixels", "pixels_low", "pixels_high", "blind", "blind_low", "blind_high", "pixels_runs", "visible",
          "visible_points", "admitted", "reason", "note")  # fmt: skip


@dataclass(frozen=True)
class Candidate:
    env: str
    demos: int
    train_views: str
    note: str = ""

    @property
    def label(self) -> str:
        return f"{self.env} from {self.train_views}, {self.demos} demos"


@dataclass
class AdmissionConfig:
    path: str
    out: str
    split: str
    seeds: list[int]
    episodes: int
    visibility_episodes: int
    tasks: list[Candidate]

    def eval_config(self, c: Candidate, encoder: str):
        from mvbench.evaluation.evaluate import EvalConfig

        return EvalConfig(encoder=encoder, env=c.env, train_views=c.train_views, eval_views=c.train_views,
                          demos=c.demos, episodes=self.episodes, seeds=list(self.seeds), split=self.split,
                          out=self.out)  # fmt: skip


def load_config(path: str | Path) -> AdmissionConfig:
    """Read and check an admission config (leaderboard/tasks.yaml); one-line errors name the key and value."""
    try:
        return _parse(str(path))
    except MvbenchError as exc:
        raise MvbenchError(f"tasks config {str(path)!r}: {exc}") from None


def _parse(path: str) -> AdmissionConfig:
    from mvbench.envs.registry import TASKS
    from mvbench.evaluation.closed_loop import SPLITS
    from mvbench.evaluation.evaluate import plan

    p = Path(path)
    if not p.is_file():
        raise MvbenchError("does not exist")
    data = yaml.safe_load(p.read_text())
    if not isinstance(data, dict):
        raise MvbenchError(f"must be a mapping of {', '.join(TOP_KEYS)}")
    for key in data:
        if key not in TOP_KEYS:
            raise unknown("key", key, TOP_KEYS)
    for key in ("out", "tasks"):
        if key not in data:
            raise MvbenchError(f"the key {key!r} is required")
    split = data.get("split", "validation")
    if split not in SPLITS:
        raise unknown("split", split, SPLITS)
    seeds = data.get("seeds", [0, 1, 2])
    if not isinstance(seeds, list):
        raise MvbenchError(f"seeds must be a list of integers >= 0, e.g. [0, 1, 2]; got {seeds!r}")
    checks.seed_list("seeds", seeds)
    episodes = checks.positive_int("episodes", data.get("episodes", 20))
    vis = checks.positive_int("visibility_episodes", data.get("visibility_episodes", 50))
    if not isinstance(data["tasks"], list) or not data["tasks"]:
        raise MvbenchError("tasks must be a non-empty list of {env, demos, train_views}")
    cfg = AdmissionConfig(path, str(Path(checks.out_dir("out", data["out"])).absolute()), split, seeds, episodes,
                          vis, [])  # fmt: skip
    for i, t in enumerate(data["tasks"]):
        if not isinstance(t, dict) or "env" not in t:
            raise MvbenchError(f"tasks[{i}] must be a mapping with an env, e.g. {{env: MultiView-Lift-v0, demos: 300}}")
        for key in t:
            if key not in TASK_KEYS:
                raise MvbenchError(f"tasks[{i}]: {unknown('key', key, TASK_KEYS)}")
        if t["env"] not in TASKS:
            raise MvbenchError(f"tasks[{i}]: {unknown('env id', t['env'], TASKS)}")
        c = Candidate(t["env"], checks.positive_int(f"tasks[{i}].demos", t.get("demos", 50)),
                      str(t.get("train_views") or TASKS[t["env"]].train_views), str(t.get("note", "")))  # fmt: skip
        if c in cfg.tasks:
            raise MvbenchError(f"tasks[{i}] repeats {c.label}; give each once")
        for encoder in ENCODERS:
            try:
                plan(cfg.eval_config(c, encoder))
            except MvbenchError as exc:
                raise MvbenchError(f"tasks[{i}] ({c.label}): {exc}") from None
        cfg.tasks.append(c)
    return cfg


# ------------------------------------------------------------------------------------ measuring
def _evaluate(cfg: AdmissionConfig, c: Candidate, encoder: str) -> list[dict]:
    import torch

    from mvbench.evaluation.evaluate import evaluate

    torch.set_num_threads(1)
    return evaluate(cfg.eval_config(c, encoder), progress=False)


def _visibility_seeds(cfg: AdmissionConfig) -> list[int]:
    from mvbench.evaluation.closed_loop import eval_seeds

    return eval_seeds(0, cfg.visibility_episodes, cfg.split)


def visibility_shares(cfg: AdmissionConfig, c: Candidate) -> dict[str, dict[str, float]]:
    """view -> key point -> share of episodes seen; cached under ``out/visibility`` (keyed without paths)."""
    from mvbench.diagnostics.visibility import visibility
    from mvbench.evaluation.closed_loop import parse_view_sets

    seeds = _visibility_seeds(cfg)
    views = list(dict.fromkeys(v for vs in parse_view_sets(c.train_views) for v in vs.views))
    key = stable_hash({"env": c.env, "views": views, "seeds": seeds, "version": VISIBILITY_VERSION}, 20)
    path = Path(cfg.out) / "visibility" / f"{key}.json"
    if path.exists():
        return json.loads(path.read_text())["shares"]
    shares = {v: visibility(c.env, v, seeds) for v in views}
    write_atomic(path, json.dumps({"env": c.env, "views": views, "seeds": [seeds[0], seeds[-1]], "shares": shares},
                                  indent=2))  # fmt: skip
    return shares


def measure(cfg: AdmissionConfig, workers: int = 1, progress: bool = True) -> dict[tuple[Candidate, str], list[dict]]:
    """Every candidate's state, pixels and blind cells (computed where missing): (candidate, encoder) -> rows.

    Jobs run cheapest first (state, blind, then pixels) on ``workers`` spawned processes."""
    jobs = [(c, e) for e in ("state", "blind", "pixels") for c in cfg.tasks]
    out: dict[tuple[Candidate, str], list[dict]] = {}
    bar = tqdm(total=len(jobs), desc="tasks", unit="job", disable=not progress)
    try:
        if workers <= 1:
            for c, e in jobs:
                bar.set_postfix_str(f"{e} on {c.label}")
                out[(c, e)] = _evaluate(cfg, c, e)
                bar.update(1)
        else:
            ctx = multiprocessing.get_context("spawn")  # GL contexts and torch do not survive a fork
            with ProcessPoolExecutor(workers, mp_context=ctx) as pool:
                futures = {pool.submit(_evaluate, cfg, c, e): (c, e) for c, e in jobs}
                for fut, (c, e) in futures.items():
                    try:
                        out[(c, e)] = fut.result()
                    except BrokenProcessPool:  # a worker killed (the OOM killer) or crashed: say so in one line
                        raise MvbenchError(
                            f"a worker died while computing {e} on {c.label} (killed, e.g. out of memory, or crashed); "
                            f"the finished cells are kept in {cfg.out}: run the same command again, with fewer "
                            "--workers if memory is short"
                        ) from None
                    bar.update(1)
    finally:
        bar.close()
    return out


# ------------------------------------------------------------------------------------ the rule
def _rate(rows: list[dict]) -> tuple[float, float, float, list[float]]:
    """Mean over the runs (policy seeds), with the Wilson interval of the pooled episodes, and each run's rate."""
    runs = [r["success"] for r in sorted(rows, key=lambda r: r["seed"])]
    k, n = sum(r["successes"] for r in rows), sum(r["n"] for r in rows)
    lo, hi = wilson(k, n)
    return float(np.mean(runs)), lo, hi, runs


def admit(state: float, pixels: float, blind: float, visible: float) -> tuple[bool, str]:
    """The admission rule (module docstring): (admitted, the reasons it is not, or "")."""
    reasons = []
    if state < STATE_MIN:
        reasons.append(f"state {state:.2f} < {STATE_MIN}: the demos or the policy class do not suffice")
    if pixels < PIXELS_MIN:
        reasons.append(f"pixels {pixels:.2f} < {PIXELS_MIN} in view: the images do not give the policy enough")
    if blind > BLIND_MAX:
        reasons.append(f"blind {blind:.2f} > {BLIND_MAX}: solved without the image")
    if visible < VISIBLE_MIN:
        reasons.append(f"a key point is seen in {visible:.0%} < {VISIBLE_MIN:.0%} of the episodes from the train view")
    return not reasons, "; ".join(reasons)


def table(cfg: AdmissionConfig, rows: dict[tuple[Candidate, str], list[dict]]) -> list[dict]:
    from mvbench.envs.registry import get_task

    out = []
    for c in cfg.tasks:
        rates = {e: _rate(rows[(c, e)]) for e in ENCODERS}
        shares = visibility_shares(cfg, c)
        visible = min(s for view in shares.values() for s in view.values())
        ok, reason = admit(rates["state"][0], rates["pixels"][0], rates["blind"][0], visible)
        rec = {"env": c.env, "backend": get_task(c.env).backend, "train_views": c.train_views, "demos": c.demos,
               "seeds": ",".join(map(str, cfg.seeds)), "episodes": cfg.episodes, "split": cfg.split}  # fmt: skip
        for e in ENCODERS:
            rec[e], rec[f"{e}_low"], rec[f"{e}_high"] = (round(x, 4) for x in rates[e][:3])
        rec["pixels_runs"] = " ".join(f"{x:.2f}" for x in rates["pixels"][3])
        rec["visible"] = round(visible, 4)
        rec["visible_points"] = "; ".join(f"{v}: " + ", ".join(f"{k} {s:.2f}" for k, s in pts.items())
                                          for v, pts in shares.items())  # fmt: skip
        rec.update(admitted=ok, reason=reason, note=c.note)
        out.append(rec)
    return out


def write_table(records: list[dict], out_dir: str | Path, cfg: AdmissionConfig) -> list[Path]:
    """``tasks.csv`` and ``tasks.md`` under ``out_dir``."""
    import pandas as pd

    out_dir = Path(out_dir)
    df = pd.DataFrame(records, columns=list(FIELDS))
    csv = out_dir / "tasks.csv"
    write_atomic(csv, df.to_csv(index=False, float_format="%.4g"))
    md = out_dir / "tasks.md"
    write_atomic(md, to_markdown(df, cfg))
    return [csv, md]


def to_markdown(df, cfg: AdmissionConfig) -> str:
    admitted = df[df["admitted"]]
    lines = [
        "# Task admission",
        "",
        f"Written by `mvbench tasks {Path(cfg.path).as_posix()}` from its cells; do not edit by hand.",
        "",
        f"**{len(admitted)} of {len(df)} candidates admitted**"
        + (": " + ", ".join(f"{r.env} (from {r.train_views}, {r.demos} demos)" for r in admitted.itertuples())
           if len(admitted) else "") + ".",
        "",
        f"The rule (mvbench/diagnostics/admission.py): `state` >= {STATE_MIN} and `pixels` >= {PIXELS_MIN} in view, "
        f"`blind` <= {BLIND_MAX}, and every key point seen from the train view (once within the expert's first "
        f"{EARLY_STEPS} steps) in >= {VISIBLE_MIN:.0%} of {cfg.visibility_episodes} episodes. Success is the mean over policy seeds {', '.join(map(str, cfg.seeds))}"
        f" ({cfg.episodes} {cfg.split} episodes each; the interval is Wilson's over the pooled episodes), BC on "
        "frozen features, in view, demos rendered with `small` jitter.",
        "",
        "| env | train views | demos | state | pixels (per seed) | blind | key points seen | admitted |",
        "|---|---|---|---|---|---|---|---|",
    ]  # fmt: skip

    def ci(r, e):
        return f"{getattr(r, e):.2f} [{getattr(r, e + '_low'):.2f}, {getattr(r, e + '_high'):.2f}]"

    for r in df.itertuples():
        lines.append(f"| {r.env} | {r.train_views} | {r.demos} | {ci(r, 'state')} | {ci(r, 'pixels')} "
                     f"({r.pixels_runs}) | {ci(r, 'blind')} | {r.visible_points} | "
                     f"{'yes' if r.admitted else 'no'} |")  # fmt: skip
    refused = df[~df["admitted"]]
    if len(refused):
        lines += ["", "## Why the others are not admitted", ""]
        lines += [f"- **{r.env}** from {r.train_views}, {r.demos} demos: {r.reason}." for r in refused.itertuples()]
    notes = df[df["note"].astype(str) != ""]
    if len(notes):
        lines += ["", "## Notes", ""] + [f"- **{r.env}** from {r.train_views}: {r.note}" for r in notes.itertuples()]
    return "\n".join(lines) + "\n"


@dataclass
class TasksOptions:
    """What ``mvbench tasks`` is given; each field is one of its options (:mod:`mvbench.cli_args`)."""

    config: str = field(metadata=option("an admission config (YAML), e.g. leaderboard/tasks.yaml", positional=True))
    table_dir: str = field(default="leaderboard", metadata=option(
        "where tasks.csv and tasks.md go (default %(default)s)"))  # fmt: skip
    workers: int = field(default=1, metadata=option("evaluations run at once, in spawned processes (default 1)"))
    dry_run: bool = field(default=False, metadata=option("print the candidates and cells, run nothing"))


def cmd_tasks(opts: TasksOptions) -> int:
    cfg = load_config(opts.config)
    checks.positive_int("--workers", opts.workers)
    if opts.dry_run:
        for c in cfg.tasks:
            print(f"{c.label}: state, blind, pixels x seeds {','.join(map(str, cfg.seeds))}, {cfg.episodes} "
                  f"{cfg.split} episodes each, in view")  # fmt: skip
        print(f"{len(cfg.tasks)} candidates, {len(cfg.tasks) * 3 * len(cfg.seeds)} cells under {cfg.out}")
        return 0
    rows = measure(cfg, opts.workers)
    records = table(cfg, rows)
    for path in write_table(records, opts.table_dir, cfg):
        print(f"wrote {path}")
    for r in records:
        print(f"{'admitted' if r['admitted'] else 'refused '}  {r['env']} from {r['train_views']}, {r['demos']} demos: "
              f"state {r['state']:.2f}, pixels {r['pixels']:.2f}, blind {r['blind']:.2f}, seen {r['visible']:.2f}")  # fmt: skip
    return 0


