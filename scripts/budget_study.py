"""In-view success against pretraining budget, per pretrained encoder, over pretraining seeds.

    python scripts/budget_study.py --out ../mvbench-budget                 # resumable; run it again to go on
    python scripts/budget_study.py --out ../mvbench-budget --report docs/evidence/budget

Each (encoder, pretraining seed) is pretrained once, on the default checkpoint's data and settings
(:mod:`mvbench.train.quick`: 20 paired front+wrist demos of the env, ``small`` jitter, one torch thread),
for the largest budget, with snapshots at the smaller ones (``PretrainConfig.snapshots``: the
checkpoint a shorter run ends with, bit for bit; so the 1x snapshot *is* the default checkpoint of
that seed). Every budget's checkpoint is then evaluated in view (the quick preset's BC policy, train
and eval view ``front``). Budgets are multiples of each encoder's CPU default ``steps``. Loops run
seed by seed, so an interrupted study has whole seeds. ``--report`` writes the table (CSV, Markdown)
and the plot from the cells alone.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

ENCODERS = ("tcn", "vanp", "mae", "mv-mae", "vipila")
FRACTIONS = (0.5, 1.0, 2.0, 4.0)


def budgets(encoder: str, fractions) -> list[int]:
    from mvbench.encoders.registry import encoder_class

    return [max(1, round(f * encoder_class(encoder).defaults["steps"])) for f in fractions]


def run(args) -> None:
    from mvbench.data.demo_sets import demo_set
    from mvbench.evaluation.evaluate import EvalConfig, evaluate, plan
    from mvbench.train.pretrain import PretrainConfig, pretrain
    from mvbench.train.quick import PRETRAIN_DEMOS, PRETRAIN_JITTER, PRETRAIN_THREADS, PRETRAIN_VIEWS

    out = Path(args.out)
    for enc in args.encoders:  # everything checked before any work
        plan(EvalConfig(encoder=enc, env=args.env, eval_views="front", episodes=args.episodes, out=str(out / "cells")))
    data = demo_set(args.env, PRETRAIN_DEMOS, list(PRETRAIN_VIEWS), PRETRAIN_JITTER)
    for seed in args.seeds:
        for enc in args.encoders:
            steps = budgets(enc, args.fractions)
            ckpt = out / "checkpoints" / f"{enc}-s{seed}"
            pretrain(PretrainConfig(encoder=enc, dataset=str(data), out=str(ckpt), steps=max(steps), seed=seed,
                                    device="cpu", threads=PRETRAIN_THREADS,
                                    snapshots=tuple(s for s in steps if s != max(steps))))  # fmt: skip
            for s in steps:
                path = ckpt if s == max(steps) else ckpt / f"step-{s}"
                evaluate(EvalConfig(encoder=enc, checkpoint=str(path), env=args.env, eval_views="front",
                                    episodes=args.episodes, out=str(out / "cells")))  # fmt: skip


def table(out: Path):
    """One row per cell: encoder, pretraining seed, budget (steps and multiple of the default), success."""
    import pandas as pd

    from mvbench.encoders.registry import encoder_class
    from mvbench.reports.leaderboard import load_rows

    rows = []
    for _, r in load_rows([out / "cells"]).iterrows():
        training = json.loads((Path(r["checkpoint"]) / "config.json").read_text())["training"]
        default = encoder_class(r["encoder"]).defaults["steps"]
        rows.append({"encoder": r["encoder"], "pretrain_seed": training["seed"], "steps": training["steps"],
                     "fraction": training["steps"] / default, "successes": r["successes"], "n": r["n"],
                     "success": r["success"], "weights_hash": r["weights_hash"], "cell_hash": r["cell_hash"],
                     "git_sha": r["git_sha"]})  # fmt: skip
    return pd.DataFrame(rows).sort_values(["encoder", "steps", "pretrain_seed"]).reset_index(drop=True)


def report(out: Path, stem: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    df = table(out)
    stem.parent.mkdir(parents=True, exist_ok=True)
    df.to_csv(f"{stem}.csv", index=False)
    summary = df.groupby(["encoder", "steps", "fraction"]).agg(
        seeds=("pretrain_seed", "nunique"), mean=("success", "mean"), sd=("success", "std"),
        per_seed=("success", lambda s: " ".join(f"{x:.2f}" for x in s))).reset_index()  # fmt: skip
    lines = ["| encoder | pretraining steps (x default) | seeds | in-view success, mean (SD) | per seed |",
             "|---|---:|---:|---:|---|"]  # fmt: skip
    for _, r in summary.iterrows():
        sd = "" if np.isnan(r["sd"]) else f" ({r['sd']:.2f})"
        lines.append(f"| {r['encoder']} | {r['steps']} ({r['fraction']:g}x) | {r['seeds']} | {r['mean']:.2f}{sd} "
                     f"| {r['per_seed']} |")  # fmt: skip
    Path(f"{stem}.md").write_text("\n".join(lines) + "\n")
    encs = list(dict.fromkeys(df["encoder"]))
    fig, axes = plt.subplots(1, len(encs), figsize=(2.6 * len(encs), 2.6), sharey=True, squeeze=False)
    for ax, enc in zip(axes[0], encs):
        d, s = df[df.encoder == enc], summary[summary.encoder == enc]
        ax.scatter(d["fraction"], d["success"], s=12, alpha=0.5, color="tab:blue", label="one seed")
        ax.plot(s["fraction"], s["mean"], "-o", color="black", ms=3, label="mean over seeds")
        ax.set_xscale("log", base=2)
        ax.set_xticks(sorted(s["fraction"]), [f"{f:g}x" for f in sorted(s["fraction"])])
        ax.minorticks_off()
        ax.set_title(f"{enc} ({int(s['seeds'].max())} seed{'s' if s['seeds'].max() > 1 else ''})")
        ax.set_xlabel("budget (x CPU default)")
        ax.set_ylim(-0.05, 1.05)
    axes[0][0].set_ylabel("in-view success")
    axes[0][0].legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(f"{stem}.png", dpi=120)
    print(f"wrote {stem}.csv, {stem}.md, {stem}.png ({len(df)} cells)")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--env", default="MultiView-ButtonPress-v0")
    ap.add_argument("--encoders", default=",".join(ENCODERS))
    ap.add_argument("--seeds", default="0,1,2", help="pretraining seeds (the policy seed is 0)")
    ap.add_argument("--fractions", default=",".join(map(str, FRACTIONS)), help="budgets, x each encoder's default")
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--report", default=None, help="write STEM.csv/.md/.png from the cells instead of running")
    args = ap.parse_args(argv)
    args.encoders = [e for e in args.encoders.split(",") if e]
    args.seeds = [int(s) for s in args.seeds.split(",") if s]
    args.fractions = [float(f) for f in args.fractions.split(",") if f]
    if args.report:
        report(Path(args.out), Path(args.report))
    else:
        run(args)


if __name__ == "__main__":
    main()
