"""Evidence that MV-MAE learns: pretrain on all but the held-out episodes, then reconstruct masked views.

    python scripts/evidence_mvmae.py --dataset data/pickplace --out runs/evidence_mvmae [--steps N]

Trains with ``mvbench pretrain``'s own loop (the class defaults unless ``--steps`` / ``--batch-size``
say otherwise) on a copy of the dataset without its last ``--held-out`` episodes, then, on clips of
the held-out episodes, hides one whole view (the other views masked as in training) and compares
the MSE of its reconstruction with that of predicting the per-pixel mean image of the training
frames, and with that of copying each patch from the last earlier frame of the clip that showed it to
the model (the mean image elsewhere), for both held-out maskings
(``mvbench.encoders.mvmae.held_out_hiding``): ``clip``, the view hidden in every frame, and ``frame``,
hidden in the last frame only. ``--checkpoint DIR`` evaluates a checkpoint trained elsewhere (e.g. by an
earlier code version, on the same split) instead of training one; ``--set`` and ``--train-setting`` change
a constructor argument or a training default for an ablation. Prints and writes
``OUT/evidence.json`` and ``OUT/reconstructions.png`` (held-out clips: each view's frame, its
reconstruction while hidden with ``clip`` masking, and the mean image). Run again on the same
``--out``, a finished training run is kept and only the evaluation is redone.
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
import time
from pathlib import Path

import numpy as np
import torch

from mvbench.cli import parse_settings
from mvbench.data.demos import DemoData
from mvbench.diagnostics.grid import labelled_grid, write_image
from mvbench.encoders.mvmae import MASKINGS, MVMAEEncoder, hidden_view_reconstructions, masked_view_errors, mean_image
from mvbench.encoders.vit import unpatchify
from mvbench.evaluation.results import git_sha
from mvbench.host import host_info
from mvbench.train.pretrain import PretrainConfig, pretrain

TARGET = "mvbench.encoders.mvmae:MVMAEEncoder"
TRAIN_SETTINGS = ("lr", "weight_decay", "warmup_steps")


def split_dataset(dataset: Path, held_out: int, out: Path) -> Path:
    """A dataset directory of all but the last ``held_out`` episodes (links to them; the trainer reads a directory)."""
    episodes = sorted((dataset / "episodes").glob("demo_*.hdf5"))
    if len(episodes) <= held_out:
        raise SystemExit(f"{dataset} has {len(episodes)} episodes; need more than --held-out {held_out}")
    train_dir = out / "train_data"
    if train_dir.exists():
        shutil.rmtree(train_dir)
    (train_dir / "episodes").mkdir(parents=True)
    shutil.copy(dataset / "config.json", train_dir / "config.json")
    for f in episodes[: len(episodes) - held_out]:
        (train_dir / "episodes" / f.name).symlink_to(f.resolve())
    return train_dir


def reconstruction_figure(model: MVMAEEncoder, held_out: DemoData, train: DemoData, path: Path, clips: int = 4,
                          seed: int = 0) -> None:  # fmt: skip
    """One row per held-out clip: for each view its last frame, the reconstruction with the view hidden
    in the whole clip (``clip`` masking), and the training frames' mean image."""
    recon = hidden_view_reconstructions(model, held_out, clips, seed, masking="clip")

    def u8(x):
        return (x.clamp(0, 1) * 255).round().to(torch.uint8).cpu().numpy()

    means = {view: u8(torch.as_tensor(mean_image(train, view))) for view in recon}  # one pass over train per view
    rows = []
    for c in range(clips):
        tiles = {}
        for view, (pred, truth, *_) in recon.items():
            tiles[f"{view}"] = u8(unpatchify(truth[c, -1:], model.patch))[0]
            tiles[f"{view}: mv-mae"] = u8(unpatchify(pred[c, -1:], model.patch))[0]
            tiles[f"{view}: mean"] = means[view]
        rows.append(labelled_grid(tiles, scale=2))
    write_image(path, np.concatenate(rows, axis=0))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--steps", type=int, default=None, help=f"default {MVMAEEncoder.defaults['steps']}")
    ap.add_argument("--batch-size", type=int, default=None, help=f"default {MVMAEEncoder.defaults['batch_size']}")
    ap.add_argument("--held-out", type=int, default=4, help="episodes kept out of training")
    ap.add_argument("--clips", type=int, default=128, help="held-out clips to reconstruct")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--checkpoint", default=None, help="evaluate this checkpoint instead of training OUT/checkpoint")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a constructor argument for training, as mvbench pretrain --set (repeatable)")
    ap.add_argument("--train-setting", action="append", default=[], metavar="KEY=VALUE",
                    help=f"replace one of the training defaults ({', '.join(TRAIN_SETTINGS)}) for this run, an "
                         "ablation (repeatable; evidence.json records them)")  # fmt: skip
    args = ap.parse_args()

    overrides = parse_settings(args.train_setting)
    for key in overrides:
        if key not in TRAIN_SETTINGS:
            raise SystemExit(f"error: --train-setting {key}: one of {', '.join(TRAIN_SETTINGS)}")
    MVMAEEncoder.defaults = {**MVMAEEncoder.defaults, **overrides}  # this process's runs only (read by pretrain)

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    full = DemoData.load(args.dataset)
    train_dir = split_dataset(Path(args.dataset), args.held_out, out)
    train = DemoData.load(train_dir)
    n_train = len(train.episodes)
    held_out = DemoData(full.root, full.episodes[n_train:], full.config)  # episodes in file order, as loaded

    if args.checkpoint:  # trained elsewhere: its own evidence.json, if any, has the training time
        ckpt = Path(args.checkpoint)
        evidence = ckpt.parent / "evidence.json"
        seconds = json.loads(evidence.read_text()).get("train_seconds") if evidence.exists() else None
    else:
        trained_before = (out / "checkpoint" / "config.json").exists()  # then pretrain() only loads it
        evidence = out / "evidence.json"
        previous = json.loads(evidence.read_text()) if trained_before and evidence.exists() else {}
        start = time.perf_counter()
        ckpt = pretrain(PretrainConfig(TARGET, str(train_dir), str(out / "checkpoint"), steps=args.steps,
                                       batch_size=args.batch_size, seed=args.seed,
                                       encoder_config=parse_settings(args.set)), progress=True)  # fmt: skip
        seconds = previous.get("train_seconds") if trained_before else time.perf_counter() - start  # None: not known

    cfg = json.loads((ckpt / "config.json").read_text())
    model = MVMAEEncoder(**cfg["config"])
    from safetensors.torch import load_file

    model.load_state_dict(load_file(str(ckpt / "model.safetensors")), strict=True)
    reconstruction_figure(model, held_out, train, out / "reconstructions.png", seed=args.seed)
    errors = {m: masked_view_errors(model, held_out, train, clips=args.clips, seed=args.seed, masking=m) for m in MASKINGS}
    rows = list(csv.DictReader(open(ckpt / "loss.csv")))
    losses = np.array([float(r["loss"]) for r in rows])
    k = max(1, min(50, len(losses) // 10))
    training = cfg["training"]
    report = {
        "git_sha": git_sha(), "checkpoint": str(ckpt.resolve()), "checkpoint_config": cfg["config"],
        "training": {k: training.get(k) for k in ("steps", "batch_size", "lr", "weight_decay", "warmup_steps",
                                                  "seed", "torch_threads")},
        "dataset": str(Path(args.dataset).resolve()), "env": full.config.get("env"), "views": list(model.views),
        "train_episodes": n_train, "held_out_episodes": len(held_out.episodes),
        "steps": int(cfg["training"]["steps"]), "batch_size": int(cfg["training"]["batch_size"]),
        "train_seconds": seconds and round(seconds, 1),
        "seconds_per_step": seconds and round(seconds / len(losses), 3),
        f"loss_first{k}": float(losses[:k].mean()), f"loss_last{k}": float(losses[-k:].mean()),
        "final_pixel_loss": float(rows[-1]["pixel"]), "final_reward_loss": float(rows[-1]["reward"]),
        "masked_view_mse": errors,
        "beats_mean_image": {m: {v: e["model"] < e["mean"] for v, e in errs.items()} for m, errs in errors.items()},
        "beats_mean_image_ci95": {m: {v: e["diff_ci95"][1] < 0 for v, e in errs.items()} for m, errs in errors.items()},
        "beats_copy_ci95": {m: {v: e["diff_copy_ci95"][1] < 0 for v, e in errs.items()} for m, errs in errors.items()},
    }  # fmt: skip
    (out / "evidence.json").write_text(json.dumps({**report, "host": host_info()}, indent=2))
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
