"""Default checkpoints: what ``mvbench evaluate --encoder vipila`` uses when no ``--checkpoint`` is given.

A pretrainable encoder without a checkpoint is pretrained once, with its CPU defaults
(``mvbench pretrain``'s), on :data:`PRETRAIN_DEMOS` paired expert episodes of the evaluated env
seen from the task's ``pretrain_views`` (manipulation: :data:`PRETRAIN_VIEWS`; navigation: ``ego``) with ``small``
jitter (an encoder class may name other demos, views and jitter: :func:`pretrain_data`), and cached under
``cache_dir("checkpoints")``, keyed by the encoder's defaults and code version and the harness
version (so a code change that bumps either pretrains afresh), and by its budget where one is given
(``steps``, a sweep's ``pretrain_steps``; none given keeps the key it had before budgets were a
choice). It trains on :data:`PRETRAIN_THREADS` torch threads whatever the machine's cores, because
the weights depend on the thread count (ViPILA after 4 steps: 1 and 2 threads give different
weights), so an unpinned default checkpoint differed between a 2-core laptop and a 16-core
workstation under one cache key. Two, not one: on the idle 2-core machine two threads pretrain faster
(ViPILA's 10 steps 18.5 s against 21.0 s, start-up included; the quick preset's 300 steps 199 s against
356 s), with the same weights run to run (docs/evidence/timing-pretrain-threads.json, docs/sweeps.md for
busy machines).
The exact equivalent commands are::

    mvbench collect --env ENV --views front,wrist --jitter small --episodes 20 --out DATA
    mvbench pretrain --encoder ID --dataset DATA --seed 0 --threads 2 --out CKPT

Multi-task (R3M's and VC-1's setting: pretrain once, evaluate on every task): given several envs instead of one,
the checkpoint is pretrained on the union of each env's default demos, in the order given (``mvbench pretrain
--dataset A,B,...``), and cached under one name for them all; a sweep's ``pretrain_on: all`` uses it.

(A pinned thread count also gives the same weights on every machine only as far as its CPU's float kernels
agree; a CPU with other vector instructions may still round differently.)

Nothing is downloaded. Pretraining is resumable like ``mvbench pretrain`` itself.
"""

from __future__ import annotations

import inspect
from collections.abc import Sequence
from pathlib import Path

# versions.HARNESS_VERSION is read when used (tests change it)
from mvbench import checks, versions
from mvbench.encoders.registry import encoder_class
from mvbench.envs.registry import get_task
from mvbench.errors import MvbenchError, unknown
from mvbench.host import dispatch_key
from mvbench.storage import cache_dir, file_lock, stable_hash
from mvbench.timing import timed
from mvbench.versions import code_version

PRETRAIN_DEMOS = 20
PRETRAIN_VIEWS = ("front", "wrist")  # the manipulation tasks' pretrain_views (TaskSpec's default)
PRETRAIN_JITTER = "small"
PRETRAIN_THREADS = 2


def needs_checkpoint(encoder: str) -> bool:
    from mvbench.encoders.base import Pretrainable

    return issubclass(encoder_class(encoder), Pretrainable)


def pretrain_data(encoder: str, env: str) -> tuple[int, list[str], str]:
    """(demos, views, jitter) a default checkpoint of ``encoder`` for ``env`` is pretrained on.

    :data:`PRETRAIN_DEMOS` paired demos from the task's ``pretrain_views`` (or the encoder class's own
    ``pretrain_views``) under :data:`PRETRAIN_JITTER`, unless the encoder class says otherwise with a classmethod ``default_pretrain_data(task)`` returning
    ``{"demos": int, "views": [...], "jitter": str}`` (``supervised-state``: every orbit view, large jitter)."""
    cls, task = encoder_class(encoder), get_task(env)
    own = getattr(cls, "default_pretrain_data", None)
    if own is None:  # an encoder may name its views alone (``pretrain_views``: mv-mae-front-left-right)
        return PRETRAIN_DEMOS, list(getattr(cls, "pretrain_views", None) or task.pretrain_views), PRETRAIN_JITTER
    spec = own(task)
    return int(spec["demos"]), list(spec["views"]), str(spec["jitter"])


def pretrain_envs(encoder: str, env: str | Sequence[str]) -> list[str]:
    """The envs whose default demos ``encoder``'s checkpoint pretrains on: ``[env]``, or several (multi-task),
    checked: each registered, none repeated, and the encoder able to pretrain on several."""
    from mvbench.envs.registry import TASKS

    envs = [env] if isinstance(env, str) else list(env)
    if not envs:
        raise MvbenchError("no env to pretrain on")
    for e in envs:
        if e not in TASKS:
            raise unknown("env id", e, TASKS)
    if len(set(envs)) < len(envs):
        raise MvbenchError(f"pretraining envs repeat one in {','.join(envs)}; give each once")
    cls = encoder_class(encoder)
    if len(envs) > 1 and not getattr(cls, "multi_task", True):
        raise MvbenchError(f"encoder {encoder!r} pretrains on one task's demos (its {cls.multi_task_note})")
    return envs


def weights_source(encoder: str) -> str:
    """The encoder whose checkpoints ``encoder`` reads: its class's ``weights_of`` (``supervised-state-head``:
    ``supervised-state``), else itself."""
    return getattr(encoder_class(encoder), "weights_of", None) or encoder


def checkpoint_path(encoder: str, env: str | Sequence[str], width: int = 64, quality: str = "fast", seed: int = 0,
                    steps: int | None = None) -> Path:  # fmt: skip
    """Where :func:`default_checkpoint` caches this checkpoint (nothing is rendered or pretrained).

    Its name ends in a hash of everything that fixes the weights: the encoder's settings and code version, the
    pretraining data (by its demo set's name, itself a hash of the set's config: never a path, so moving
    ``$MVBENCH_CACHE`` keeps every key), seed and threads, and the harness version. Seed 0 and the default budget keep the name
    they had before seeds and budgets were a choice; another seed adds ``-s<seed>``, a budget ``-n<steps>``."""
    from mvbench.data.demo_sets import demo_set_paths

    encoder = weights_source(encoder)
    cls = encoder_class(encoder)
    envs = pretrain_envs(encoder, env)
    names = []
    for e in envs:
        demos, views, jitter = pretrain_data(encoder, e)
        names.append(demo_set_paths(e, demos, views, jitter, width, quality)[1].name)
    init = {k: repr(v.default) for k, v in inspect.signature(cls.__init__).parameters.items() if k != "self"}
    key = {"encoder": cls.id, "defaults": cls.defaults, "init": init, "data": names[0] if len(names) == 1 else names,
           "seed": seed,
           "threads": PRETRAIN_THREADS, "dispatch": dispatch_key(), "encoder_version": code_version(cls),
           "harness_version": versions.HARNESS_VERSION}  # fmt: skip
    if steps is not None:
        key["steps"] = steps
    suffix = ("" if seed == 0 else f"-s{seed}") + ("" if steps is None else f"-n{steps}")
    what = envs[0] if len(envs) == 1 else f"multitask{len(envs)}"
    return cache_dir("checkpoints") / f"{cls.id}-{what}-{stable_hash(key, 10)}{suffix}"


def default_checkpoint(encoder: str, env: str | Sequence[str], width: int = 64, quality: str = "fast",
                       progress: bool = True, seed: int = 0, steps: int | None = None) -> Path:  # fmt: skip
    """The cached default checkpoint of ``encoder`` for ``env`` pretrained with ``seed`` (now, if missing).

    The pretraining seed is the unit of replication (``mvbench evaluate --pretrain-seeds``): the demos
    are the same for every seed, the initial weights and the batches drawn are not. ``steps`` is the
    pretraining budget (None: the encoder's CPU default); another budget is another checkpoint, cached
    under its own key (:func:`checkpoint_path`). Several envs: one checkpoint pretrained on all their demos."""
    checks.seed("--pretrain-seeds", seed)
    if steps is not None:
        checks.positive_int("pretrain steps", steps)
    encoder = weights_source(encoder)  # supervised-state-head reads supervised-state's checkpoints
    from mvbench.data.demo_sets import demo_set
    from mvbench.train.pretrain import PretrainConfig, pretrain

    envs = pretrain_envs(encoder, env)
    data = []
    for e in envs:
        demos, views, jitter = pretrain_data(encoder, e)
        with timed("demos"):
            data.append(str(demo_set(e, demos, views, jitter, width, quality, progress)))
    out = checkpoint_path(encoder, envs, width, quality, seed, steps)
    with file_lock(out.with_suffix(".lock")):
        if progress and not (out / "config.json").exists():
            budget = "" if steps is None else f", {steps} steps"
            print(f"mvbench: no --checkpoint for {encoder!r}: pretraining one (seed {seed}{budget}) with its CPU "
                  f"defaults on {demos} paired demos {'each ' if len(envs) > 1 else ''}of {' and '.join(envs)} ({'+'.join(views)}, {jitter} jitter; "
                  f"cached in {out})")  # fmt: skip
        return pretrain(PretrainConfig(encoder=encoder, dataset=",".join(data), out=str(out), steps=steps, seed=seed,
                                       device="cpu", threads=PRETRAIN_THREADS),
                        progress=progress)  # fmt: skip
