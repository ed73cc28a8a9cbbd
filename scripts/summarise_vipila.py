"""Figure 4 over training seeds: is ``vipila``'s cross-view latent cosine above ``vipila-self-view``'s?

    python scripts/summarise_vipila.py runs/vipila-s*/evidence.json [--json summary.json] [--markdown tables.md]

Each ``evidence.json`` is one seed of ``scripts/evidence_vipila.py``; a seed's two encoders (same
budget, same seed, same held-out transitions) may come from one file or two. Per measure (the raw
cosine, the paper's; the centred one, each view's mean latent subtracted) it prints each seed's
difference ``vipila - vipila-self-view``, how many seeds are ahead, the mean difference with a 95%
t-interval over seeds, and the two-sided p-values of a paired t-test and of a Wilcoxon signed-rank
test (scipy). The seed, not the
transition, is the unit: the held-out transitions are shared, so the variation that matters is
between training runs. ``--markdown`` writes the per-seed tables of docs/encoders.md (cosines, and Table 2
for the seeds that have it), each row linked to ``LINK_PREFIX/<file name>`` of its evidence file.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from scipy import stats

PAIR = ("vipila", "vipila-self-view")
"""The default comparison; ``--against vipila-pair-only`` compares with the ablation that uses true pairs only."""
MEASURES = {"raw": "cosine", "centred": "cosine_centred"}


def _key(name: str) -> str:
    """The JSON key of a comparator: ``self_view`` for vipila-self-view, ``pair_only`` for vipila-pair-only."""
    return name.removeprefix("vipila-").replace("-", "_")


def load_runs(paths: list[str], pair: tuple[str, str] = PAIR) -> list[dict]:
    """One run per seed, its two encoders from one file or from two (e.g. ``--encoders vipila`` runs)."""
    by_seed: dict[int, dict] = {}
    seen_settings: list[dict] = []
    for path in paths:
        r = json.loads(Path(path).read_text())
        if not {"seed", "encoders"} <= set(r):
            raise SystemExit(f"{path}: not an evidence.json of scripts/evidence_vipila.py (no 'seed' and 'encoders')")
        seen_settings.append(r.get("settings", {}))  # files written before --set existed have none
        run = by_seed.setdefault(r["seed"], {"seed": r["seed"], "paths": [], "encoders": {}})
        run["paths"].append(path)
        for name, res in r["encoders"].items():
            if name in run["encoders"]:
                raise SystemExit(f"seed {r['seed']}: {name} is in more than one file ({', '.join(run['paths'])})")
            run["encoders"][name] = res
    for seed, run in by_seed.items():
        missing = [e for e in pair if e not in run["encoders"]]
        if missing:
            raise SystemExit(f"seed {seed}: no {', '.join(missing)} result in {', '.join(run['paths'])}")
        steps = {run["encoders"][e]["steps"] for e in pair}
        if len(steps) != 1:
            raise SystemExit(f"seed {seed}: the two encoders trained for different budgets ({sorted(steps)} steps)")
        run["steps"] = steps.pop()
    budgets = {r["steps"] for r in by_seed.values()}
    if len(budgets) != 1:
        raise SystemExit(f"the runs have different budgets ({sorted(budgets)} steps); summarise one budget at a time")
    settings = {json.dumps(s, sort_keys=True) for s in seen_settings}
    if len(settings) > 1:
        raise SystemExit(f"the runs were trained with different --set settings ({', '.join(sorted(settings))})")
    return [by_seed[s] for s in sorted(by_seed)]


def summarise(runs: list[dict], pair: tuple[str, str] = PAIR) -> dict:
    out = {"steps": runs[0]["steps"], "seeds": [r["seed"] for r in runs], "against": pair[1], "measures": {}}
    other = _key(pair[1])
    for name, key in MEASURES.items():
        a = np.array([r["encoders"][pair[0]][key] for r in runs])
        b = np.array([r["encoders"][pair[1]][key] for r in runs])
        d = a - b
        n = len(d)
        m = {"vipila": a.round(4).tolist(), other: b.round(4).tolist(), "diff": d.round(4).tolist(),
             "ahead": int((d > 0).sum()), "n": n, "mean_vipila": float(a.mean()), f"mean_{other}": float(b.mean()),
             "mean_diff": float(d.mean())}  # fmt: skip
        if n >= 2:
            half = stats.t.ppf(0.975, n - 1) * d.std(ddof=1) / np.sqrt(n)
            m["diff_ci95"] = [float(d.mean() - half), float(d.mean() + half)]
            m["p_ttest"] = float(stats.ttest_rel(a, b).pvalue)
            m["p_wilcoxon"] = float(stats.wilcoxon(a, b).pvalue)
        out["measures"][name] = m
    for key in ("participation_ratio", "top_pc_share"):  # latent health beside every cosine (where measured)
        for view in ("ego", "exo"):
            k = f"{key}_{view}"
            if all(k in r["encoders"][n] for r in runs for n in pair):
                out.setdefault("latent_health", {})[k] = {n: [round(r["encoders"][n][k], 4) for r in runs] for n in pair}
    return out


COLUMNS = ("Ego→Ego", "Exo→Ego", "Exo→Exo", "Ego→Exo")


def health_cell(e: dict, key: str, fmt: str) -> str:
    """``ego / exo`` of a latent-health measure (encoders/vipila_eval.py, latent_health); "not measured" in evidence
    written before it was."""
    if f"{key}_ego" not in e:
        return "not measured"
    return f"{format(e[f'{key}_ego'], fmt)} / {format(e[f'{key}_exo'], fmt)}"


def markdown_tables(runs: list[dict], link_prefix: str, pair: tuple[str, str] = PAIR) -> str:
    """The cosine table of every seed and the Table-2 table of the seeds that have one, as Markdown."""
    def cell(run):
        return f"[{run['seed']}]({link_prefix}/{Path(run['paths'][0]).name})"

    out = ["| seed | encoder | raw, matched | raw, mismatched | centred, matched | centred, mismatched | view-mean cos | offset "
           "| participation ratio ego / exo | top PC share ego / exo |",
           "|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for run in runs:
        for name in pair:
            e = run["encoders"][name]
            health = " | ".join(health_cell(e, k, f) for k, f in (("participation_ratio", ".1f"), ("top_pc_share", ".2f")))
            out.append(f"| {cell(run)} | `{name}` | {e['cosine']:.3f} | {e['cosine_mismatched']:.3f} | "
                       f"{e['cosine_centred']:.3f} | {e['cosine_centred_mismatched']:.3f} | {e['view_mean_cosine']:.3f} | "
                       f"{e['offset_to_spread']:.2f} | {health} |")  # fmt: skip
    with_t2 = [r for r in runs if all("table2" in r["encoders"][n] for n in pair)]
    if with_t2:
        out += ["", "| seed | encoder | " + " | ".join(COLUMNS) + " | z_gain (same order) |",
                "|---|---|" + "---|" * (len(COLUMNS) + 1)]  # fmt: skip
        for run in with_t2:
            for name in pair:
                e = run["encoders"][name]
                cols = " | ".join(f"{e['table2'][c]['psnr']:.2f} / {e['table2'][c]['mse']:.4f}" for c in COLUMNS)
                gains = " / ".join(f"{e['z_gain_heldout'][c]:.3f}" for c in COLUMNS)
                out.append(f"| {cell(run)} | `{name}` | {cols} | {gains} |")
        t2 = with_t2[0]["encoders"][pair[0]]["table2"]
        out += ["", "Copy o_t: " + ", ".join(f"{k.split('(')[1].rstrip(')')} {v['psnr']:.2f} dB / {v['mse']:.4f}"
                                           for k, v in t2.items() if k.startswith("copy"))]  # fmt: skip
    return "\n".join(out) + "\n"


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("evidence", nargs="+", help="evidence.json files of scripts/evidence_vipila.py, one per seed")
    ap.add_argument("--json", help="also write the summary here")
    ap.add_argument("--markdown", help="also write the per-seed tables here (Markdown)")
    ap.add_argument("--link-prefix", default="evidence", help="where the tables' links point (default evidence)")
    ap.add_argument("--against", default=PAIR[1], choices=("vipila-self-view", "vipila-pair-only"),
                    help="the encoder vipila is compared with (default vipila-self-view)")
    args = ap.parse_args(argv)
    pair = (PAIR[0], args.against)
    runs = load_runs(args.evidence, pair)
    s = summarise(runs, pair)
    other = _key(pair[1])
    print(f"{len(s['seeds'])} seeds ({', '.join(map(str, s['seeds']))}), {s['steps']} steps; vipila - {pair[1]}")
    for name, m in s["measures"].items():
        diffs = " ".join(f"{x:+.3f}" for x in m["diff"])
        line = f"{name:8s} {diffs}  ahead {m['ahead']}/{m['n']}  mean {m['mean_vipila']:.3f} vs {m[f'mean_{other}']:.3f}"
        if "diff_ci95" in m:
            lo, hi = m["diff_ci95"]
            line += f"  diff {m['mean_diff']:+.3f} [{lo:+.3f}, {hi:+.3f}]  p {m['p_ttest']:.3f} (t), {m['p_wilcoxon']:.3f} (Wilcoxon)"
        print(line)
    if args.json:
        Path(args.json).write_text(json.dumps(s, indent=2) + "\n")
    if args.markdown:
        Path(args.markdown).write_text(markdown_tables(runs, args.link_prefix, pair))
    return s


if __name__ == "__main__":
    main()
