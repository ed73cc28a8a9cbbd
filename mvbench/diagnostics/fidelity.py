"""How faithful the ``fast`` preset is to the full-mesh render, on the envs' own views.

The *reference* is the full render with shadows off and everything else as in ``fast`` (full
meshes, same lighting, no multisampling): ``REFERENCE``. What ``fast`` changes beyond that is the
low-triangle render model (:mod:`mvbench.sim.render_model`), so that is what is measured. States come
from expert rollouts under a jitter, so the arm, the objects and the cameras all move.

Multisampling is left out of the reference on purpose: at 64x64, 4x MSAA against none changes
~10% of pixels by more than 16/255 even with identical meshes (docs/rendering.md), so no
no-MSAA preset could meet a within-16 test against an MSAA reference.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from mvbench.envs.spec import expert_for
from mvbench.sim.render import MultiViewRenderer, RenderQuality, get_quality, with_quality

REFERENCE = with_quality("full", name="reference", shadows=False, multisamples=0)
#: The same with the backend's 4x multisampling kept (for the record: no 1-sample preset can match it).
REFERENCE_MSAA = with_quality("full", name="reference-msaa", shadows=False)
MAX_MAD = 2.0
MIN_WITHIN_16 = 0.99


@dataclass
class ViewFidelity:
    env: str
    view: str
    frames: int
    mad_mean: float
    mad_worst: float
    within16_mean: float
    within16_worst: float

    @property
    def passed(self) -> bool:
        return self.mad_worst <= MAX_MAD and self.within16_worst >= MIN_WITHIN_16


def _diff(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    d = np.abs(a.astype(np.int16) - b.astype(np.int16))
    return float(d.mean()), float((d.max(axis=-1) <= 16).mean())


def measure(env_id: str, episodes: int = 2, every: int = 10, jitter: str = "small", seed: int = 0,
            quality: str = "fast", timing_renders: int = 20,
            reference: RenderQuality = REFERENCE) -> tuple[list[ViewFidelity], dict]:  # fmt: skip
    """Per-view fidelity over expert-rollout states, and renders/s of both renderers.

    Returns ``(rows, speed)`` with ``speed = {"fast_renders_per_s", "reference_renders_per_s"}``;
    one render draws all views of a state.
    """
    env = gym.make(env_id, jitter=jitter, quality=quality)
    base = env.unwrapped
    ref = MultiViewRenderer(base.model, [(v.width, v.height) for v in base.views], reference)
    names = [v.name for v in base.views]
    stats: dict[str, list[tuple[float, float]]] = {v: [] for v in names}
    try:
        for ep in range(episodes):
            obs, info = env.reset(seed=seed + ep)
            expert, t, done = expert_for(env), 0, False  # an expert is made for one episode
            while not done:
                if t % every == 0:
                    poses = base.camera_poses()
                    ours = base.render_views(poses)
                    theirs = ref.render(base.model, base.data, [poses[v] for v in names])
                    for v, img in zip(names, theirs):
                        stats[v].append(_diff(ours[v], img))
                obs, _, term, trunc, info = env.step(expert(obs, info))
                done, t = term or trunc, t + 1
        poses = base.camera_poses()
        pose_list = [poses[v] for v in names]
        fast_t = ref_t = 0.0
        for _ in range(timing_renders):  # interleaved, so machine load hits both alike
            t0 = time.perf_counter()
            base.render_views(poses)
            fast_t += time.perf_counter() - t0
            t0 = time.perf_counter()
            ref.render(base.model, base.data, pose_list)
            ref_t += time.perf_counter() - t0
    finally:
        ref.close()
        env.close()
    rows = [
        ViewFidelity(
            env_id, v, len(s), float(np.mean([m for m, _ in s])), float(max(m for m, _ in s)),
            float(np.mean([w for _, w in s])), float(min(w for _, w in s)),
        )  # fmt: skip
        for v, s in stats.items()
    ]
    speed = {
        "quality": get_quality(quality).name,
        "reference": reference.name,
        "fast_renders_per_s": timing_renders / fast_t,
        "reference_renders_per_s": timing_renders / ref_t,
    }
    return rows, speed
