"""``mvbench evaluate``: frozen features of expert demos -> a policy -> closed-loop success per view.

    mvbench evaluate --encoder random-cnn --env MultiView-ButtonPress-v0 --train-views front \
        --eval-views front,front@+30,left --protocol bc --seeds 0,1 --out runs/eval

For each seed a policy is trained once on the frozen features of the demos seen from the TRAIN
view sets (pooled), then evaluated closed loop from every EVAL view set; each (eval view set,
seed) is a *cell* with its own result file (:mod:`mvbench.evaluation.results`). Re-running skips finished
cells; a run killed at any point loses at most the cell in progress; several processes can share
one ``--out`` (cells and trained policies are claimed with file locks).
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from tqdm import tqdm

# versions.HARNESS_VERSION is read when used (tests change it)
from mvbench import checks, versions
from mvbench.cli_args import ENCODER_HELP, INTS, not_an_option, option
from mvbench.data import dataset as ds
from mvbench.data.demo_sets import demo_set
from mvbench.encoders.base import LatentActionEncoder
from mvbench.envs.registry import check_views, get_task
from mvbench.envs.spec import expert_for
from mvbench.errors import MvbenchError, unknown
from mvbench.evaluation.closed_loop import (
    EPISODE_BATCH,
    SPLITS,
    ViewSet,
    eval_seeds,
    parse_view_sets,
    run_episodes,
    view_shift,
)
from mvbench.evaluation.conditioning import CONDITIONS, camera_dim, episode_camera_input
from mvbench.evaluation.env_pool import EnvPool
from mvbench.evaluation.features import episode_features, episode_latents, prompt_latents
from mvbench.evaluation.frozen import check_init_seed, check_input, identity_id, load_frozen
from mvbench.evaluation.policies import PROTOCOLS, policy_class
from mvbench.evaluation.policies.base import EpisodeFeatures, Policy
from mvbench.evaluation.results import cell_path, git_sha, provenance, read_row, wilson, write_row
from mvbench.host import release_memory
from mvbench.sim.cameras import MAX_IMAGE_SIZE
from mvbench.sim.jitter import parse_jitter
from mvbench.sim.render import get_quality
from mvbench.sim.scenes import SCENES
from mvbench.storage import file_lock, stable_hash, write_atomic
from mvbench.timing import timed
from mvbench.versions import code_version


@dataclass
class EvalConfig:
    """Everything ``mvbench evaluate`` needs; the defaults are the quick preset's (docs/evaluation.md).

    Each field is an option of ``mvbench evaluate`` (:mod:`mvbench.cli_args`)."""

    encoder: str = field(metadata=option(ENCODER_HELP))
    checkpoint: str | None = field(default=None, metadata=not_an_option(
        "--checkpoint takes several directories, each evaluated in turn: explicit in mvbench/cli.py"))  # fmt: skip
    env: str = field(default="MultiView-ButtonPress-v0", metadata=option("env id (default %(default)s)"))
    train_views: str | None = field(default=None, metadata=option(
        "view sets to train on (default: the task's, e.g. front)"))  # fmt: skip
    """Comma-separated view sets the policy is trained on (pooled); ``a+b`` is a set seen at once. Default:
    the task's (:attr:`~mvbench.envs.spec.TaskSpec.train_views`: ``front``; navigation ``ego``)."""
    eval_views: str | None = field(default=None, metadata=option(
        "view sets to evaluate on, one cell each; v@+30 turns view v by 30 deg (default: the task's, e.g. "
        "front,front@+10,front@+20,front@+30,left; navigation ego,ego@+10,ego@+20,ego@+30)"))  # fmt: skip
    """Comma-separated view sets it is evaluated on, one cell each; ``v@+30`` turns view v by 30 deg. Default:
    the task's (``front,front@+10,front@+20,front@+30,left``; navigation ``ego,ego@+10,ego@+20,ego@+30``)."""
    train_jitter: str = "small"
    """Demos are rendered with this jitter (``small``: MV-MWM's training range, about +-5 deg)."""
    eval_jitter: str = "none"
    train_scene: str = field(default="fixed", metadata=option(
        "the demos' scene: fixed, randomised (seeded colours, lights, distractors per episode) or randomised-heldout "
        "(default %(default)s)", choices=SCENES))  # fmt: skip
    """The scene the demos are rendered in (:mod:`mvbench.sim.scenes`; the simulated states are the same in all)."""
    eval_scene: str = field(default="fixed", metadata=option(
        "the evaluation episodes' scene (default %(default)s); randomised-heldout draws from ranges no training "
        "scene has", choices=SCENES))  # fmt: skip
    protocol: str = field(default="bc", metadata=option(f"one of {', '.join(PROTOCOLS)} (default %(default)s)"))
    demos: int = field(default=50, metadata=option("expert demos to train on (default %(default)s)"))
    episodes: int = field(default=20, metadata=option("evaluation episodes per cell (default %(default)s)"))
    seeds: list[int] = field(default_factory=lambda: [0], metadata=option(
        "comma-separated run seeds (default %(default)s)", parse=INTS))  # fmt: skip
    split: str = field(default="test", metadata=option(
        "episode seeds to evaluate on: test (the tables) or validation (choosing budgets and settings; "
        "disjoint seeds) (default %(default)s)"))  # fmt: skip
    """Which episode seeds the cells evaluate on (:data:`~mvbench.evaluation.closed_loop.SPLITS`): ``test`` for the
    tables, ``validation`` for every choice made before them (budgets, demo counts), never the test episodes."""
    condition: str = field(default="none", metadata=option(
        "what the policy is told about the camera: none, extrinsics (the 4x4 world-to-camera matrix) or plucker "
        "(a Plücker ray map, encoded by a conv net trained with the policy) (default %(default)s)",
        choices=CONDITIONS))  # fmt: skip
    """Camera conditioning (:mod:`mvbench.evaluation.conditioning`), computed from ``info["cameras"]`` and appended
    to the frozen features of every step, for any encoder and protocol."""
    init_seed: int | None = field(default=None, metadata=option(
        "seed of an encoder built without a checkpoint, e.g. random-cnn's initialisation (default: its own)"))  # fmt: skip
    """The ``seed`` of an encoder built without a checkpoint (random-cnn's initialisation, its "pretraining seed"
    in a table's runs); None: the class's default. Only for classes whose constructor takes ``seed``."""
    budget: int | None = field(default=None, metadata=option("policy gradient steps (default: the protocol's)"))
    """Policy gradient steps (default: the protocol's); the headline is the policy at the end of it."""
    curve: int = field(default=0, metadata=option("also evaluate N policy checkpoints (AUC, max, last-4)"))
    """Also evaluate this many evenly spaced policy checkpoints: Table-3 AUC, max and last-4 mean."""
    prompt_views: str = field(default="front,wrist", metadata=option("latent-prompt: prompt views (first: training)"))
    """latent-prompt: views the evaluation prompts come from (training prompts: the first)."""
    prompt_k: int = field(default=8, metadata=option(
        "latent-prompt: frames between the two prompt frames of a latent action (default %(default)s)"))  # fmt: skip
    width: int = field(default=64, metadata=option("square image size"))
    quality: str = "fast"
    out: str = field(default="runs/eval", metadata=option("results directory (default %(default)s)"))
    device: str = field(default="cpu", metadata=option(
        "where the frozen encoder runs: cpu, cuda or auto (a GPU when present) (default %(default)s); a GPU's "
        "features differ from the CPU's in the last bits, so a non-CPU device is part of every cell's identity"))  # fmt: skip
    """The frozen encoder's device (:func:`mvbench.train.pretrain.resolve_device`): a ViT-sized encoder needs a GPU.
    The policies stay on the CPU (MLPs of a few hundred units: a GPU buys them nothing)."""
    threads: int = field(default=1, metadata=option("torch threads (default %(default)s)"))
    """torch threads (1: on two cores it leaves the other to the renderer, and small nets run
    many times faster single-threaded on a busy machine)."""


# ------------------------------------------------------------------------------------ validation
@dataclass
class Plan:
    cfg: EvalConfig
    train_sets: list[ViewSet]
    eval_sets: list[ViewSet]
    prompt_views: list[str]
    policy_cls: type[Policy]
    budget: int
    device: str = "cpu"
    """The frozen encoder's resolved device type (``cpu`` or ``cuda``)."""


def _check_views(env_id: str, sets: list[ViewSet], what: str) -> None:
    for vs in sets:
        check_views(env_id, vs.views, f"{what} view")


def _check_unique(sets: list[ViewSet], what: str, text: str) -> None:
    """A view set given twice would be trained on twice, or evaluated as two cells of one number."""
    seen = set()
    for vs in sets:
        if vs in seen:  # front@+10 and front@10 are one set
            raise MvbenchError(f"{what} view set {vs.label!r} is given twice in {text!r}; give each once")
        seen.add(vs)


def plan(cfg: EvalConfig) -> Plan:
    """Validate the config (before any work is done: no pretraining, collection or file) and expand it."""
    spec = get_task(cfg.env)  # unknown ids: one clear error
    cfg = dataclasses.replace(cfg, train_views=cfg.train_views or spec.train_views,
                              eval_views=cfg.eval_views or spec.eval_views)  # fmt: skip
    cls = policy_class(cfg.protocol)
    train, evals = parse_view_sets(cfg.train_views), parse_view_sets(cfg.eval_views)
    _check_views(cfg.env, train, "train")
    _check_views(cfg.env, evals, "eval")
    _check_unique(train, "train", cfg.train_views)
    _check_unique(evals, "eval", cfg.eval_views)
    if any(vs.azimuth for vs in train):
        raise MvbenchError(
            f"train views are rendered from the demos' stored states without offsets; got {cfg.train_views!r}"
        )
    sizes = {len(vs.views) for vs in train + evals}
    if len(sizes) > 1:
        raise MvbenchError(
            f"every train and eval view set must have the same number of views (the policy's input); got "
            f"{cfg.train_views!r} and {cfg.eval_views!r}"
        )
    parse_jitter(cfg.train_jitter)  # unknown presets: clear errors
    for vs in evals:  # the eval env turns the jitter by the set's azimuth: out of range only once it is built
        parse_jitter(cfg.eval_jitter).shifted(vs.azimuth)
    if cls.online and len(train) > 1:
        raise MvbenchError(
            f"protocol {cfg.protocol!r} trains in one env: give one train view set, not {cfg.train_views!r}"
        )
    if cls.online and cfg.curve:
        raise MvbenchError(
            f"--curve evaluates policy checkpoints of offline protocols; {cfg.protocol!r} writes its learning curve "
            f"(success and return against env steps) into every cell instead: drop --curve {cfg.curve}"
        )
    prompts = [v.strip() for v in cfg.prompt_views.split(",") if v.strip()] if cls.needs_prompts else []
    check_views(cfg.env, prompts, "prompt view")
    for name, value in (("demos", cfg.demos), ("episodes", cfg.episodes), ("threads", cfg.threads),
                        ("prompt-k", cfg.prompt_k)):  # fmt: skip
        checks.positive_int(f"--{name}", value)
    checks.positive_int("--width", cfg.width, MAX_IMAGE_SIZE)
    get_quality(cfg.quality)
    checks.seed_list("--seeds", cfg.seeds)
    if cfg.split not in SPLITS:
        raise unknown("--split", cfg.split, SPLITS)
    for name, scene in (("--train-scene", cfg.train_scene), ("--eval-scene", cfg.eval_scene)):
        if scene not in SCENES:
            raise unknown(name, scene, SCENES)
    if cfg.condition not in CONDITIONS:
        raise unknown("--condition", cfg.condition, CONDITIONS)
    budget = cls.default_steps if cfg.budget is None else cfg.budget
    if not checks.is_int(budget) or not checks.is_int(cfg.curve) or budget <= 0 or not 0 <= cfg.curve <= budget:
        raise MvbenchError(f"--budget must be positive and --curve in [0, budget]; got {budget} and {cfg.curve}")
    checks.out_dir("--out", cfg.out)
    from mvbench.train.pretrain import resolve_device

    device = resolve_device(cfg.device).type
    if cls.online and device != "cpu":
        raise MvbenchError(f"protocol {cfg.protocol!r} runs the frozen encoder inside its training envs, on the CPU; "
                           f"use --device cpu (got {cfg.device!r})")  # fmt: skip
    # the encoder last: its checks read a checkpoint's config.json, and must see every view it will encode
    views = list(dict.fromkeys([v for vs in train + evals for v in vs.views] + prompts))
    enc_cls = check_input(cfg.encoder, cfg.checkpoint, views, cfg.width)
    if cfg.init_seed is not None:
        check_init_seed(cfg.encoder, enc_cls, cfg.checkpoint, cfg.init_seed)
    if prompts and not issubclass(enc_cls, LatentActionEncoder):
        raise MvbenchError(f"protocol {cfg.protocol!r} needs a latent-action encoder; {cfg.encoder!r} is not one")
    return Plan(cfg, train, evals, prompts, cls, budget, device)


# ------------------------------------------------------------------------------------ cells
def _train_identity(p: Plan, encoder_cls: type, weights_hash: str, seed: int) -> dict:
    """Everything that fixes the seed's trained policy: the data, the encoder's weights *and code*, the
    policy's class, settings and code, and the harness version (so a code change that bumps a version
    trains and evaluates afresh instead of reusing a stale policy or cell)."""
    c = p.cfg
    return {"env": c.env, "encoder": identity_id(c.encoder), "weights_hash": weights_hash,
            "encoder_version": code_version(encoder_cls), "protocol": c.protocol, "policy": p.policy_cls.__name__,
            "policy_config": p.policy_cls.default_config(), "policy_version": code_version(p.policy_cls),
            "harness_version": versions.HARNESS_VERSION, "train_views": [vs.label for vs in p.train_sets],
            "train_jitter": c.train_jitter, "demos": c.demos, "budget": p.budget, "curve": c.curve, "seed": seed,
            "width": c.width, "quality": c.quality,
            "prompt": [p.prompt_views[0], c.prompt_k] if p.prompt_views else None,
            # no conditioning is what every cell recorded before conditioning existed: left out, so that
            # those cells keep their hashes
            **({"conditioning": c.condition} if c.condition != "none" else {}),
            **({"train_scene": c.train_scene} if c.train_scene != "fixed" else {}),
            # the policy's weights depend on the torch thread count; the default (1) is left out of
            # the identity so that cells recorded before it was added keep their hashes
            **({"threads": c.threads} if c.threads != 1 else {}),
            # the CPU is where every cell was computed before devices were a choice: left out likewise
            **({"device": p.device} if p.device != "cpu" else {})}  # fmt: skip


@dataclass
class Cell:
    vs: ViewSet
    seed: int
    prompt_view: str | None
    identity: dict
    hash: str

    @property
    def label(self) -> str:
        return self.vs.label + (f"[prompt:{self.prompt_view}]" if self.prompt_view else "")


def cells(p: Plan, encoder_cls: type, weights_hash: str) -> list[Cell]:
    """Every cell of the plan for an encoder of this class and weights, each with its identity and hash (the
    encoder need not be loaded: ``mvbench sweep`` finds a unit's kept cells before it pretrains)."""
    out = []
    for seed in p.cfg.seeds:
        train = _train_identity(p, encoder_cls, weights_hash, seed)
        for vs in p.eval_sets:
            for pv in p.prompt_views or [None]:
                ident = {**train, "eval_view": vs.label, "eval_jitter": p.cfg.eval_jitter, "episodes": p.cfg.episodes,
                         "prompt_view": pv, "env_max_steps": get_task(p.cfg.env).max_episode_steps,
                         # the test split is what every cell recorded before splits existed: left out, so
                         # that those cells keep their hashes
                         **({"split": p.cfg.split} if p.cfg.split != "test" else {}),
                         **({"eval_scene": p.cfg.eval_scene} if p.cfg.eval_scene != "fixed" else {})}  # fmt: skip
                out.append(Cell(vs, seed, pv, ident, stable_hash(ident, 20)))
    return out


# ------------------------------------------------------------------------------------ policy training
def _demo_episodes(p: Plan, encoder, progress: bool) -> tuple[list[EpisodeFeatures], dict]:
    c = p.cfg
    views = list(dict.fromkeys(v for vs in p.train_sets for v in vs.views))
    with timed("demos"):
        root = demo_set(c.env, c.demos, views, c.train_jitter, c.width, c.quality, progress, scene=c.train_scene)
    eps = [ep for _, ep in ds.iter_episodes(root, images=False)]  # the frames are read again, one episode at a time, to encode
    if not eps:
        raise MvbenchError(f"demo dataset {str(root)!r} is empty")
    prompts = None
    if p.prompt_views:
        with timed("demos"):
            proot = demo_set(c.env, c.demos, [p.prompt_views[0]], c.train_jitter, c.width, c.quality, progress,
                             scene=c.train_scene)  # fmt: skip
        with timed("encoding"):
            prompts = episode_latents(encoder, proot, p.prompt_views[0], c.prompt_k, progress)
    out = []
    for vs in p.train_sets:
        with timed("encoding"):
            feats = episode_features(encoder, root, vs.views, progress)
        for i, (f, ep) in enumerate(zip(feats, eps, strict=True)):
            if c.condition != "none":  # the camera each demo step was rendered from, as info["cameras"] gives it
                f = np.concatenate([f, episode_camera_input(c.condition, ep.cameras, vs.views, c.width)], axis=1)
            out.append(EpisodeFeatures(f, ep.proprio, ep.actions, None if prompts is None else prompts[i]))
    info = {"dataset": str(root), "demo_success": float(np.mean([ep.success[-1] for ep in eps])),
            "demo_steps": int(sum(len(ep) for ep in eps))}  # fmt: skip
    return out, info


def _policy_files(out: Path, h: str) -> tuple[Path, Path]:
    return out / "policies" / f"{h}.safetensors", out / "policies" / f"{h}.json"


def trained_policy(p: Plan, encoder, seed: int, demos_fn, progress: bool) -> dict[int, Policy]:
    """The seed's policy (trained once, stored, reloaded on a re-run) and its curve checkpoints: step -> policy."""
    from safetensors.torch import load_file, save_file

    c = p.cfg
    ident = _train_identity(p, type(encoder), encoder.weights_hash, seed)
    weights, meta = _policy_files(Path(c.out), stable_hash(ident, 20))
    steps = cell_steps(p) if c.curve else []
    with file_lock(weights.with_suffix(".lock")):
        if not (weights.exists() and meta.exists()):
            episodes, info = demos_fn()
            pol = _new_policy(p, episodes, ident["policy_config"])
            snaps: dict[str, torch.Tensor] = {}

            def snapshot(step: int) -> None:
                snaps.update({f"step{step}.{k}": v.detach().clone() for k, v in pol.state_dict().items()})

            online = {"env_fn": _train_env_fn(p, encoder), "workdir": weights.with_suffix(".run")} if pol.online else {}
            t0 = time.perf_counter()
            with timed("policy training"):
                history = pol.fit(episodes, p.budget, seed, progress, on_checkpoint=snapshot, checkpoint_at=steps,
                                  **online)  # fmt: skip
            # copies: SB3 names one module twice (a Plücker policy's features_extractor is its pi_features_extractor),
            # and safetensors refuses tensors that share memory
            state = {f"final.{k}": v.detach().clone() for k, v in pol.state_dict().items()} | snaps
            save_file({k: v.contiguous() for k, v in state.items()}, str(weights) + ".tmp")
            Path(str(weights) + ".tmp").replace(weights)
            dims = {"obs_dim": pol.obs_dim, "proprio_dim": pol.proprio_dim, "action_dim": pol.action_dim,
                    "prompt_dim": pol.prompt_dim, **({"plucker": pol.plucker} if pol.plucker else {})}  # fmt: skip
            write_atomic(meta, json.dumps({"identity": ident, "dims": dims, "config": pol.config(), "history": history,
                                           "checkpoints": steps, "fit_s": time.perf_counter() - t0, **info}, indent=2))  # fmt: skip
    m = json.loads(meta.read_text())
    state = load_file(str(weights))
    out = {}
    for key in ["final", *[f"step{s}" for s in m["checkpoints"]]]:
        pol = p.policy_cls(**m["dims"], **m["config"])
        pol.load_state_dict({k[len(key) + 1 :]: v for k, v in state.items() if k.startswith(key + ".")})
        pol.eval()
        pol.history = m["history"]
        out[p.budget if key == "final" else int(key[4:])] = pol
    return out


def _train_env_fn(p: Plan, encoder):
    """An online protocol's training env: the train view set, with the train jitter, as frozen features."""
    from mvbench.evaluation.wrappers import FrozenFeatures

    c, vs = p.cfg, p.train_sets[0]

    def make() -> gym.Env:
        env = gym.make(c.env, views=list(vs.views), jitter=c.train_jitter, width=c.width, height=c.width,
                       quality=c.quality, render_threads=1, scene=c.train_scene)  # fmt: skip
        return FrozenFeatures(env, encoder, views=vs.views, condition=c.condition)

    return make


def _new_policy(p: Plan, episodes: list[EpisodeFeatures], config: dict) -> Policy:
    """A fresh policy sized for the demos, built with exactly the settings its identity records."""
    e = episodes[0]
    # a Plücker map is the features' last columns (camera_input appends it): the policy encodes it apart
    views = len(p.train_sets[0].views)
    plucker = [e.features.shape[1] - camera_dim("plucker", views), views] if p.cfg.condition == "plucker" else None
    return p.policy_cls(obs_dim=e.features.shape[1], proprio_dim=e.proprio.shape[1], action_dim=e.actions.shape[1],
                        prompt_dim=0 if e.prompts is None else e.prompts.shape[1],
                        **({"plucker": plucker} if plucker else {}), **config)  # fmt: skip


# ------------------------------------------------------------------------------------ prompts
def _prompt_fn(p: Plan, encoder, view: str):
    """Latent prompts of an expert demonstration of the eval episode's own task instance, from ``view``."""
    c = p.cfg
    env = gym.make(c.env, views=[view], jitter=c.eval_jitter, width=c.width, height=c.width, quality=c.quality,
                   render_threads=1, scene=c.eval_scene)  # fmt: skip

    def prompts(seed: int, _eval_env) -> np.ndarray:
        obs, info = env.reset(seed=seed)
        expert, frames, done = expert_for(env), [obs["pixels"][view]], False
        while not done:
            obs, _, term, trunc, info = env.step(expert(obs, info))
            frames.append(obs["pixels"][view])
            done = term or trunc
        return prompt_latents(encoder, np.stack(frames), view, c.prompt_k)

    return prompts, env


# ------------------------------------------------------------------------------------ the run
def _row(p: Plan, cell: Cell, encoder, outcomes_by_step: dict[int, list[dict]], shift: float, wall: float,
         history: list[dict] | None = None) -> dict:  # fmt: skip
    c = p.cfg
    final = outcomes_by_step[p.budget]
    succ = int(sum(o["success"] for o in final))
    lo, hi = wilson(succ, len(final))
    curve = None
    auc = mx = last4 = None
    if c.curve:
        curve = [{"step": s, "success": float(np.mean([o["success"] for o in outs]))}
                 for s, outs in sorted(outcomes_by_step.items())]  # fmt: skip
        rates = [r["success"] for r in curve]
        auc, mx, last4 = float(np.mean(rates)), float(np.max(rates)), float(np.mean(rates[-4:]))
    ident = cell.identity
    return {
        "env": c.env, "env_version": c.env.rsplit("-", 1)[-1], "encoder": c.encoder,
        "weights_hash": encoder.weights_hash, "encoder_version": ident["encoder_version"], "protocol": c.protocol,
        "policy_version": ident["policy_version"], "train_views": ",".join(vs.label for vs in p.train_sets),
        "eval_view": cell.label, "train_jitter": c.train_jitter, "eval_jitter": c.eval_jitter, "width": c.width,
        "quality": c.quality, "azimuth_offset": cell.vs.azimuth, "shift_deg": shift,
        "in_distribution": in_distribution(p, cell.vs), "shift_range": shift_range(p, cell.vs, shift),
        "pretrain_seed": c.init_seed if c.init_seed is not None else pretrain_seed(c.checkpoint),
        "pretrain_steps": pretrain_steps(c.checkpoint), "pretrain_envs": pretrain_envs(c.checkpoint),
        "seed": cell.seed, "split": c.split,
        "conditioning": c.condition, "train_scene": c.train_scene, "eval_scene": c.eval_scene,
        "demos": c.demos, "budget": p.budget, "n": len(final), "successes": succ, "success": succ / len(final),
        "ci_low": lo, "ci_high": hi, "auc": auc, "max": mx, "last4": last4,
        "mean_length": float(np.mean([o["length"] for o in final])), "harness_version": ident["harness_version"],
        "config_hash": stable_hash(ident), "cell_hash": cell.hash, "wall_s": wall,
        **provenance(), "checkpoint": c.checkpoint, "prompt_view": cell.prompt_view, "curve": curve,
        "outcomes": final, "config": ident, **_learning(p, history), **_episode_metrics(c.env, final),
    }  # fmt: skip


def _episode_metrics(env_id: str, outcomes: list[dict]) -> dict:
    """The task's own episode metrics (navigation: collision, spl, personal_space, ...) averaged over the
    cell's episodes, under their own names; an episode where one is undefined (None: ``time_to_goal``
    without reaching the goal) is left out of its mean (None when no episode defines it)."""
    out = {}
    for k in get_task(env_id).episode_metrics:
        values = np.array([np.nan if o[k] is None else o[k] for o in outcomes], dtype=float)
        out[k] = float(np.nanmean(values)) if np.isfinite(values).any() else None
    return out


def _learning(p: Plan, history: list[dict] | None) -> dict:
    """An online protocol's learning curve (one row per training episode: env steps so far, return, length,
    success) and its env steps; nothing for an offline one."""
    if not p.policy_cls.online:
        return {}
    return {"env_steps": p.budget, "learning_curve": history}


def in_distribution(p: Plan, vs: ViewSet) -> bool:
    """Whether the cell's viewpoints can be ones the policy was trained on: its view set is a train
    view set and the eval jitter, turned by the set's azimuth, overlaps the train jitter (``small``
    training with no eval jitter at the nominal view is; ``front@+10`` or ``small-heldout`` is not)."""
    if not any(sorted(vs.views) == sorted(t.views) for t in p.train_sets):
        return False
    return parse_jitter(p.cfg.eval_jitter).shifted(vs.azimuth).overlaps(parse_jitter(p.cfg.train_jitter))


def shift_range(p: Plan, vs: ViewSet, shift: float) -> str:
    """Where the cell lies against the viewpoints the policy was trained on: ``in view`` (a train view set at its
    nominal pose, as trained), ``interpolation`` (a viewpoint inside the training range that no demo had
    exactly: a turned view within the train jitter's azimuth range, or a held-out jitter that overlaps it) or
    ``extrapolation`` (outside it). View-diverse training (``--train-jitter medium`` or ``large``) moves cells
    from the third to the second; docs/evaluation.md reports the two apart."""
    if in_distribution(p, vs):
        nominal = shift < 0.5 and p.cfg.eval_jitter in ("none", p.cfg.train_jitter)
        return "in view" if nominal else "interpolation"
    half = max((max(abs(lo), abs(hi)) for lo, hi in parse_jitter(p.cfg.train_jitter).ranges.get("azimuth", ())),
               default=0.0)  # fmt: skip
    return "interpolation" if 0.5 <= shift <= half + 1e-6 else "extrapolation"


def _training_int(checkpoint: str | None, key: str) -> int | None:
    """An integer ``key`` of the ``training`` record in a checkpoint's ``config.json`` (None: no checkpoint,
    or none recorded)."""
    if not checkpoint:
        return None
    try:
        value = json.loads((Path(checkpoint) / "config.json").read_text()).get("training", {}).get(key)
    except (OSError, ValueError, AttributeError):
        return None
    return value if checks.is_int(value) else None


def pretrain_seed(checkpoint: str | None) -> int | None:
    """The pretraining seed a checkpoint's ``config.json`` records (None: no checkpoint, or none recorded)."""
    return _training_int(checkpoint, "seed")


def pretrain_steps(checkpoint: str | None) -> int | None:
    """The pretraining budget (steps trained) a checkpoint's ``config.json`` records (None: no checkpoint,
    or none recorded)."""
    return _training_int(checkpoint, "steps")


def pretrain_envs(checkpoint: str | None) -> str | None:
    """The envs a checkpoint was pretrained on, ``+``-joined in its data's order (several: multi-task), from its
    ``config.json`` (None: no checkpoint, or a checkpoint that does not record its env)."""
    if not checkpoint:
        return None
    try:
        training = json.loads((Path(checkpoint) / "config.json").read_text()).get("training", {})
    except (OSError, ValueError, AttributeError):
        return None
    envs = training.get("envs") or ([training["env"]] if training.get("env") else [])
    return "+".join(map(str, envs)) or None


def cell_steps(p: Plan) -> list[int]:
    """Policy checkpoints each cell evaluates: the final one, or ``curve`` evenly spaced ones ending there."""
    c = p.cfg
    return [round(p.budget * (i + 1) / c.curve) for i in range(c.curve)] if c.curve else [p.budget]


def evaluate(cfg: EvalConfig, progress: bool = True) -> list[dict]:
    """Run (or finish) every cell of ``cfg``; returns their rows (including cells finished earlier).

    Raises:
        MissingCellsError: a cell that another process claimed has no result once that process is gone.
    """
    p = plan(cfg)
    git_sha()  # read (and cached) now: rows name the commit this process started from, not a later one
    torch.set_num_threads(cfg.threads)
    all_views = [v for vs in p.train_sets + p.eval_sets for v in vs.views]
    encoder = load_frozen(cfg.encoder, cfg.checkpoint, views=list(dict.fromkeys(all_views)), image_size=cfg.width,
                          task=get_task(cfg.env), init_seed=cfg.init_seed).to(p.device)  # fmt: skip
    if p.prompt_views and not isinstance(encoder, LatentActionEncoder):
        raise MvbenchError(f"protocol 'latent-prompt' needs a latent-action encoder; {cfg.encoder!r} is not one")
    out = Path(cfg.out)
    planned = cells(p, type(encoder), encoder.weights_hash)
    todo = [c for c in planned if read_row(cell_path(out, c.hash)) is None]
    demos_cache: list = []

    def demos_fn():
        if not demos_cache:
            demos_cache.append(_demo_episodes(p, encoder, progress))
        return demos_cache[0]

    steps = cell_steps(p)
    bar = tqdm(total=len(todo) * cfg.episodes * len(steps), desc=f"evaluate {cfg.encoder}", unit="ep",
               disable=not progress)  # fmt: skip
    pool = EnvPool(cfg.env, cfg.eval_jitter, cfg.width, cfg.quality, cfg.eval_scene, min(EPISODE_BATCH, cfg.episodes))
    try:
        for seed in cfg.seeds:
            mine = [c for c in todo if c.seed == seed]
            if not mine:
                continue
            policies = trained_policy(p, encoder, seed, demos_fn, progress)
            for cell in mine:
                _run_cell(p, cell, encoder, policies, steps, bar, pool)
    finally:
        pool.close()
        bar.close()
        demos_cache.clear()
        release_memory()  # a worker evaluates many configs in one process: see mvbench.host.release_memory
    return _collect_rows(out, planned)


CELLS_WRITTEN = [0]
"""Cells this process has computed and written, in all (a sweep unit's cost line counts its own from it)."""


def _run_cell(p: Plan, cell: Cell, encoder, policies: dict[int, Policy], steps: list[int], bar,
              pool: EnvPool) -> None:  # fmt: skip
    cfg, out = p.cfg, Path(p.cfg.out)
    path = cell_path(out, cell.hash)
    with file_lock(out / "locks" / f"{cell.hash}.lock", blocking=False) as mine:
        if not mine or read_row(path) is not None:  # another process has it, or it finished meanwhile
            bar.update(cfg.episodes * len(steps))
            return
        t0 = time.perf_counter()
        envs = pool.envs(cell.vs)  # the config's envs for these views, their jitter set to this cell's
        prompt_env = None
        prompts = None
        if cell.prompt_view:
            prompts, prompt_env = _prompt_fn(p, encoder, cell.prompt_view)
        results: dict[int, list[dict]] = {}
        wins = [0]
        try:
            for step in steps:

                def tick(o, step=step):
                    wins[0] += o["success"] if step == p.budget else 0
                    bar.update(1)
                    bar.set_postfix_str(f"{cell.label} seed {cell.seed}: {wins[0]} ok")

                with timed("episodes"):
                    results[step] = run_episodes(envs, cell.vs, encoder, policies[step],
                                                 eval_seeds(cell.seed, cfg.episodes, cfg.split), prompts, on_episode=tick,
                                                 condition=cfg.condition)  # fmt: skip
        finally:
            if prompt_env is not None:
                prompt_env.close()
        shift = view_shift(cfg.env, p.train_sets, cell.vs, cfg.width)
        history = getattr(policies[p.budget], "history", None)
        write_row(out, _row(p, cell, encoder, results, shift, time.perf_counter() - t0, history))
        CELLS_WRITTEN[0] += 1


class MissingCellsError(MvbenchError):
    """Planned cells that have no result after the run (the process that claimed them died).

    ``rows`` holds the rows of the cells that did finish, ``missing`` the cells without one.
    """

    def __init__(self, out: Path, rows: list[dict], missing: list[Cell], planned: int):
        self.rows, self.missing = rows, missing
        names = ", ".join(f"{c.label} seed {c.seed} ({c.hash[:8]})" for c in missing)
        super().__init__(
            f"{len(missing)} of {planned} planned cells have no result in {str(out)!r}: {names}; the process that "
            "claimed them stopped before writing their results (killed?); run the same command again to compute them"
        )


def _collect_rows(out: Path, planned: list[Cell]) -> list[dict]:
    """The rows of every planned cell, waiting for cells that other processes are still computing.

    Raises:
        MissingCellsError: a cell still has no row once its lock is free (its process died), so a run
            never reports success with cells silently left out.
    """
    rows, missing = [], []
    for cell in planned:
        path = cell_path(out, cell.hash)
        row = read_row(path)
        if row is None:  # claimed by another process: wait for it to finish the cell
            with file_lock(out / "locks" / f"{cell.hash}.lock"):
                row = read_row(path)
        if row is None:
            missing.append(cell)
        else:
            rows.append(row)
    if missing:
        raise MissingCellsError(out, rows, missing, len(planned))
    return rows
