"""``mvbench pretrain``: train an encoder on demonstrations, resumably and reproducibly.

    mvbench pretrain --encoder mae --dataset data/pickplace --steps 2000 --seed 0 --out runs/mae

A pretrainable encoder subclasses :class:`Pretrainable` and its ``FrozenEncoder``: it says how to
sample a training batch from :class:`~mvbench.demos.DemoData` and what its loss is; this module does
everything else: seeding, AdamW, an optional EMA of the weights, a progress bar with the loss,
periodic checkpoints (weights, optimizer, EMA and RNG states, all safetensors/JSON), resuming after
an interruption, a loss curve as CSV and PNG next to the final checkpoint, and ``--device auto|cpu|cuda``.

EMA: a training setting ``ema_decay`` (a method's ``defaults``; absent or ``None``: off) keeps
``diffusers.training_utils.EMAModel``'s average of the parameters (warm-up power 3/4, as the
diffusion-policy reference; decay capped at ``ema_decay``), and the averaged parameters are the
ones saved, before :meth:`Pretrainable.finish_training` (so e.g. BatchNorm statistics are
recomputed for them).

Resuming: ``OUT/train_state/`` holds the latest checkpoint. Re-running the same command continues
from it and ends with the same weights as an uninterrupted run; a finished ``OUT`` is left alone.
"""

from __future__ import annotations

import csv
import inspect
import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch
from tqdm import tqdm

from mvbench.demos import DemoData
from mvbench.encoders.registry import encoder_class
from mvbench.encoders.weights import CONFIG, save_encoder
from mvbench.errors import MvbenchError, unknown

STATE_DIR = "train_state"


class Pretrainable:
    """Mixin for encoders that ``mvbench pretrain`` can train."""

    #: Small defaults that train in minutes on a 2-core CPU (override per method).
    defaults: ClassVar[dict[str, Any]] = {"steps": 1000, "batch_size": 32, "lr": 3e-4, "weight_decay": 0.0}
    #: ``--preset gpu``: settings closer to the paper's, for a GPU. Training keys as in ``defaults``
    #: plus ``config``, constructor arguments (e.g. sizes). Empty: no GPU preset.
    gpu_settings: ClassVar[dict[str, Any]] = {}

    @classmethod
    def from_demos(cls, demos: DemoData, **config: Any):
        """Build the encoder for a dataset (e.g. read its views or action dimension)."""
        return cls(**config)

    def sample_batch(self, demos: DemoData, rng: np.random.Generator, batch_size: int) -> dict[str, torch.Tensor]:
        raise NotImplementedError

    def training_loss(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, float]]:
        """(scalar loss to minimise, metrics to log)."""
        raise NotImplementedError

    def finish_training(self, demos: DemoData, rng: np.random.Generator, batch_size: int) -> dict[str, Any]:
        """After the last step, before the weights are saved: e.g. recompute normalisation statistics
        with the final weights. Returns what to record in the checkpoint's config (default: nothing)."""
        return {}


@dataclass
class PretrainConfig:
    encoder: str
    dataset: str
    out: str
    steps: int | None = None
    seed: int = 0
    device: str = "auto"
    batch_size: int | None = None
    lr: float | None = None
    checkpoint_every: int = 250
    encoder_config: dict = field(default_factory=dict)
    preset: str = "cpu"

    def identity(self) -> dict:
        d = asdict(self)
        d.pop("device")
        d.pop("out")
        d["dataset"] = str(Path(self.dataset).resolve())
        return d


def resolve_device(device: str) -> torch.device:
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if device not in ("cpu", "cuda") and not device.startswith("cuda:"):
        raise MvbenchError(f"unknown device {device!r}; valid choices: auto, cpu, cuda")
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise MvbenchError(f"--device {device} but no CUDA GPU is available; use --device cpu or auto")
    return torch.device(device)


# ---------------------------------------------------------------------------- checkpoint state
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
    tensors["rng.torch"] = torch.get_rng_state()
    tmp = d / "state.safetensors.tmp"
    save_file(tensors, str(tmp))
    meta = {
        "step": step,
        "identity": identity,
        "param_groups": opt_state["param_groups"],
        "numpy_rng": rng.bit_generator.state,
        "history": history,
        "ema_step": None if ema is None else ema.optimization_step,
    }
    tmp_json = d / "state.json.tmp"
    tmp_json.write_text(json.dumps(meta))
    os.replace(tmp, d / "state.safetensors")  # weights first: state.json names a complete file
    os.replace(tmp_json, d / "state.json")


def _load_state(d: Path, model, opt, ema, rng: np.random.Generator) -> tuple[int, list]:
    from safetensors.torch import load_file

    meta = json.loads((d / "state.json").read_text())
    tensors = load_file(str(d / "state.safetensors"))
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
    torch.set_rng_state(tensors["rng.torch"])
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


# ---------------------------------------------------------------------------- the loop
def pretrain(cfg: PretrainConfig, progress: bool = True) -> Path:
    """Train (or resume, or skip if finished) and return the checkpoint directory."""
    cls = encoder_class(cfg.encoder)
    if not issubclass(cls, Pretrainable):
        raise MvbenchError(f"encoder {cfg.encoder!r} has nothing to pretrain; pretrainable: {', '.join(pretrainable())}")
    base, encoder_config = preset_settings(cls, cfg.preset, cfg.encoder_config)
    device = resolve_device(cfg.device)
    demos = DemoData.load(cfg.dataset)
    hp = {**base, **{k: v for k, v in (("steps", cfg.steps), ("batch_size", cfg.batch_size),
                                       ("lr", cfg.lr)) if v is not None}}  # fmt: skip
    if hp["steps"] <= 0 or hp["batch_size"] <= 0:
        raise MvbenchError(f"steps and batch size must be positive, got {hp['steps']} and {hp['batch_size']}")
    out = Path(cfg.out)
    identity = {**cfg.identity(), **hp}
    final_cfg = out / CONFIG
    if final_cfg.exists():
        done = json.loads(final_cfg.read_text()).get("training", {}).get("identity")
        if done == identity:
            return out
        raise MvbenchError(f"{str(out)!r} holds another finished training run; choose another --out")

    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    model = cls.from_demos(demos, **encoder_config).to(device)
    model.train()
    opt = torch.optim.AdamW(model.parameters(), lr=hp["lr"], weight_decay=hp.get("weight_decay", 0.0))
    ema = None
    if hp.get("ema_decay") is not None:
        from diffusers.training_utils import EMAModel

        ema = EMAModel(model.parameters(), decay=float(hp["ema_decay"]), use_ema_warmup=True, power=0.75)
    step, history = 0, []
    state_dir = out / STATE_DIR
    if (state_dir / "state.json").exists():
        meta = json.loads((state_dir / "state.json").read_text())
        if meta["identity"] != identity:
            raise MvbenchError(f"{str(out)!r} holds an interrupted run with other settings; choose another --out")
        step, history = _load_state(state_dir, model, opt, ema, rng)
    bar = tqdm(total=hp["steps"], initial=step, desc=f"pretrain {cfg.encoder}", unit="step", disable=not progress)
    while step < hp["steps"]:
        batch = {k: v.to(device) for k, v in model.sample_batch(demos, rng, hp["batch_size"]).items()}
        loss, metrics = model.training_loss(batch)
        if not torch.isfinite(loss):
            raise MvbenchError(f"training loss became {loss.item()} at step {step}; lower --lr")
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if ema is not None:
            ema.step(model.parameters())
        step += 1
        history.append({"step": step, "loss": float(loss.item()), **{k: float(v) for k, v in metrics.items()}})
        bar.update(1)
        bar.set_postfix(loss=f"{history[-1]['loss']:.4f}")
        if step % cfg.checkpoint_every == 0 and step < hp["steps"]:
            _save_state(state_dir, step, model, opt, ema, rng, history, identity)
            _write_curve(out, history)
    bar.close()
    if ema is not None:
        ema.copy_to(model.parameters())
    finished = model.finish_training(demos, rng, hp["batch_size"])
    training = {"dataset": str(Path(cfg.dataset).resolve()), "views": demos.views, "episodes": len(demos.episodes),
                "env": demos.config.get("env"), "seed": cfg.seed, **hp, "identity": identity,
                "final_loss": history[-1]["loss"] if history else None, **finished}  # fmt: skip
    save_encoder(model, out, training=training)
    _write_curve(out, history)
    for name in ("state.safetensors", "state.json"):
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

