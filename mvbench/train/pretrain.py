"""``mvbench pretrain``: train an encoder on demonstrations, resumably and reproducibly.

    mvbench pretrain --encoder mae --dataset data/pickplace --steps 2000 --seed 0 --out runs/mae

A pretrainable encoder subclasses :class:`~mvbench.encoders.base.Pretrainable` and its ``FrozenEncoder``: it says how to
sample a training batch from :class:`~mvbench.data.demos.DemoData` and what its loss is; this module does
everything else: seeding, AdamW, an optional EMA of the weights, a progress bar with the loss,
periodic checkpoints (weights, optimizer, EMA and RNG states, one safetensors file), resuming after
an interruption, a loss curve as CSV and PNG next to the final checkpoint, and ``--device auto|cpu|cuda``.

Warm-up: a training setting ``warmup_steps`` (a method's ``defaults``; absent or 0: none) raises the
learning rate linearly from ``lr / warmup_steps`` at the first step to ``lr`` at step ``warmup_steps``, and
holds it there (MV-MWM's schedule). The rate depends on the step alone, so a resumed run and a
``--snapshots`` checkpoint follow the same schedule as an uninterrupted run.

EMA: a training setting ``ema_decay`` (a method's ``defaults``; absent or ``None``: off) keeps
``diffusers.training_utils.EMAModel``'s average of the parameters (warm-up power 3/4, as the
diffusion-policy reference; decay capped at ``ema_decay``), and the averaged parameters are the
ones saved, before :meth:`~mvbench.encoders.base.Pretrainable.finish_training` (so e.g. BatchNorm statistics are
recomputed for them).

Resuming: ``OUT/train_state/`` holds the latest checkpoint, one file replaced atomically (a kill
while saving leaves the previous one). Re-running the same command continues from it, with every
generator the loop draws from restored (torch's CPU one, each CUDA device's where CUDA is used, the
run's numpy one), and ends with the same weights as an uninterrupted run: bit-identical on CPU
(tests/test_pretrain.py); on CUDA only as far as the kernels are deterministic (not tested here).
A finished ``OUT`` is left alone.
"""

from __future__ import annotations

import csv
import inspect
import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from mvbench import checks
from mvbench.cli_args import INT_TUPLE, not_an_option, option
from mvbench.data import dataset as ds
from mvbench.data.demos import DemoData
from mvbench.encoders.base import Pretrainable
from mvbench.encoders.registry import encoder_class
from mvbench.encoders.weights import CONFIG, save_encoder
from mvbench.errors import MvbenchError, unknown
from mvbench.host import host_info
from mvbench.timing import timed

STATE_DIR = "train_state"


@dataclass
class PretrainConfig:
    """What ``mvbench pretrain`` trains; each field is one of its options (:mod:`mvbench.cli_args`)."""

    encoder: str = field(metadata=option("encoder id (`mvbench ls encoders`)"))
    dataset: str = field(metadata=option(
        "a directory written by mvbench collect, or several, comma-separated (multi-task: every episode of each)"))  # fmt: skip
    out: str = field(metadata=option("checkpoint directory"))
    steps: int | None = field(default=None, metadata=option("default: the method's CPU default"))
    seed: int = 0
    device: str = field(default="auto", metadata=option("auto (a GPU when present), cpu or cuda"))
    batch_size: int | None = None
    lr: float | None = None
    checkpoint_every: int = 250
    encoder_config: dict = field(default_factory=dict, metadata=not_an_option(
        "--set KEY=VALUE (repeatable): explicit in mvbench/cli.py"))  # fmt: skip
    preset: str = field(default="cpu", metadata=option(
        "cpu (the defaults: minutes on 2 cores) or gpu (closer to the paper)"))  # fmt: skip
    threads: int | None = field(default=None, metadata=option(
        "torch threads (default: torch's, one per core); the weights depend on it"))  # fmt: skip
    """torch threads while training (None: torch's current setting, by default one per core). The
    weights depend on it: float sums split over another number of threads round differently (ViPILA
    after 4 steps: 1 and 2 threads give different weights, two runs with 2 threads identical ones)."""
    snapshots: tuple[int, ...] = field(default=(), metadata=option(
        "comma-separated steps at which OUT/step-N is also written: the checkpoint an N-step run ends with "
        "(a pretraining-budget curve from one run)", parse=INT_TUPLE, metavar="STEPS"))  # fmt: skip
    """Steps (each < ``steps``) at which a complete checkpoint is also written to ``OUT/step-<N>``: the
    weights (EMA applied, ``finish_training`` run) an ``N``-step run would end with, bit for bit, for a
    pretraining-budget curve from one run. Taking them changes nothing in the run itself."""

    def identity(self) -> dict:
        d = asdict(self)
        d.pop("device")
        d.pop("out")
        d.pop("snapshots")  # they do not change the run's weights (tests/test_pretrain.py)
        if d["threads"] is None:  # not pinned: a run may resume on a machine with other cores
            d.pop("threads")
        d["dataset"] = dataset_key(self.dataset)
        return d


def dataset_dirs(dataset: str) -> list[str]:
    """The dataset directories of ``--dataset`` (comma-separated: several tasks' demos, multi-task pretraining)."""
    dirs = [d.strip() for d in str(dataset).split(",")]
    if not all(dirs):
        raise MvbenchError(f"--dataset {dataset!r} has an empty entry; give DIR or DIR,DIR,...")
    if len(set(dirs)) < len(dirs):
        raise MvbenchError(f"--dataset {dataset!r} repeats a directory; give each once")
    return dirs


def dataset_key(dataset: str) -> str:
    """The training data's part of a run's identity: what the dataset holds, not where it lies (a moved cache
    resumes its runs). A directory that is not a dataset yet keys by its path, so validation can name it.
    Several datasets key by each one's key, in order (the order is the order of the episodes)."""
    from mvbench.data.dataset import CONFIG as DATASET_CONFIG
    from mvbench.data.dataset import content_key

    dirs = dataset_dirs(dataset)
    if len(dirs) > 1:
        return "+".join(dataset_key(d) for d in dirs)
    path = Path(dirs[0])
    return f"content:{content_key(path)}" if (path / DATASET_CONFIG).exists() else str(path.resolve())


def _same_run(done: dict | None, identity: dict, dataset: str) -> bool:
    """Whether a finished (or saved) run's identity is this one's; a run recorded before identities keyed the
    data by content named it by its absolute path, which still counts as the same data."""
    if done is None or done == identity:
        return done is not None
    legacy = {**identity, "dataset": str(Path(dataset).resolve())}
    return done == legacy


def resolve_device(device: str) -> torch.device:
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if device not in ("cpu", "cuda") and not device.startswith("cuda:"):
        raise MvbenchError(f"unknown device {device!r}; valid choices: auto, cpu, cuda")
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise MvbenchError(f"--device {device} but no CUDA GPU is available; use --device cpu or auto")
    return torch.device(device)


# ---------------------------------------------------------------------------- checkpoint state
STATE_FILE = "state.safetensors"
"""The checkpoint: weights, optimizer, EMA and RNG tensors, with everything else (step, identity,
loss history, numpy RNG) as JSON in the same file's metadata, so that one ``os.replace`` publishes
all of it: a kill at any moment leaves the previous checkpoint or the new one, never a mix."""
LEGACY_META = "state.json"
"""Where versions before the one-file checkpoint kept the metadata (still read, if consistent)."""
_META_KEY = "mvbench.train_state"


def _rng_tensors() -> dict[str, torch.Tensor]:
    """The states of every torch generator the loop draws from: the CPU one and, where CUDA has been
    used in this process, each device's (masks and noise drawn with ``device=cuda`` use those).

    Python's ``random`` and numpy's global generator are not saved: nothing in training draws from
    them (the run's numpy generator is passed to ``sample_batch`` and saved in the metadata), and
    they are not seeded either, so an encoder that used them would not be reproducible anyway.
    """
    tensors = {"rng.torch": torch.get_rng_state()}
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        for i, state in enumerate(torch.cuda.get_rng_state_all()):
            tensors[f"rng.cuda.{i}"] = state
    return tensors


def _restore_rngs(tensors: dict[str, torch.Tensor]) -> None:
    torch.set_rng_state(tensors["rng.torch"])
    cuda = sorted((int(k.rsplit(".", 1)[1]), v) for k, v in tensors.items() if k.startswith("rng.cuda."))
    if cuda and torch.cuda.is_available():
        for i, state in cuda[: torch.cuda.device_count()]:
            torch.cuda.set_rng_state(state, i)


def _save_state(d: Path, step: int, model, opt, ema, rng: np.random.Generator, history: list, identity: dict) -> None:
    from safetensors.torch import save_file

    d.mkdir(parents=True, exist_ok=True)
    tensors = {f"model.{k}": v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    if ema is not None:
        tensors.update({f"ema.{i}": p.detach().cpu().contiguous() for i, p in enumerate(ema.shadow_params)})
    opt_state = opt.state_dict()
    for idx, st in opt_state["state"].items():
        for k, v in st.items():
            tensors[f"opt.{idx}.{k}"] = torch.as_tensor(v).detach().cpu().contiguous()
    tensors.update(_rng_tensors())
    meta = {
        "step": step,
        "identity": identity,
        "param_groups": opt_state["param_groups"],
        "numpy_rng": rng.bit_generator.state,
        "history": history,
        "ema_step": None if ema is None else ema.optimization_step,
    }
    tmp = d / f"{STATE_FILE}.tmp"
    save_file(tensors, str(tmp), metadata={_META_KEY: json.dumps(meta)})
    os.replace(tmp, d / STATE_FILE)  # the one step that publishes the checkpoint
    (d / LEGACY_META).unlink(missing_ok=True)  # an older version's metadata, superseded (read only without ours)


def _read_state(d: Path) -> tuple[dict, dict[str, torch.Tensor]] | None:
    """(metadata, tensors) of the checkpoint in ``d``, None if there is none; an unreadable or
    inconsistent one is an error naming the directory."""
    from safetensors import SafetensorError, safe_open
    from safetensors.torch import load_file

    path = d / STATE_FILE
    if not path.exists():
        if (d / LEGACY_META).exists():
            raise MvbenchError(
                f"{str(d)!r} holds {LEGACY_META} without its {STATE_FILE}; delete {str(d)!r} to start over"
            )
        return None
    try:
        with safe_open(str(path), "pt") as f:
            stored = (f.metadata() or {}).get(_META_KEY)
        tensors = load_file(str(path))
        meta = json.loads(stored if stored is not None else (d / LEGACY_META).read_text())
    except (OSError, ValueError, SafetensorError) as exc:
        raise MvbenchError(
            f"{str(d)!r} holds an unreadable checkpoint ({exc}); delete {str(d)!r} to start over"
        ) from None
    if stored is None:  # an older version's pair, renamed one file after the other: check they match
        opt_step = _optimizer_step(tensors)
        if opt_step is not None and opt_step != int(meta["step"]):
            raise MvbenchError(
                f"{str(d)!r} holds the weights of step {opt_step} with the {LEGACY_META} of step {meta['step']} "
                f"(killed while saving); delete {str(d)!r} to start over"
            )
    return meta, tensors


def _optimizer_step(tensors: dict[str, torch.Tensor]) -> int | None:
    """The step the optimizer state was saved at: AdamW counts the steps of each parameter, and the
    parameters updated at every step have the loop's count."""
    steps = [int(v.item()) for k, v in tensors.items() if k.startswith("opt.") and k.endswith(".step")]
    return max(steps) if steps else None


def _load_state(
    meta: dict, tensors: dict[str, torch.Tensor], model, opt, ema, rng: np.random.Generator
) -> tuple[int, list]:
    model.load_state_dict({k[6:]: v for k, v in tensors.items() if k.startswith("model.")})
    state: dict[int, dict] = {}
    for k, v in tensors.items():
        if k.startswith("opt."):
            _, idx, name = k.split(".", 2)
            state.setdefault(int(idx), {})[name] = v
    opt.load_state_dict({"state": state, "param_groups": meta["param_groups"]})
    if ema is not None:
        dev = ema.shadow_params[0].device
        ema.shadow_params = [tensors[f"ema.{i}"].to(dev) for i in range(len(ema.shadow_params))]
        ema.optimization_step = int(meta["ema_step"])
    _restore_rngs(tensors)
    rng.bit_generator.state = meta["numpy_rng"]
    return int(meta["step"]), meta["history"]


def _write_curve(out: Path, history: list[dict]) -> None:
    if not history:
        return
    keys = list(history[0])
    tmp = out / "loss.csv.tmp"
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(history)
    os.replace(tmp, out / "loss.csv")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.2), dpi=120)
    steps = [h["step"] for h in history]
    ax.plot(steps, [h["loss"] for h in history], lw=1.2)
    ax.set_xlabel("step")
    ax.set_ylabel("training loss")
    ax.set_yscale("log" if min(h["loss"] for h in history) > 0 else "linear")
    ax.grid(alpha=0.3)
    ax.set_title(out.name)
    fig.tight_layout()
    fig.savefig(out / "loss.png.tmp.png")
    plt.close(fig)
    os.replace(out / "loss.png.tmp.png", out / "loss.png")


PRESETS = ("cpu", "gpu")


def preset_settings(cls, preset: str, overrides: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """(training settings, constructor arguments) of a preset, with ``overrides`` (``--set``) applied.

    Every constructor argument is checked against the encoder's signature, so a misspelt ``--set``
    is one clear error before anything is written.
    """
    if preset not in PRESETS:
        raise unknown("preset", preset, PRESETS)
    if preset == "gpu" and not cls.gpu_settings:
        raise MvbenchError(f"encoder {cls.id!r} has no gpu preset")
    extra = dict(cls.gpu_settings) if preset == "gpu" else {}
    config = {**extra.pop("config", {}), **overrides}
    params = inspect.signature(cls.__init__).parameters
    if not any(p.kind is p.VAR_KEYWORD for p in params.values()):
        valid = [n for n in params if n != "self"]
        for key in config:
            if key not in valid:
                raise unknown(f"{cls.id} setting", key, valid)
    return {**cls.defaults, **extra}, config


# ---------------------------------------------------------------------------- validation
def validate(cfg: PretrainConfig) -> tuple[type, dict[str, Any], torch.device, dict[str, Any]]:
    """Check every option before any work (minutes of training) and before any file is written.

    Returns (encoder class, constructor arguments, device, training settings).
    """
    cls = encoder_class(cfg.encoder)
    if not issubclass(cls, Pretrainable):
        raise MvbenchError(f"encoder {cfg.encoder!r} has nothing to pretrain; pretrainable: {', '.join(pretrainable())}")
    base, encoder_config = preset_settings(cls, cfg.preset, cfg.encoder_config)
    device = resolve_device(cfg.device)
    checks.seed("--seed", cfg.seed)
    # --checkpoint-every 0 would divide by zero at the first step; a negative one never saves
    checks.positive_int("--checkpoint-every", cfg.checkpoint_every)
    if cfg.threads is not None:
        checks.positive_int("--threads", cfg.threads)
    hp = {**base, **{k: v for k, v in (("steps", cfg.steps), ("batch_size", cfg.batch_size),
                                       ("lr", cfg.lr)) if v is not None}}  # fmt: skip
    checks.positive_int("--steps", hp["steps"])
    for s in cfg.snapshots:
        if not checks.is_int(s) or not 0 < s < hp["steps"]:
            raise MvbenchError(f"--snapshots must be steps between 1 and {hp['steps'] - 1} (--steps - 1); got {s!r}")
    if len(set(cfg.snapshots)) != len(cfg.snapshots):
        raise MvbenchError(f"--snapshots repeats a step in {list(cfg.snapshots)}; give each once")
    checks.positive_int("--batch-size", hp["batch_size"])
    checks.positive_float("--lr", hp["lr"])
    checks.out_dir("--out", cfg.out)
    dirs = dataset_dirs(cfg.dataset)
    for d in dirs:
        ds.check_dataset(d)  # a truncated or foreign dataset: one line, not an h5py traceback
    if len(dirs) > 1 and not getattr(cls, "multi_task", True):
        raise MvbenchError(f"encoder {cfg.encoder!r} pretrains on one task's demos (its {cls.multi_task_note}); "
                           "give one --dataset")  # fmt: skip
    return cls, encoder_config, device, hp


def _build(cls, demos: DemoData, encoder_config: dict[str, Any], user: dict[str, Any]):
    """The untrained model for ``demos``. With ``--set`` values (``user``), a constructor that refuses them
    (a ValueError, TypeError or assert in the encoder or torch) is the user's bad value: one line."""
    if not user:  # the method's own settings: an error here is a bug, and its traceback is wanted
        return cls.from_demos(demos, **encoder_config)
    try:
        return cls.from_demos(demos, **encoder_config)
    except MvbenchError:
        raise
    except (TypeError, ValueError, AssertionError) as exc:
        settings = " ".join(f"--set {k}={json.dumps(v)}" for k, v in user.items())
        raise MvbenchError(f"encoder {cls.id!r} cannot be built with {settings}: {exc or type(exc).__name__}") from None


# ---------------------------------------------------------------------------- the loop
def learning_rate(hp: dict[str, Any], step: int) -> float:
    """The learning rate of update ``step`` (0 for the first): ``lr``, ramped up linearly over the first
    ``warmup_steps`` updates when the training settings have them."""
    warmup = int(hp.get("warmup_steps") or 0)
    return float(hp["lr"]) * min(1.0, (step + 1) / warmup) if warmup > 0 else float(hp["lr"])


def _finish(model, ema, demos: DemoData, rng: np.random.Generator, hp: dict, history: list, cfg: PretrainConfig,
            out: Path, identity: dict) -> None:  # fmt: skip
    """The checkpoint a run ends with: the EMA's weights, ``finish_training``, weights, config and curve."""
    if ema is not None:
        ema.copy_to(model.parameters())
    finished = model.finish_training(demos, rng, hp["batch_size"])
    dirs = dataset_dirs(cfg.dataset)
    several = {"datasets": [str(Path(d).resolve()) for d in dirs], "envs": demos.config["envs"]} if len(dirs) > 1 else {}
    training = {"dataset": str(Path(dirs[0]).resolve()), **several, "views": demos.views,
                "episodes": len(demos.episodes), "env": demos.env, "seed": cfg.seed, **hp,
                "identity": identity,
                "torch_threads": torch.get_num_threads(), "host": host_info(),
                "final_loss": history[-1]["loss"] if history else None, **finished}  # fmt: skip
    save_encoder(model, out, training=training)
    _write_curve(out, history)


def _write_snapshot(path: Path, model, ema, demos: DemoData, rng: np.random.Generator, hp: dict, history: list,
                    cfg: PretrainConfig) -> None:  # fmt: skip
    """``path`` as the checkpoint of a run of ``len(history)`` steps, from copies: the run goes on untouched
    (its model, EMA, numpy generator and torch's generators are not advanced)."""
    import copy

    short = {**hp, "steps": len(history)}
    with torch.random.fork_rng(devices=[]):
        _finish(copy.deepcopy(model), copy.deepcopy(ema), demos, copy.deepcopy(rng), short, list(history), cfg, path,
                {**cfg.identity(), **short})  # fmt: skip


def pretrain(cfg: PretrainConfig, progress: bool = True) -> Path:
    """Train (or resume, or skip if finished) and return the checkpoint directory."""
    validate(cfg)
    before = torch.get_num_threads()
    if cfg.threads is not None:
        torch.set_num_threads(cfg.threads)
    try:
        with timed("pretraining"):
            return _pretrain(cfg, progress)
    finally:
        torch.set_num_threads(before)


def _pretrain(cfg: PretrainConfig, progress: bool) -> Path:
    cls, encoder_config, device, hp = validate(cfg)
    demos = DemoData.load(dataset_dirs(cfg.dataset))
    out = Path(cfg.out)
    identity = {**cfg.identity(), **hp}
    final_cfg = out / CONFIG
    if final_cfg.exists():
        done = json.loads(final_cfg.read_text()).get("training", {}).get("identity")
        if _same_run(done, identity, cfg.dataset):
            return out
        raise MvbenchError(f"{str(out)!r} holds another finished training run; choose another --out")

    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    model = _build(cls, demos, encoder_config, cfg.encoder_config).to(device)
    model.train()
    opt = torch.optim.AdamW(model.parameters(), lr=hp["lr"], weight_decay=hp.get("weight_decay", 0.0))
    ema = None
    if hp.get("ema_decay") is not None:
        from diffusers.training_utils import EMAModel

        ema = EMAModel(model.parameters(), decay=float(hp["ema_decay"]), use_ema_warmup=True, power=0.75)
    step, history = 0, []
    state_dir = out / STATE_DIR
    saved = _read_state(state_dir)
    if saved is not None:
        meta, tensors = saved
        if not _same_run(meta["identity"], identity, cfg.dataset):
            raise MvbenchError(f"{str(out)!r} holds an interrupted run with other settings; choose another --out")
        step, history = _load_state(meta, tensors, model, opt, ema, rng)
    bar = tqdm(total=hp["steps"], initial=step, desc=f"pretrain {cfg.encoder}", unit="step", disable=not progress)
    while step < hp["steps"]:
        batch = {k: v.to(device) for k, v in model.sample_batch(demos, rng, hp["batch_size"]).items()}
        loss, metrics = model.training_loss(batch)
        if not torch.isfinite(loss):
            raise MvbenchError(f"training loss became {loss.item()} at step {step}; lower --lr")
        opt.zero_grad(set_to_none=True)
        loss.backward()
        if hp.get("warmup_steps"):  # without a warm-up the rate is never written: the same updates as before
            for group in opt.param_groups:
                group["lr"] = learning_rate(hp, step)
        opt.step()
        if ema is not None:
            ema.step(model.parameters())
        step += 1
        history.append({"step": step, "loss": float(loss.item()), **{k: float(v) for k, v in metrics.items()}})
        bar.update(1)
        bar.set_postfix(loss=f"{history[-1]['loss']:.4f}")
        if step in cfg.snapshots:
            _write_snapshot(out / f"step-{step}", model, ema, demos, rng, hp, history, cfg)
        if step % cfg.checkpoint_every == 0 and step < hp["steps"]:
            _save_state(state_dir, step, model, opt, ema, rng, history, identity)
            _write_curve(out, history)
    bar.close()
    _finish(model, ema, demos, rng, hp, history, cfg, out, identity)
    for name in (STATE_FILE, LEGACY_META, f"{STATE_FILE}.tmp"):
        (state_dir / name).unlink(missing_ok=True)
    if state_dir.exists():
        state_dir.rmdir()
    return out


def pretrainable() -> list[str]:
    from mvbench.encoders.registry import known_encoders

    out = []
    for name in known_encoders():
        try:
            if issubclass(encoder_class(name), Pretrainable):
                out.append(name)
        except MvbenchError:
            continue
    return out

