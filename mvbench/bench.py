"""``mvbench bench``: env steps/s with N views, side by side with Meta-World's own render path.

The baseline is the same Meta-World task stepped by Meta-World and rendered by Gymnasium's
MuJoCo renderer (``env.mujoco_renderer``, the backend's default quality: shadow maps and 4x
multisampling) from the *same* cameras, one ``render`` call per view. Both runs use the same
seed and the same random actions, in one process, interleaved in rounds so that machine noise
hits both alike. Only orbit views can be given to the baseline (its free camera has no roll and
no body mount). mvbench renders its views on ``render_threads`` threads (default: one per view, up
to the number of cores); the baseline's Mesa rasteriser uses its own threads on every core too.
"""

from __future__ import annotations

import os
import time
import warnings
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from mvbench import checks
from mvbench.cameras import MountView
from mvbench.envs.tasks import DEFAULT_ENV, TASKS
from mvbench.errors import MvbenchError, unknown


@dataclass
class BenchConfig:
    env: str = DEFAULT_ENV
    views: list[str] | None = None
    """Default: front, left, right, top."""
    width: int = 64
    height: int = 64
    steps: int = 200
    """mvbench steps per round."""
    baseline_steps: int = 20
    """Baseline steps per round (it is ~30x slower)."""
    rounds: int = 3
    quality: str = "fast"
    seed: int = 0
    render_threads: int | None = None
    """mvbench's render threads (default: the env's default, one per view up to the core count)."""


class _Baseline:
    """Meta-World + gymnasium's MujocoRenderer rendering the given orbit views."""

    def __init__(self, task: str, views, width: int, height: int, seed: int):
        from metaworld.env_dict import ALL_V3_ENVIRONMENTS

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            env = ALL_V3_ENVIRONMENTS[task](render_mode="rgb_array", width=width, height=height)
        env._set_task_called = True
        env._freeze_rand_vec = False
        env.seeded_rand_vec = True
        env.max_path_length = 10**9
        env.np_random = np.random.default_rng(seed)
        self.env, self.views = env, views
        self.viewer = env.mujoco_renderer._get_viewer("rgb_array")
        self.reset()

    def reset(self) -> None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self.env.reset()

    def step(self, action) -> list[np.ndarray]:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self.env.step(action)
        return self.render()

    def render(self) -> list[np.ndarray]:
        self.viewer.make_context_current()  # several GL contexts live in this process
        images = []
        for v in self.views:
            cam = self.viewer.cam
            cam.lookat[:] = v.lookat
            cam.azimuth, cam.elevation, cam.distance = v.azimuth, v.elevation, v.distance
            self.env.model.vis.global_.fovy = v.fovy
            images.append(self.viewer.render(render_mode="rgb_array", camera_id=-1))
        return images

    def close(self) -> None:
        self.env.close()


def _validate(cfg: BenchConfig) -> None:
    """Ids and counts before the minutes of stepping (0 steps or rounds would divide by a zero time)."""
    if cfg.env not in TASKS:
        raise unknown("env id", cfg.env, TASKS)
    for name, value in (("--steps", cfg.steps), ("--baseline-steps", cfg.baseline_steps), ("--rounds", cfg.rounds)):
        checks.positive_int(name, value)
    checks.seed("--seed", cfg.seed)


def run_bench(cfg: BenchConfig, log=print) -> dict:
    """Measure and return ``{"mvbench_steps_per_s", "baseline_steps_per_s", "ratio", ...}``."""
    _validate(cfg)
    views = cfg.views or ["front", "left", "right", "top"]
    env = gym.make(cfg.env, views=views, width=cfg.width, height=cfg.height, quality=cfg.quality,
                   max_episode_steps=10**9, terminate_on_success=False, render_threads=cfg.render_threads)  # fmt: skip
    view_objs = env.unwrapped.views
    mounted = [v.name for v in view_objs if isinstance(v, MountView) or v.roll != 0]
    if mounted:
        raise MvbenchError(f"the baseline can only render orbit views without roll; drop {', '.join(mounted)}")
    base = _Baseline(TASKS[cfg.env].metaworld_name, view_objs, cfg.width, cfg.height, cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    env.reset(seed=cfg.seed)
    threads = env.unwrapped._renderer.threads
    same = _same_cameras_check(env.unwrapped, base)
    log(f"same cameras: baseline vs mvbench quality=full on one state, mean |diff| = {same:.3f}/255")
    ours_t = base_t = 0.0
    ours_n = base_n = 0
    for r in range(cfg.rounds):
        actions = rng.uniform(-1, 1, size=(max(cfg.steps, cfg.baseline_steps), 4)).astype(np.float32)
        t0 = time.perf_counter()
        for a in actions[: cfg.steps]:
            env.step(a)
        ours_t += time.perf_counter() - t0
        ours_n += cfg.steps
        t0 = time.perf_counter()
        for a in actions[: cfg.baseline_steps]:
            base.step(a)
        base_t += time.perf_counter() - t0
        base_n += cfg.baseline_steps
        log(f"round {r + 1}/{cfg.rounds}: mvbench {ours_n / ours_t:.1f} steps/s, baseline {base_n / base_t:.2f} steps/s")
    env.close()
    base.close()
    ours, baseline = ours_n / ours_t, base_n / base_t
    return {
        "env": cfg.env, "views": ",".join(views), "resolution": f"{cfg.width}x{cfg.height}", "quality": cfg.quality,
        "mvbench_steps_per_s": ours, "baseline_steps_per_s": baseline, "ratio": ours / baseline,
        "mvbench_steps": ours_n, "baseline_steps": base_n, "gl_backend": _backend(),
        "baseline_vs_full_mad": same, "render_threads": threads, "cpu_count": os.cpu_count(),
    }  # fmt: skip


def _same_cameras_check(ours, base: _Baseline) -> float:
    """Put the baseline in our state and compare its images with ours at quality=full."""
    from mvbench.envs.metaworld_env import get_sim_state, set_sim_state
    from mvbench.render import MultiViewRenderer

    set_sim_state(base.env.model, base.env.data, get_sim_state(ours.model, ours.data))
    theirs = base.render()
    full = MultiViewRenderer(ours.model, [(v.width, v.height) for v in ours.views], "full")
    poses = ours.camera_poses()
    mine = full.render(ours.model, ours.data, [poses[v.name] for v in ours.views])
    full.close()
    return float(np.mean([np.abs(a.astype(int) - b.astype(int)).mean() for a, b in zip(mine, theirs)]))


def _backend() -> str:
    return os.environ.get("MUJOCO_GL", "?")

