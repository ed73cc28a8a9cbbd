"""Closed-loop evaluation: a trained policy acting on frozen features, in the env, from one view set.

    vs = parse_view_set("front@+30")             # the front camera turned 30 degrees in azimuth
    envs = [make_eval_env(env_id, vs, "none") for _ in range(EPISODE_BATCH)]
    outcomes = run_episodes(envs, vs, encoder, policy, seeds=eval_seeds(0, 20))

Each step renders only the evaluated views, encodes them with the frozen encoder, and asks the
policy for an action; :data:`EPISODE_BATCH` episodes run side by side, so that one encoder forward
serves all of them, and their envs can step on a few threads at once
(:class:`~mvbench.evaluation.env_threads.EnvThreads`: ``run_episodes(EnvThreads(make, 10), ...)``).
An episode succeeds when ``info["success"]`` is set before the env's horizon.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from mvbench.encoders.base import FrozenEncoder
from mvbench.errors import MvbenchError, unknown
from mvbench.evaluation.conditioning import camera_input
from mvbench.evaluation.env_threads import EnvGroup
from mvbench.evaluation.features import encode_frames
from mvbench.evaluation.policies.base import Policy
from mvbench.sim.cameras import angular_distance
from mvbench.sim.jitter import parse_jitter
from mvbench.timing import timed

EVAL_SEED = 100_000
"""Test episodes of run seed s use env seeds ``EVAL_SEED + 1000 s + i``: never a demo's seed."""
VALIDATION_SEED = 20_000_000
"""Validation episodes of run seed s use env seeds ``VALIDATION_SEED + 1000 s + i``: disjoint from the test
episodes (which end below 10,000,000 for any run seed below 9,900), the demos and the probes."""
#: Episode seed ranges by split: budgets and other choices are made on ``validation``, tables report ``test``.
SPLITS = {"test": EVAL_SEED, "validation": VALIDATION_SEED}

_VIEW_SET = re.compile(r"^(?P<views>[A-Za-z0-9_\-+]+?)(@(?P<az>[+-]?\d+(\.\d+)?))?$")


@dataclass(frozen=True)
class ViewSet:
    """One or more views the policy sees at once, optionally turned by a fixed azimuth offset."""

    views: tuple[str, ...]
    azimuth: float = 0.0

    @property
    def label(self) -> str:
        base = "+".join(self.views)
        return base if self.azimuth == 0 else f"{base}@{self.azimuth:+g}"


def parse_view_set(text: str) -> ViewSet:
    """``"front"``, ``"front+wrist"`` or ``"front@+30"`` (azimuth offset in degrees)."""
    m = _VIEW_SET.match(text.strip())
    if not m:
        raise MvbenchError(
            f"bad view set {text!r}: use VIEW, VIEW+VIEW or VIEW@+DEG (e.g. front, front+wrist, front@+30)"
        )
    views = tuple(v for v in m["views"].split("+") if v)
    if not views:
        raise MvbenchError(f"bad view set {text!r}: name at least one view (e.g. front, front+wrist, front@+30)")
    if len(set(views)) != len(views):
        raise MvbenchError(f"view set {text!r} names a view twice")
    azimuth = float(m["az"] or 0.0)
    if abs(azimuth) > 360:  # the eval env would refuse it only after the policy is trained
        raise MvbenchError(f"view set {text!r}: azimuth offset {azimuth:+g} deg is beyond a full turn; use -360..+360")
    return ViewSet(views, azimuth)


def parse_view_sets(text: str | Sequence[str]) -> list[ViewSet]:
    items = [t for t in (text.split(",") if isinstance(text, str) else text) if str(t).strip()]
    if not items:
        raise MvbenchError("no views given")
    return [parse_view_set(t) for t in items]


def eval_seeds(run_seed: int, episodes: int, split: str = "test") -> list[int]:
    """The env seeds of run ``run_seed``'s ``episodes`` evaluation episodes on ``split`` (:data:`SPLITS`)."""
    if split not in SPLITS:
        raise unknown("split", split, SPLITS)
    return [SPLITS[split] + 1000 * run_seed + i for i in range(episodes)]


def make_eval_env(env_id: str, vs: ViewSet, jitter: str, width: int = 64, quality: str = "fast",
                  scene: str = "fixed") -> gym.Env:  # fmt: skip
    j = parse_jitter(jitter).shifted(vs.azimuth)
    return gym.make(env_id, views=list(vs.views), jitter={v: j for v in vs.views}, width=width, height=width,
                    quality=quality, render_threads=1, scene=scene)  # fmt: skip


def view_shift(env_id: str, train: Sequence[ViewSet], evaluated: ViewSet, width: int = 64) -> float:
    """Angular distance (degrees) between the eval view set and the nearest train set's cameras,
    mean over matching slots, at the nominal pose (the start of seed 0's episode, no jitter). Remembered
    per process: it makes an env per view set, which costs more than it computes."""
    return _view_shift(env_id, tuple(train), evaluated, width)


@functools.lru_cache(maxsize=256)
def _view_shift(env_id: str, train: tuple[ViewSet, ...], evaluated: ViewSet, width: int) -> float:
    poses = {}
    for vs in [*train, evaluated]:
        env = gym.make(env_id, views=list(vs.views), width=width, height=width,
                       jitter={v: parse_jitter("none").shifted(vs.azimuth) for v in vs.views})  # fmt: skip
        env.reset(seed=0)
        p = env.unwrapped.camera_poses()
        poses[vs] = [p[v].extrinsics() for v in vs.views]
        env.close()
    return min(float(np.mean([angular_distance(a, b) for a, b in zip(poses[t], poses[evaluated], strict=True)]))
               for t in train)  # fmt: skip


EPISODE_BATCH = 10
"""Episodes of a cell run side by side, one env each: every step encodes all their frames in one encoder
forward and asks the policy for all their actions at once. Part of the harness: which episodes share a
batch can move a number (float sums in a batched forward), so changing it needs a HARNESS_VERSION bump."""


def run_episodes(envs: gym.Env | Sequence[gym.Env] | EnvGroup, vs: ViewSet, encoder: FrozenEncoder, policy: Policy,
                 seeds: Sequence[int], prompts: Callable[[int, gym.Env], np.ndarray] | None = None,
                 on_episode: Callable[[dict], None] | None = None, condition: str = "none") -> list[dict]:  # fmt: skip
    """Run one episode per seed, ``len(envs)`` at a time in lockstep (a wave: the next starts when all of
    them have ended). ``envs`` stepped on the calling thread, or an :class:`EnvThreads` group stepped on
    its threads (the same episodes). ``prompts(seed, env)`` gives ``(T, Z)`` latent prompts (step t uses row
    ``min(t, T-1)``) for the latent-prompt protocol. Returns ``[{"seed", "success", "length"}, ...]`` in
    the order of ``seeds``, plus the task's ``episode_metrics`` at the episode's last step (navigation:
    collision, spl, ...); ``on_episode`` is called as each episode ends. ``condition`` appends the camera
    condition's numbers to the features (:mod:`mvbench.evaluation.conditioning`)."""
    group = envs if isinstance(envs, EnvGroup) else EnvGroup([envs] if isinstance(envs, gym.Env) else envs)
    out = []
    for start in range(0, len(seeds), len(group)):
        wave = [int(s) for s in seeds[start : start + len(group)]]
        out += _run_wave(group, vs, encoder, policy, wave, prompts, on_episode, condition)
    return out


def _reset(env: gym.Env, seed: int):
    return env.reset(seed=seed)


def _step(env: gym.Env, action: np.ndarray):
    return env.step(action)


def _run_wave(group: EnvGroup, vs: ViewSet, encoder: FrozenEncoder, policy: Policy, seeds: list[int],
              prompts, on_episode, condition: str = "none") -> list[dict]:  # fmt: skip
    """One wave of :func:`run_episodes`: episode i in ``group.envs[i]`` from ``seeds[i]``. The policy acts for
    every env on every call (a diffusion policy's action plan is shared); an ended episode's row keeps its
    last features and observation, and its actions are dropped."""
    n = len(seeds)
    envs = group.envs[:n]
    plan = [prompts(seed, env) if prompts is not None else None for seed, env in zip(seeds, envs)]
    obs, info = map(list, zip(*group.call(_reset, list(enumerate(seeds)))))
    policy.reset(n)
    success = [bool(i["success"]) for i in info]
    steps, live = [0] * n, list(range(n))
    results: list[dict | None] = [None] * n
    feats = None
    while live:
        with timed("encode"):
            fresh = encode_frames(encoder, {v: np.stack([obs[i]["pixels"][v] for i in live]) for v in vs.views},
                                  np.stack([info[i]["privileged_state"] for i in live]))  # fmt: skip
        if condition != "none":
            width = obs[live[0]]["pixels"][vs.views[0]].shape[1]
            cams = np.stack([camera_input(condition, info[i]["cameras"], vs.views, width) for i in live])
            fresh = np.concatenate([fresh, cams.astype(fresh.dtype)], axis=1)
        if feats is None:
            feats = np.zeros((n, fresh.shape[1]), dtype=fresh.dtype)
        feats[live] = fresh
        proprio = np.stack([o["state"] for o in obs])
        z = None if prompts is None else np.stack([p[min(t, len(p) - 1)] for p, t in zip(plan, steps)])
        with timed("act"):
            actions = policy.act(feats, proprio, z)
        still = []
        stepped = group.call(_step, [(i, actions[i]) for i in live])
        for i, (o, _, term, trunc, inf) in zip(live, stepped):
            obs[i], info[i] = o, inf
            steps[i] += 1
            success[i] = success[i] or bool(info[i]["success"])
            if term or trunc:
                spec = envs[i].unwrapped.task_spec
                extra = {k: _finite_or_none(info[i][spec.backend][k]) for k in spec.episode_metrics}
                results[i] = {"seed": seeds[i], "success": success[i], "length": steps[i], **extra}
                if on_episode is not None:
                    on_episode(results[i])
            else:
                still.append(i)
        live = still
    return results


def _finite_or_none(value) -> float | None:
    """An episode metric for a JSON row: None where it is undefined (no time to goal without reaching it)."""
    return None if value is None or not np.isfinite(float(value)) else float(value)
