"""ViPILA's evidence: train ``vipila`` and ``vipila-self-view`` with the same budget and seed, then compare
on held-out paired episodes (the paper's Figure 4 cross-view latent cosine and Table 2 next-frame PSNR/MSE).

    python scripts/evidence_vipila.py --dataset data/vp --unpaired data/vu --heldout-dataset data/vp-heldout --out runs/vipila-s0

``--unpaired`` may name several datasets, comma-separated (e.g. one per Meta-World task: the
multi-task setting in which ViPILA's language-weighted pseudo-pairing has work to do).
Every episode of ``--dataset`` and ``--unpaired`` is written to ``OUT/train_data`` and trained on with
``mvbench pretrain``'s trainer; the paired episodes of ``--heldout-dataset`` are the held-out set. A held-out
episode whose env seed is in either training dataset is refused (it would be trained on, from the same initial
state). Writes ``OUT/evidence.json``.
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from pathlib import Path

import torch
from safetensors.torch import load_file

from mvbench.cli import parse_settings
from mvbench.data import dataset as ds
from mvbench.data.demos import DemoData, require_disjoint
from mvbench.encoders.vipila_eval import TABLE2, cross_view_cosine, heldout_transitions, next_frame_table, z_gain
from mvbench.host import host_info
from mvbench.train.pretrain import PretrainConfig, pretrain

TARGETS = {"vipila": "mvbench.encoders.vipila:ViPILAEncoder",
           "vipila-self-view": "mvbench.encoders.vipila:ViPILASelfViewEncoder",
           "vipila-pair-only": "mvbench.encoders.vipila:ViPILAPairOnlyEncoder"}  # fmt: skip


def write_train_data(paired: DemoData, unpaired: list[DemoData], root: Path) -> Path:
    eps = paired.episodes + [ep for data in unpaired for ep in data.episodes]
    ds.prepare_dir(root, paired.config)
    if len(ds.finished_episodes(root)) != len(eps):
        for i, ep in enumerate(eps):
            ds.write_episode(ds.episode_path(root, i), i, ep)
        ds.write_index(root, ds.read_env_args(paired.root))
    return root


def load_trained(target: str, ckpt: Path):
    from mvbench.encoders.registry import encoder_class

    cfg = json.loads((ckpt / "config.json").read_text())
    model = encoder_class(target)(**cfg["config"])
    model.load_state_dict(load_file(str(ckpt / "model.safetensors")))
    return model.freeze()


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", required=True, help="paired (time-synchronised ego/exo) dataset")
    ap.add_argument("--unpaired", help="unpaired dataset(s) (one view per episode), comma-separated, pseudo-paired "
                    "in training")
    ap.add_argument("--out", required=True)
    ap.add_argument("--encoders", default="vipila,vipila-self-view")
    ap.add_argument("--steps", type=int, help="training steps (default: the encoder's defaults)")
    ap.add_argument("--batch-size", type=int)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--heldout-dataset", required=True,
                    help="paired episodes held out for evaluation, collected with env seeds no training episode has")
    ap.add_argument("--n-eval", type=int, default=128, help="held-out transitions")
    ap.add_argument("--eval-seed", type=int, default=0, help="which held-out transitions (the same for every --seed)")
    ap.add_argument("--k", type=int, default=8, help="frame gap of the held-out transitions")
    ap.add_argument("--ddim-steps", type=int, default=10, help="DDIM steps of the Table-2 predictions; 0: no Table 2")
    ap.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="constructor argument for every encoder, as mvbench pretrain --set (repeatable)")
    args = ap.parse_args(argv)
    if args.ddim_steps < 0:
        raise SystemExit(f"--ddim-steps must be 0 (no Table 2) or positive, got {args.ddim_steps}")
    if args.threads:
        torch.set_num_threads(args.threads)
    settings = parse_settings(args.set)
    out = Path(args.out)
    paired = DemoData.load(args.dataset)
    unpaired = [DemoData.load(p) for p in (args.unpaired or "").split(",") if p]
    heldout = DemoData.load(args.heldout_dataset)
    require_disjoint([paired, *unpaired], heldout)
    train_dir = write_train_data(paired, unpaired, out / "train_data")
    results = {"dataset": str(Path(args.dataset).resolve()), "unpaired": args.unpaired,
               "heldout_dataset": str(Path(args.heldout_dataset).resolve()),
               "train_seeds": sorted(paired.seeds.union(*(u.seeds for u in unpaired))),
               "unpaired_tasks": sorted({u.config.get("env") for u in unpaired}),
               "heldout_seeds": sorted(heldout.seeds),
               "seed": args.seed, "settings": settings, "k": args.k, "ddim_steps": args.ddim_steps, "threads": torch.get_num_threads(),
               "encoders": {}}  # fmt: skip
    for name in args.encoders.split(","):
        target = TARGETS[name]
        ckpt = out / name
        t0 = time.time()
        pretrain(PretrainConfig(target, str(train_dir), str(ckpt), steps=args.steps, seed=args.seed,
                                batch_size=args.batch_size, encoder_config=settings), progress=True)  # fmt: skip
        timing = ckpt / "timing.json"
        if not timing.exists():
            timing.write_text(json.dumps({"train_s": time.time() - t0}))
        model = load_trained(target, ckpt)
        trans = heldout_transitions(heldout, model.ego, model.exo, args.n_eval, args.k, args.eval_seed)
        rows = list(csv.DictReader(open(ckpt / "loss.csv")))
        m = max(1, len(rows) // 10)
        t1 = time.time()
        res = {"steps": len(rows), "train_s": json.loads(timing.read_text())["train_s"],
               "loss_first": sum(float(r["loss"]) for r in rows[:m]) / m,
               "loss_last": sum(float(r["loss"]) for r in rows[-m:]) / m,
               "z_gain_train_last": sum(float(r["z_gain"]) for r in rows[-m:]) / m if "z_gain" in rows[0] else None,
               "z_gain_heldout": z_gain(model, trans, args.eval_seed),
               "pseudo_pairs": [vars(s) for s in model.sources(DemoData.load(train_dir)) if not s.paired],
               **cross_view_cosine(model, trans)}  # fmt: skip
        if args.ddim_steps:  # the DDIM predictions are most of the evaluation's time
            res["table2"] = next_frame_table(model, trans, args.ddim_steps, args.eval_seed)
        res["eval_s"] = time.time() - t1
        results["encoders"][name] = res
        (out / "evidence.json").write_text(json.dumps({**results, "host": host_info()}, indent=2))
    print_table(results)
    return results


def print_table(results: dict) -> None:
    enc = results["encoders"]
    print(f"\n{'encoder':18s} {'steps':>5s} {'train s':>8s} {'loss first→last':>17s} {'cos(ego,exo)':>12s} {'mismatched':>10s} "
          f"{'centred':>8s} {'c. mism.':>8s} {'view-mean cos':>13s}  z_gain held out ({', '.join(c for c, _, _ in TABLE2)})")
    for name, r in enc.items():
        print(f"{name:18s} {r['steps']:5d} {r['train_s']:8.0f} {r['loss_first']:8.3f}→{r['loss_last']:<8.3f} "
              f"{r['cosine']:12.3f} {r['cosine_mismatched']:10.3f} {r['cosine_centred']:8.3f} "
              f"{r['cosine_centred_mismatched']:8.3f} {r['view_mean_cosine']:13.3f}  " + " ".join(f"{r['z_gain_heldout'][c]:.3f}" for c, _, _ in TABLE2))  # fmt: skip
    if not all("table2" in r for r in enc.values()):
        return
    cols = [c for c, _, _ in TABLE2] + [c for c in next(iter(enc.values()))["table2"] if c.startswith("copy")]
    print("\nTable 2 layout, PSNR (dB) / MSE on held-out frames, k =", results["k"])
    print(f"{'':18s}" + "".join(f"{c:>20s}" for c in cols))
    for name, r in enc.items():
        print(f"{name:18s}" + "".join(f"{r['table2'][c]['psnr']:>11.2f} / {r['table2'][c]['mse']:.4f}" for c in cols))


if __name__ == "__main__":
    main()
