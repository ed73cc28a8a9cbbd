"""``mvbench bench``: env steps/s with N views, side by side with the backend's own observation path.

The baseline is the backend's own way of stepping the same task and rendering the *same* cameras
(the task spec's ``bench_baseline``; for Meta-World, :mod:`mvbench.envs.metaworld.bench`). Both runs
use the same seed and the same random actions, in one process, interleaved in rounds so that machine
noise hits both alike. mvbench renders its views on ``render_threads`` threads (default: one per view,
up to the number of cores); a Mesa rasteriser in the baseline uses its own threads on every core too.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np

from mvbench import checks, timing
from mvbench.cli_args import ENV_HELP, NAMES, QUALITY_HELP, option
from mvbench.envs.registry import DEFAULT_ENV, get_task
from mvbench.envs.spec import resolve
from mvbench.host import host_info


@dataclass
class BenchConfig:
    """What ``mvbench bench`` measures; each field is one of its options (:mod:`mvbench.cli_args`)."""

    env: str = field(default=DEFAULT_ENV, metadata=option(ENV_HELP))
    views: list[str] | None = field(default=None, metadata=option(
        "comma-separated orbit views (default front,left,right,top)", parse=NAMES))  # fmt: skip
    """Default: the task's first four views."""
    width: int = 64
    height: int = 64
    steps: int = field(default=200, metadata=option("mvbench steps per round"))
    baseline_steps: int = field(default=20, metadata=option("baseline steps per round"))
    """Baseline steps per round (it is ~30x slower)."""
    rounds: int = 3
    quality: str = field(default="fast", metadata=option(QUALITY_HELP))
    seed: int = 0
    render_threads: int | None = field(default=None, metadata=option(
        "mvbench render threads (default: one per view, up to the cores)", flag="--threads"))  # fmt: skip
    """mvbench's render threads (default: the env's default, one per view up to the core count)."""


def _validate(cfg: BenchConfig) -> None:
    """Ids and counts before the minutes of stepping (0 steps or rounds would divide by a zero time)."""
    get_task(cfg.env)
    for name, value in (("--steps", cfg.steps), ("--baseline-steps", cfg.baseline_steps), ("--rounds", cfg.rounds)):
        checks.positive_int(name, value)
    checks.seed("--seed", cfg.seed)


def run_bench(cfg: BenchConfig, log=print) -> dict:
    """Measure and return ``{"mvbench_steps_per_s", "baseline_steps_per_s", "ratio", ...}``."""
    _validate(cfg)
    views = cfg.views or list(get_task(cfg.env).views)[:4]
    env = gym.make(cfg.env, views=views, width=cfg.width, height=cfg.height, quality=cfg.quality,
                   max_episode_steps=10**9, terminate_on_success=False, render_threads=cfg.render_threads)  # fmt: skip
    spec = get_task(cfg.env)
    try:
        # a backend mvbench builds itself (navigation) has no other observation path: mvbench alone
        base = resolve(spec.bench_baseline)(env.unwrapped, cfg.seed) if spec.bench_baseline else None
    except Exception:
        env.close()
        raise
    rng = np.random.default_rng(cfg.seed)
    env.reset(seed=cfg.seed)
    threads = env.unwrapped._renderer.threads
    same = None
    if base is not None:
        same = _same_cameras_check(env.unwrapped, base)
        log(f"same cameras: baseline vs mvbench quality=full on one state, mean |diff| = {same:.3f}/255")
    else:
        log(f"{cfg.env} ({spec.backend}) has no observation path but mvbench's own: mvbench alone, no ratio")
    ours_t = base_t = 0.0
    ours_n = base_n = 0
    timing.reset()
    for r in range(cfg.rounds):
        actions = rng.uniform(-1, 1, size=(max(cfg.steps, cfg.baseline_steps), *env.action_space.shape)).astype(np.float32)
        t0 = time.perf_counter()
        with timing.timed("step"):
            for a in actions[: cfg.steps]:
                env.step(a)
        ours_t += time.perf_counter() - t0
        ours_n += cfg.steps
        if base is None:
            log(f"round {r + 1}/{cfg.rounds}: mvbench {ours_n / ours_t:.1f} steps/s")
            continue
        t0 = time.perf_counter()
        for a in actions[: cfg.baseline_steps]:
            base.step(a)
        base_t += time.perf_counter() - t0
        base_n += cfg.baseline_steps
        log(f"round {r + 1}/{cfg.rounds}: mvbench {ours_n / ours_t:.1f} steps/s, baseline {base_n / base_t:.2f} steps/s")
    env.close()
    ours = ours_n / ours_t
    baseline = None
    if base is not None:
        base.close()
        baseline = base_n / base_t
    breakdown = _breakdown(timing.snapshot(), ours_n)
    return {
        "env": cfg.env, "views": ",".join(views), "resolution": f"{cfg.width}x{cfg.height}", "quality": cfg.quality,
        "mvbench_steps_per_s": ours, "baseline_steps_per_s": baseline,
        "ratio": None if baseline is None else ours / baseline, "mvbench_steps": ours_n,
        "baseline_steps": base_n if base is not None else 0, "gl_backend": _backend(),
        "baseline": None if base is None else base.description, "baseline_vs_full_mad": same, "render_threads": threads,
        "cpu_count": os.cpu_count(), "host": host_info(), "mvbench_ms_per_step": breakdown,
        "baseline_ms_per_step": None if baseline is None else 1e3 / baseline,
    }  # fmt: skip


def _breakdown(snap: dict, steps: int) -> dict[str, float]:
    """mvbench's step in milliseconds: the backend's physics, the render of all views, and the rest
    (observations, camera matrices, the privileged state, bookkeeping)."""
    ms = {k: snap.get(f"step/{k}", {"s": 0.0})["s"] * 1e3 / steps for k in ("physics", "render")}
    ms["other"] = max(0.0, snap["step"]["s"] * 1e3 / steps - ms["physics"] - ms["render"])
    return ms


def _same_cameras_check(ours, base) -> float:
    """Put the baseline in our state and compare its images with ours at quality=full."""
    from mvbench.sim.render import MultiViewRenderer

    base.load_state(ours)
    theirs = base.render()
    full = MultiViewRenderer(ours.model, [(v.width, v.height) for v in ours.views], "full")
    poses = ours.camera_poses()
    mine = full.render(ours.model, ours.data, [poses[v.name] for v in ours.views])
    full.close()
    return float(np.mean([np.abs(a.astype(int) - b.astype(int)).mean() for a, b in zip(mine, theirs)]))


def _backend() -> str:
    return os.environ.get("MUJOCO_GL", "?")

