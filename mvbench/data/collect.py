"""Collect expert demonstrations, and re-render stored demonstrations from any viewpoint.

    mvbench collect --env MultiView-PickPlace-v0 --episodes 50 --out data/pickplace --jitter small
    mvbench collect --env MultiView-PickPlace-v0 --episodes 50 --out data/unpaired --views wrist,front --mode unpaired
    mvbench rerender --dataset data/pickplace --out data/pickplace-left --views left --jitter medium
    mvbench collect --env MultiView-PickPlace-v0 --episodes 50 --out data/scenes --scene randomised

Episode ``i`` is always reset with seed ``seed + i``, so an interrupted collection resumes by
skipping the episode files that exist: nothing is lost or written twice.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import gymnasium as gym
import numpy as np
from tqdm import tqdm

from mvbench import checks
from mvbench.cli_args import ENV_HELP, NAMES, QUALITY_HELP, VIEWS_HELP, not_an_option, option
from mvbench.data import dataset as ds
from mvbench.envs.registry import DEFAULT_ENV, TASKS, get_task
from mvbench.envs.spec import expert_for
from mvbench.errors import MvbenchError, unknown
from mvbench.sim.cameras import PARAMS, ViewOffset
from mvbench.sim.scenes import SCENES

MODES = ("paired", "unpaired")


@dataclass
class CollectConfig:
    """What ``mvbench collect`` records; each field is one of its options (:mod:`mvbench.cli_args`)."""

    env: str = field(default=DEFAULT_ENV, metadata=option(ENV_HELP))
    episodes: int = 10
    out: str = field(default="data/demos", metadata=option(required=True))
    views: list[str] | None = field(default=None, metadata=option(VIEWS_HELP, parse=NAMES))
    """Views to record (default: all of the env's)."""
    jitter: str = "none"
    mode: str = field(default="paired", metadata=option(
        "paired (all views every step) or unpaired (one view per episode)"))  # fmt: skip
    """paired: every view of every step; unpaired: episode i is recorded from views[i % len(views)] only."""
    seed: int = 0
    width: int = 64
    height: int = 64
    quality: str = field(default="fast", metadata=option(QUALITY_HELP))
    shake: float = field(default=0.0, metadata=option("per-step random walk std (deg) of mounted cameras"))
    scene: str = field(default="fixed", metadata=option(
        "the backend's own scene, or table, floor, wall colours, lights and distractors drawn per episode",
        choices=SCENES))  # fmt: skip
    """``fixed`` (the backend's own), ``randomised`` or ``randomised-heldout`` (:mod:`mvbench.sim.scenes`)."""
    env_kwargs: dict = field(default_factory=dict, metadata=not_an_option("gymnasium.make keywords: Python only"))

    def identity(self) -> dict:
        """The fields that must match to resume into an existing directory."""
        d = dataclasses.asdict(self)
        d.pop("episodes")
        d.pop("out")
        if d["scene"] == "fixed":  # as before scenes existed: a fixed-scene collection keeps its config and key
            d.pop("scene")
        return d


def _env_kwargs(cfg: CollectConfig, views: list[str]) -> dict:
    scene = {} if cfg.scene == "fixed" else {"scene": cfg.scene}
    return dict(
        views=views, width=cfg.width, height=cfg.height, jitter=cfg.jitter,
        quality=cfg.quality, shake=cfg.shake, **scene, **cfg.env_kwargs,
    )  # fmt: skip


def _validate(cfg: CollectConfig) -> list[str]:
    get_task(cfg.env)
    if cfg.mode not in MODES:
        raise unknown("mode", cfg.mode, MODES)
    if not checks.is_int(cfg.episodes) or cfg.episodes <= 0:
        raise MvbenchError(f"--episodes must be positive, got {cfg.episodes!r}")
    checks.seed("--seed", cfg.seed)  # gymnasium refuses a negative seed only at the first reset
    checks.out_dir("--out", cfg.out)
    if "scene" in cfg.env_kwargs:
        raise MvbenchError("give the scene as --scene (CollectConfig.scene), not in env_kwargs")
    env = gym.make(cfg.env, **_env_kwargs(cfg, cfg.views))  # validates views, jitter, sizes, quality
    views = [v.name for v in env.unwrapped.views]
    env.close()
    return views


def record_episode(env, seed: int, views: list[str]) -> ds.Episode:
    """Run the env's expert for one episode and return what it saw and did."""
    obs, info = env.reset(seed=seed)
    expert = expert_for(env)  # made for this episode (an expert may keep state within it)
    specs = {v.name: v.to_dict() for v in env.unwrapped.views}
    rec = ds.EpisodeRecorder(views, seed, env.unwrapped.metadata["instruction"], specs)
    done = False
    while not done:
        action = expert(obs, info)
        next_obs, reward, term, trunc, next_info = env.step(action)
        done = term or trunc
        rec.add(obs, info, action, reward, done, next_info["success"])
        obs, info = next_obs, next_info
    return rec.finish()


def collect(cfg: CollectConfig, progress: bool = True) -> Path:
    """Collect (or resume collecting) ``cfg.episodes`` expert episodes into ``cfg.out``."""
    views = _validate(cfg)
    root = Path(cfg.out)
    ds.prepare_dir(root, cfg.identity())
    env_args = {"env_name": cfg.env, "env_kwargs": _env_kwargs(cfg, views), "type": "mvbench",
                "instruction": TASKS[cfg.env].instruction, "mode": cfg.mode}  # fmt: skip
    done = set(ds.finished_episodes(root))
    groups = [views] if cfg.mode == "paired" else [[v] for v in views]
    envs: dict[int, gym.Env] = {}
    bar = tqdm(total=cfg.episodes, initial=len(done & set(range(cfg.episodes))), desc=f"collect {cfg.env}",
               unit="ep", disable=not progress)  # fmt: skip
    successes = []
    try:
        for i in range(cfg.episodes):
            if i in done:
                continue
            g = i % len(groups)
            if g not in envs:
                envs[g] = gym.make(cfg.env, **_env_kwargs(cfg, groups[g]))
            env = envs[g]
            ep = record_episode(env, cfg.seed + i, groups[g])
            ds.write_episode(ds.episode_path(root, i), i, ep)
            ds.write_index(root, env_args)
            successes.append(bool(ep.success[-1]))
            bar.update(1)
            bar.set_postfix(success=f"{np.mean(successes):.2f}")
    finally:
        bar.close()
        for env in envs.values():
            env.close()
    ds.write_index(root, env_args)
    return root


# ---------------------------------------------------------------------------- re-rendering
def _offsets_at(ep: ds.Episode, view: str, t: int) -> ViewOffset:
    return ViewOffset(*(float(x) for x in ep.cameras[view]["offset"][t]))


def rerender_episode(env, ep: ds.Episode, offsets: dict[str, ViewOffset] | None = None, scene=None) -> ds.Episode:
    """Render every stored state of ``ep`` through ``env``'s views.

    With ``offsets=None`` each view uses the per-step offsets stored in the episode (so the original
    views reproduce the original frames exactly); otherwise the given fixed offsets. With ``scene=None``
    the episode's own scene (its record, ``ep.scene``); otherwise the given :class:`~mvbench.sim.scenes.Scene`.
    """
    base = env.unwrapped
    base.set_scene(ep.scene if scene is None else scene)
    names = [v.name for v in base.views]
    images = {v: [] for v in names}
    cams = {v: {"intrinsics": [], "extrinsics": [], "offset": [], "angular_distance": []} for v in names}
    for t, state in enumerate(ep.states):
        base.set_sim_state(state)
        offs = offsets if offsets is not None else {v: _offsets_at(ep, v, t) for v in names}
        poses = base.camera_poses(offs)
        for v, img in base.render_views(poses).items():
            images[v].append(img)
        for v, c in base.camera_info(poses, offs).items():
            for k in ("intrinsics", "extrinsics", "angular_distance"):
                cams[v][k].append(c[k])
            cams[v]["offset"].append([c["offset"][p] for p in PARAMS])
    shown = base.current_scene()
    return dataclasses.replace(
        ep,
        scene=None if shown.name == "fixed" else shown.to_dict(),
        view_specs={v.name: v.to_dict() for v in base.views},
        images={v: np.stack(x) for v, x in images.items()},
        cameras={v: {k: np.asarray(a) for k, a in c.items()} for v, c in cams.items()},
    )


def rerender(dataset: str | Path, out: str | Path, views: list[str] | None = None, jitter: str | None = None,
             seed: int = 0, progress: bool = True, scene: str | None = None) -> Path:  # fmt: skip
    """Re-render a dataset into ``out``: its own views, offsets and scenes by default (exact reproduction),
    or new ``views`` with offsets drawn once per episode from ``jitter`` (seeded by ``seed`` and the
    episode index), or another ``scene`` (:data:`~mvbench.sim.scenes.SCENES`): each episode in the scene
    that scene's env draws at a reset with the episode's seed, as if it had been collected with it (the
    states do not depend on the scene)."""
    src = Path(dataset)
    # a collected dataset's config has these (a re-rendered one, or a checkpoint directory, does not)
    cfg = ds.check_dataset(src, need=("env", "width", "height", "quality", "views"))
    checks.seed("--seed", seed)
    checks.out_dir("--out", out)
    if scene is not None and scene not in SCENES:
        raise unknown("scene", scene, SCENES)
    if Path(out).resolve() == src.resolve():
        raise MvbenchError(f"--out {str(out)!r} is the --dataset itself; re-render into another directory")
    env_id = cfg["env"]
    if env_id not in TASKS:
        raise unknown(f"env id in {str(src / ds.CONFIG)!r}:", env_id, TASKS)
    kwargs = dict(width=cfg["width"], height=cfg["height"], quality=cfg["quality"], **cfg.get("env_kwargs", {}))
    new_views = views is not None or jitter is not None
    # the source's config fixes its episodes; its path is not part of what the re-rendering holds (a moved
    # cache, or a copy of the source, resumes into the same directory)
    identity = {"source_config": cfg, "views": views, "jitter": jitter, "seed": seed}
    if scene is not None:  # (absent: as before scenes existed, so re-renderings keep their keys)
        identity["scene"] = scene
    kwargs["scene"] = scene or "fixed"
    if views is not None or jitter is not None or scene is not None:
        probe = gym.make(env_id, views=views or cfg["views"], jitter=jitter or "none", **kwargs)  # validate first
        probe.close()
    root = Path(out)
    ds.prepare_dir(root, identity)
    env_args = {**ds.read_env_args(src), "rerendered_from": str(src)}
    if new_views:
        env_args["env_kwargs"] = {**env_args["env_kwargs"], "jitter": jitter or "none"}
        if views is not None:
            env_args["env_kwargs"]["views"] = list(views)
    if scene is not None:
        env_args["env_kwargs"] = {k: v for k, v in env_args["env_kwargs"].items() if k != "scene"}
        if scene != "fixed":
            env_args["env_kwargs"]["scene"] = scene
    done = set(ds.finished_episodes(root))
    todo = [i for i in ds.finished_episodes(src) if i not in done]
    envs: dict[tuple, gym.Env] = {}
    try:
        for i in tqdm(todo, desc="rerender", unit="ep", disable=not progress):
            ep = ds.read_episode(ds.episode_path(src, i))
            names = tuple(views or ep.views)
            if names not in envs:
                envs[names] = gym.make(env_id, views=list(names), jitter=jitter or "none", **kwargs)
            env = envs[names]
            offsets = None
            if new_views:
                rng = np.random.default_rng([seed, i])
                offsets = {v.name: env.unwrapped.jitters[v.name].sample(rng) for v in env.unwrapped.views}
            shown = None if scene is None else env.unwrapped.scene_for_seed(ep.seed)
            ds.write_episode(ds.episode_path(root, i), i, rerender_episode(env, ep, offsets, shown))
            ds.write_index(root, env_args)
    finally:
        for env in envs.values():
            env.close()
    ds.write_index(root, env_args)
    return root

