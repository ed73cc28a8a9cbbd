"""Policy-free cross-view diagnostics of a frozen encoder: does a feature survive a change of camera?

    mvbench probe --encoder random-cnn --env MultiView-ButtonPress-v0 --views front,left,wrist
    mvbench probe --encoder vipila --checkpoint runs/vipila --json probe.json

    from mvbench.diagnostics.probe import ProbeConfig, run_probe, format_probe
    result = run_probe(ProbeConfig(encoder="pixels", views=["front", "left"]))
    print(format_probe(result))
    result["linear_probe"]["r2"]["front"]["left"]   # fit on front features, tested on left ones

It records ``episodes`` paired expert episodes (every view of every step; cached under
``cache_dir("probe", <hash of what was collected>)``), encodes a seeded subsample of ``frames``
frames one view at a time, and compares views A and B of the *same* states:

* ``cosine``: cos(f_A(s), f_B(s)), against a shuffled pairing f_A(s) vs f_B(s'), raw and centred
  (each view's mean feature subtracted first; raw cosine of non-negative features is near 1 for anything);
* ``linear_probe``: ridge regression from view A features of the train episodes to the privileged
  state, R² on view B features of the held-out episodes (A -> A is the in-view reference);
* ``retrieval``: each held-out view-A frame's nearest view-B frame (centred cosine): top-1 accuracy,
  and how often it lands within ±2 steps of the same episode;
* for a mobile robot's env (navigation), VANP's offline metric: the MSE of the robot's future positions
  3 s and 5 s ahead predicted from view A's features and the goal, tested on view B
  (:mod:`mvbench.diagnostics.future_positions`);
* for latent-action encoders, the cross-view latent cosine for every pair and, where the encoder can
  predict frames (ViPILA), the next-frame PSNR table of :mod:`mvbench.encoders.vipila_eval`.

Every matrix is a nested dict ``{A: {B: value}}``. The result is deterministic for a seed.
docs/probe.md says how to read the numbers.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from mvbench.cli_args import ENCODER_HELP, NAMES, option
from mvbench.data import dataset as ds
from mvbench.encoders.base import PRIVILEGED, FrozenEncoder, LatentActionEncoder
from mvbench.errors import MvbenchError
from mvbench.evaluation.features import check_finite
from mvbench.storage import file_lock

PROBE_SEED = 10_000_000
"""Probe episode i of seed s is reset with env seed ``PROBE_SEED + s + i``: never a demo's (seeds from
:data:`mvbench.data.demo_sets.DEMO_SEED`, which default checkpoints are pretrained on) nor an evaluation
episode's (:data:`mvbench.evaluation.closed_loop.EVAL_SEED`), so no probed frame is one the encoder was trained on."""
TEST_FRACTION = 0.3
"""Share of the episodes held out for the linear probe and retrieval (split by episode, seeded)."""
VAL_FOLDS = 5
"""Cross-validation folds (groups of train episodes) that choose the ridge strength (view A only)."""
RIDGE_GRID = tuple(10.0**e for e in np.arange(-4.0, 3.5, 0.5))
"""Ridge strengths tried, in units of the number of fitting frames (features are standardised)."""
LATENT_K = 8
"""Frames between o_t and o_t+k for latent actions."""
LATENT_N = 128
"""Transitions for the latent-action cosine (drawn from the subsampled frames that have a frame k later)."""
NEXT_FRAME_N = 16
"""Transitions for the next-frame PSNR table (DDIM sampling with the model's own step count is the slow
part: about 3 CPU-seconds per step for a 64px ViPILA, whatever the batch)."""
NEAR_STEPS = 2
"""Retrieval's soft score: the neighbour is within this many steps of the same episode."""
BATCH = 64


@dataclass
class ProbeConfig:
    """What ``mvbench probe`` measures; each field is one of its options (:mod:`mvbench.cli_args`)."""

    encoder: str = field(metadata=option(ENCODER_HELP))
    """Encoder id, ``module:Class`` or ``file.py:Class``."""
    checkpoint: str | None = field(default=None, metadata=option("encoder checkpoint dir (default as for evaluate)"))
    """Checkpoint directory (for encoders that must be pretrained)."""
    env: str = field(default="MultiView-ButtonPress-v0", metadata=option("env id (default %(default)s)"))
    views: list[str] | None = field(default=None, metadata=option(
        "comma-separated views (default: all of the env's)", parse=NAMES))  # fmt: skip
    """Views to compare (default: front, left, right, top, wrist); the encoder must encode each."""
    episodes: int = field(default=10, metadata=option("paired expert episodes (cached)"))
    """Paired expert episodes to record (at least 3: two train episodes to cross-validate, one held out)."""
    jitter: str = "none"
    init_seed: int | None = field(default=None, metadata=option(
        "seed of an encoder built without a checkpoint, e.g. random-cnn's initialisation (default: its own)"))  # fmt: skip
    """The ``seed`` of an encoder built without a checkpoint (as ``mvbench evaluate --init-seed``), so that the
    probe sees the same initialisation as a table's run of that seed; None: the class's default."""
    seed: int = 0
    """Seeds the collection (episode i is reset with env seed ``PROBE_SEED + seed + i``), the frame
    subsample and the split."""
    frames: int = field(default=400, metadata=option("frames subsampled for the metrics"))
    """Frames subsampled (seeded, without replacement) for the metrics."""
    out: str | None = field(default=None, metadata=option(
        "also write the results to this JSON file", flag="--json"))  # fmt: skip
    """Optional JSON file for the result (written atomically)."""
    device: str = field(default="cpu", metadata=option(
        "where the frozen encoder runs: cpu, cuda or auto (default %(default)s)"))  # fmt: skip
    """The frozen encoder's device (the ridge probes and retrieval run on the CPU); recorded in the result."""


# ---------------------------------------------------------------------------- validation
def _validate(cfg: ProbeConfig) -> list[str]:
    """Check ids and sizes before any work is done; the views to probe."""
    from mvbench.envs.registry import check_views, get_task
    from mvbench.sim.jitter import parse_jitter

    table = get_task(cfg.env).views  # unknown ids: one clear error
    views = cfg.views if cfg.views is not None else list(table)  # default: all of the env's views
    views = [v.strip() for v in views.split(",") if v.strip()] if isinstance(views, str) else list(views)
    if not views:
        raise MvbenchError(f"probe needs at least one view; valid choices: {', '.join(table)}")
    check_views(cfg.env, views)
    if len(set(views)) != len(views):
        raise MvbenchError(f"views must be unique, got {','.join(views)}")
    if cfg.episodes < 3:
        raise MvbenchError(
            f"--episodes must be at least 3 (two train episodes to cross-validate the probe, one held out), got {cfg.episodes}"
        )
    if cfg.frames < 10:
        raise MvbenchError(f"--frames must be at least 10, got {cfg.frames}")
    parse_jitter(cfg.jitter)
    if cfg.init_seed is not None:
        from mvbench.evaluation.frozen import check_init_seed, encoder_class

        check_init_seed(cfg.encoder, encoder_class(cfg.encoder), cfg.checkpoint, cfg.init_seed)
    from mvbench.train.pretrain import resolve_device

    resolve_device(cfg.device)  # an unknown device, or cuda without a GPU: one line
    return views


def _collect(cfg: ProbeConfig, views: list[str], image_size: int, progress: bool) -> list[ds.Episode]:
    """The first ``cfg.episodes`` paired episodes of the cached collection (recorded or resumed as needed)."""
    from mvbench.data.collect import CollectConfig, collect
    from mvbench.storage import cache_dir, stable_hash
    from mvbench.versions import HARNESS_VERSION

    cc = CollectConfig(
        env=cfg.env,
        episodes=cfg.episodes,
        views=list(views),
        jitter=cfg.jitter,
        seed=PROBE_SEED + cfg.seed,
        width=image_size,
        height=image_size,
        mode="paired",
    )
    cc.out = str(cache_dir("probe", stable_hash({**cc.identity(), "harness_version": HARNESS_VERSION})))
    # the cache is shared: one collector at a time, as features.demo_set does; a second probe of the
    # same collection waits, then finds the episodes finished and only reads them
    with file_lock(Path(cc.out).with_suffix(".lock")):
        root = collect(cc, progress=progress)
        return [ds.read_episode(ds.episode_path(root, i)) for i in range(cfg.episodes)]


# ---------------------------------------------------------------------------- features
@torch.no_grad()
def _encode(
    enc: FrozenEncoder, episodes: list[ds.Episode], idx: np.ndarray, views: list[str], progress: bool
) -> tuple[dict[str, np.ndarray], bool]:
    """Features ``{view: (N, D)}`` of frames ``idx`` ((episode, t) rows), encoding one view at a time
    (so f_A(s) never sees view B); and whether they are the fused features (no per-view ones)."""
    priv = np.stack([episodes[e].privileged[t] for e, t in idx])
    feats: dict[str, list[np.ndarray]] = {v: [] for v in views}
    used_fused = False
    chunks = [(v, s) for v in views for s in range(0, len(idx), BATCH)]
    for v, s in tqdm(chunks, desc=f"encode {enc.id}", unit="batch", disable=not progress):
        rows = idx[s : s + BATCH]
        images = np.stack([episodes[e].images[v][t] for e, t in rows])
        out = enc.encode({v: images, PRIVILEGED: priv[s : s + BATCH]})
        if v in out.per_view:
            f = out.per_view[v]
        elif not out.per_view:
            f, used_fused = out.fused, True
        else:
            raise MvbenchError(f"encoder {enc.id!r} returned per-view features without view {v!r}")
        if f.ndim != 2 or f.shape[0] != len(rows):
            raise MvbenchError(
                f"encoder {enc.id!r} returned features of shape {tuple(f.shape)} for {len(rows)} {v!r} frames"
            )
        feats[v].append(check_finite(f, enc, f"features for view {v!r}").astype(np.float64, copy=False))
    return {v: np.concatenate(f) for v, f in feats.items()}, used_fused


# ---------------------------------------------------------------------------- metrics
def _one_blas_thread():
    """One BLAS thread while the metrics run: their matrices are small (a few hundred frames), so more
    threads gain nothing, and on a busy 2-core machine OpenBLAS threads spin-wait for a core (one SVD
    of 230 x 768, median: 639 ms with two threads, 93 ms with one, the other core
    busy; docs/evidence/timing-blas-threads.json, ``scripts/measure_timings.py blas-threads --busy``).
    A context: restored afterwards.
    Needs threadpoolctl (installed with scikit-learn); without it, BLAS keeps its own setting."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        return contextlib.nullcontext()
    return threadpool_limits(1, user_api="blas")


def _unit(x: np.ndarray) -> np.ndarray:
    return x / np.maximum(np.linalg.norm(x, axis=1, keepdims=True), 1e-12)


def _mean_cos(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.mean(np.sum(_unit(a) * _unit(b), axis=1)))


def cosine_matrices(feats: dict[str, np.ndarray], rng: np.random.Generator) -> dict[str, dict]:
    """Mean cosine of view A vs view B features of the same frames, and of a shuffled pairing
    (frame i of A with frame perm(i) of B, perm without fixed points), raw and centred."""
    views = list(feats)
    n = len(next(iter(feats.values())))
    order = rng.permutation(n)
    shuffled = np.empty(n, dtype=int)
    shuffled[order] = np.roll(order, 1)  # i -> the next frame in a random cycle: never itself
    centred = {v: f - f.mean(axis=0) for v, f in feats.items()}
    out: dict[str, dict] = {
        k: {a: {} for a in views} for k in ("raw", "raw_mismatched", "centred", "centred_mismatched")
    }
    for a in views:
        for b in views:
            out["raw"][a][b] = _mean_cos(feats[a], feats[b])
            out["raw_mismatched"][a][b] = _mean_cos(feats[a], feats[b][shuffled])
            out["centred"][a][b] = _mean_cos(centred[a], centred[b])
            out["centred_mismatched"][a][b] = _mean_cos(centred[a], centred[b][shuffled])
    return out


class Ridge:
    """Closed-form ridge regression on standardised features (one SVD serves every strength).

    Each feature is centred and divided by its std, with the std raised to at least a tenth of
    the features' mean std: near-constant features (background pixels, dead ReLUs) would otherwise be
    blown up and dominate any frame in which they do change.
    """

    SD_FLOOR = 0.1

    def __init__(self, x: np.ndarray, y: np.ndarray):
        self.mu = x.mean(axis=0)
        sd = x.std(axis=0)
        self.sd = np.maximum(sd, max(self.SD_FLOOR * float(sd.mean()), 1e-8))
        self.y_mu = y.mean(axis=0)
        self.n = len(x)
        u, self.s, vt = np.linalg.svd((x - self.mu) / self.sd, full_matrices=False)
        self._v, self._uty = vt.T, u.T @ (y - self.y_mu)
        self.w = None

    def set_alpha(self, alpha: float) -> Ridge:
        """Use strength ``alpha * n`` (n = fitting frames)."""
        shrink = self.s / (self.s**2 + alpha * self.n)
        self.w = self._v @ (shrink[:, None] * self._uty)
        return self

    def predict(self, x: np.ndarray) -> np.ndarray:
        return ((x - self.mu) / self.sd) @ self.w + self.y_mu


def r2_score(y: np.ndarray, pred: np.ndarray) -> float:
    """R² of each dimension weighted by its variance in ``y`` (scikit-learn's ``variance_weighted``):
    1 - sum of squared errors / total sum of squares, over the dimensions that vary in ``y`` (one that
    is constant there, e.g. a goal position within one held-out episode, has weight 0)."""
    ss_tot = np.sum((y - y.mean(axis=0)) ** 2, axis=0)
    keep = ss_tot > 1e-12 * max(float(ss_tot.max()), 1e-300)
    if not keep.any():
        return float("nan")
    return 1.0 - float(np.sum((y - pred)[:, keep] ** 2)) / float(ss_tot[keep].sum())


def linear_probe(
    feats: dict[str, np.ndarray],
    y: np.ndarray,
    episode: np.ndarray,
    train: np.ndarray,
    test: np.ndarray,
    folds: int = VAL_FOLDS,
) -> dict[str, Any]:
    """Ridge from view A features of the ``train`` frames to ``y``; R² on view B features of the
    ``test`` frames. The strength is chosen by cross-validation over the train episodes (``folds``
    groups of whole episodes, view A only), then the probe is refit on every train frame. It is one
    fixed function of A's features (A's standardisation and weights), as a policy trained on A
    would be when shown B."""
    train_eps = np.unique(episode[train])
    groups = np.array_split(train_eps, min(folds, len(train_eps)))
    r2: dict[str, dict[str, float]] = {}
    alphas: dict[str, float] = {}
    for a, fa in feats.items():
        scores = np.zeros(len(RIDGE_GRID))
        for g in groups:
            val = train & np.isin(episode, g)
            r = Ridge(fa[train & ~val], y[train & ~val])
            scores += [r2_score(y[val], r.set_alpha(al).predict(fa[val])) for al in RIDGE_GRID]
        alphas[a] = float(RIDGE_GRID[int(np.argmax(scores))])
        probe = Ridge(fa[train], y[train]).set_alpha(alphas[a])
        r2[a] = {b: r2_score(y[test], probe.predict(fb[test])) for b, fb in feats.items()}
    return {"r2": r2, "alpha": alphas, "folds": len(groups)}


def retrieval(feats: dict[str, np.ndarray], idx: np.ndarray, near: int = NEAR_STEPS) -> dict[str, Any]:
    """For each frame's view-A feature, its nearest view-B feature among the same frames (cosine,
    each view centred on its mean over these frames): top-1 accuracy, and the share within ``near``
    steps of the same episode."""
    n = len(idx)
    unit = {v: _unit(f - f.mean(axis=0)) for v, f in feats.items()}
    top1: dict[str, dict[str, float]] = {}
    close: dict[str, dict[str, float]] = {}
    for a in feats:
        top1[a], close[a] = {}, {}
        for b in feats:
            nn_ = np.argmax(unit[a] @ unit[b].T, axis=1)
            top1[a][b] = float(np.mean(nn_ == np.arange(n)))
            same_ep = idx[nn_, 0] == idx[:, 0]
            close[a][b] = float(np.mean(same_ep & (np.abs(idx[nn_, 1] - idx[:, 1]) <= near)))
    return {"top1": top1, f"within_{near}": close, "chance": 1.0 / n, "n": n}


class _Latents:
    """Precomputed latents ``{view: z}`` seen as an (ego = A, exo = B) model, so that
    :func:`mvbench.encoders.vipila_eval.cross_view_cosine` scores any pair of views without
    recomputing them."""

    def __init__(self, z: dict[str, torch.Tensor], a: str, b: str):
        self.z, self.ego, self.exo = z, a, b

    def eval(self) -> _Latents:
        return self

    def latent_action(self, o_t, o_tk, view: str) -> torch.Tensor:
        return self.z[view]


def _demo_data(episodes: list[ds.Episode]):
    from mvbench.data.demos import DemoData

    return DemoData(Path("."), episodes, {})


@torch.no_grad()
def latent_action_metrics(
    enc: LatentActionEncoder,
    episodes: list[ds.Episode],
    idx: np.ndarray,
    views: list[str],
    n: int,
    rng: np.random.Generator,
    progress: bool,
) -> dict[str, Any]:
    """Cross-view cosine of z from view A's (t, t+k) vs view B's (t, t+k) for every pair of views, over
    ``n`` of the frames ``idx`` that have a frame k steps later (the same transitions for every view, in
    random order: vipila_eval's shuffled baseline pairs each with the one before), and centred versions."""
    from mvbench.encoders.vipila_eval import cross_view_cosine

    rows = np.array([(e, t) for e, t in idx if t + LATENT_K < len(episodes[e])])
    rows = rows[rng.permutation(len(rows))[:n]] if len(rows) else rows
    if len(rows) < 2:
        raise MvbenchError(f"latent-action probe: fewer than 2 frames with a frame {LATENT_K} steps later")
    z = {}
    for v in tqdm(views, desc=f"latent actions {enc.id}", unit="view", disable=not progress):
        o_t = np.stack([episodes[e].images[v][t] for e, t in rows])
        o_tk = np.stack([episodes[e].images[v][t + LATENT_K] for e, t in rows])
        z[v] = torch.cat(
            [enc.latent_action(o_t[s : s + BATCH], o_tk[s : s + BATCH], v) for s in range(0, len(rows), BATCH)]
        )
        check_finite(z[v], enc, f"latent actions for view {v!r}")
    keys = ("cosine", "cosine_mismatched", "cosine_centred", "cosine_centred_mismatched")
    out: dict[str, Any] = {k: {a: {} for a in views} for k in keys}
    for a in views:
        for b in views:
            cos = cross_view_cosine(_Latents(z, a, b), dict.fromkeys(("ego_t", "ego_tk", "exo_t", "exo_tk")))
            for k in keys:
                out[k][a][b] = cos[k]
    out.update(k=LATENT_K, n=len(rows))
    return out


def next_frame(enc, episodes: list[ds.Episode], views: list[str], seed: int) -> dict[str, Any] | None:
    """ViPILA's Table 2 (next-frame PSNR / MSE across its ego and exo views) on a few transitions."""
    from mvbench.encoders.vipila_eval import heldout_transitions, next_frame_table

    ego, exo = getattr(enc, "ego", None), getattr(enc, "exo", None)
    if ego not in views or exo not in views:
        return {"skipped": f"needs the encoder's ego and exo views ({ego}, {exo}) among the probed views"}
    trans = heldout_transitions(_demo_data(episodes), ego, exo, n=NEXT_FRAME_N, k=LATENT_K, seed=seed)
    table = next_frame_table(enc, trans, seed=seed)
    return {"ego": ego, "exo": exo, "k": LATENT_K, "n": NEXT_FRAME_N, "table": table}


def summarise(m: dict[str, dict[str, float]]) -> dict[str, float | None]:
    """Mean of the diagonal (A = B) and median over the ordered pairs A != B (robust to the huge
    negative R² of a probe shown an unfamiliar view)."""
    same = [m[a][a] for a in m]
    cross = [m[a][b] for a in m for b in m[a] if a != b]
    return {"same_view": float(np.mean(same)), "cross_view": float(np.median(cross)) if cross else None}


# ---------------------------------------------------------------------------- the probe
def _split(n_episodes: int, rng: np.random.Generator) -> tuple[list[int], list[int]]:
    """Held-out and train episodes (seeded; at least one held out)."""
    perm = [int(i) for i in rng.permutation(n_episodes)]
    n_test = max(1, round(TEST_FRACTION * n_episodes))
    return sorted(perm[:n_test]), sorted(perm[n_test:])


def run_probe(cfg: ProbeConfig, progress: bool = True) -> dict[str, Any]:
    """Measure ``cfg``'s cross-view diagnostics; the result (JSON-serialisable), also written to ``cfg.out``."""
    from mvbench.evaluation.frozen import load_frozen
    from mvbench.evaluation.results import provenance
    from mvbench.storage import write_atomic

    start = time.perf_counter()
    views = _validate(cfg)
    from mvbench.envs.registry import get_task
    from mvbench.train.pretrain import resolve_device

    enc = load_frozen(cfg.encoder, cfg.checkpoint, views=views, task=get_task(cfg.env),
                      init_seed=cfg.init_seed).to(resolve_device(cfg.device))  # fmt: skip
    episodes = _collect(cfg, views, enc.image_size, progress)

    rng = np.random.default_rng(cfg.seed)
    test_eps, train_eps = _split(len(episodes), rng)
    pool = np.concatenate(
        [np.stack([np.full(len(ep), e), np.arange(len(ep))], axis=1) for e, ep in enumerate(episodes)]
    )
    idx = pool[np.sort(rng.choice(len(pool), size=min(cfg.frames, len(pool)), replace=False))]
    is_test = np.isin(idx[:, 0], test_eps)
    train = ~is_test
    if is_test.sum() < 2 or len(np.unique(idx[train, 0])) < 2:
        raise MvbenchError(
            f"the {len(idx)}-frame subsample has {int(is_test.sum())} held-out frames and "
            f"{len(np.unique(idx[train, 0]))} train episodes; raise --frames or --episodes"
        )

    feats, used_fused = _encode(enc, episodes, idx, views, progress)
    privileged = np.stack([episodes[e].privileged[t] for e, t in idx])
    dims = np.flatnonzero(privileged.std(axis=0) > 1e-9)  # Meta-World pads some dimensions with zeros
    with _one_blas_thread():
        cos = cosine_matrices(feats, np.random.default_rng([cfg.seed, 1]))
        probe = linear_probe(feats, privileged[:, dims], idx[:, 0], train, is_test)
        retr = retrieval({v: f[is_test] for v, f in feats.items()}, idx[is_test])
    probe["target_dims"] = [int(d) for d in dims]

    summary = {
        "centred_cosine": summarise(cos["centred"]),
        "centred_cosine_mismatched": summarise(cos["centred_mismatched"]),
        "probe_r2": summarise(probe["r2"]),
        "retrieval_top1": summarise(retr["top1"]),
        "retrieval_within_2": summarise(retr[f"within_{NEAR_STEPS}"]),
    }
    future = None
    spec = get_task(cfg.env)
    if spec.planar_pose:  # a mobile robot: VANP's offline metric, future positions at 3 s and 5 s
        from mvbench.diagnostics.future_positions import future_position_probe

        with _one_blas_thread():
            future = future_position_probe(feats, episodes, idx, train, is_test, spec.control_hz)
        for horizon, m in future.get("mse", {}).items():
            summary[f"future_mse_{horizon}"] = summarise(m)
    latent = nxt = None
    if isinstance(enc, LatentActionEncoder):
        latent = latent_action_metrics(
            enc, episodes, idx, views, LATENT_N, np.random.default_rng([cfg.seed, 2]), progress
        )
        summary["latent_centred_cosine"] = summarise(latent["cosine_centred"])
        if hasattr(enc, "predict"):
            nxt = next_frame(enc, episodes, views, cfg.seed)

    result = {
        "config": dataclasses.asdict(cfg),
        "encoder": enc.id,
        "weights_hash": getattr(enc, "weights_hash", None),
        "env": cfg.env,
        "views": views,
        "features": "fused" if used_fused else "per_view",
        "features_note": (
            "the encoder has no per-view features: its fused features are used for every view"
            if used_fused
            else "each view encoded on its own"
        ),
        "feature_dim": int(next(iter(feats.values())).shape[1]),
        "image_size": enc.image_size,
        "n_frames": len(idx),
        "n_train_frames": int(train.sum()),
        "n_test_frames": int(is_test.sum()),
        "split": {"test": test_eps, "train": train_eps},
        "summary": summary,
        "cosine": cos,
        "linear_probe": probe,
        "retrieval": retr,
        "latent_action": latent,
        "next_frame": nxt,
        "future_positions": future,
        "provenance": provenance(),
        "wall_s": round(time.perf_counter() - start, 2),
    }
    if cfg.out:
        write_atomic(cfg.out, json.dumps(result, indent=2))
    return result


# ---------------------------------------------------------------------------- printing
def _fmt(x: Any) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return f"{x:.3f}" if abs(x) < 1000 else f"{x:.3g}"


def format_matrix(title: str, m: dict[str, dict[str, float]]) -> str:
    """``m[A][B]`` as a table: rows A, columns B."""
    rows, cols = list(m), list(next(iter(m.values())))
    width = max(7, *(len(c) for c in cols + rows))
    lines = [title, " " * width + " " + " ".join(f"{c:>{width}}" for c in cols)]
    for a in rows:
        lines.append(f"{a:<{width}} " + " ".join(f"{_fmt(m[a][b]):>{width}}" for b in cols))
    return "\n".join(lines)


def format_probe(result: dict[str, Any]) -> str:
    """Readable tables of a :func:`run_probe` result."""
    r = result
    out = [
        f"probe: encoder {r['encoder']} (weights {str(r['weights_hash'])[:12]}), env {r['env']}, "
        f"views {','.join(r['views'])}, {r['n_frames']} frames ({r['n_test_frames']} held out), "
        f"features {r['feature_dim']}-d, {r['wall_s']} s",
    ]
    if r["features"] == "fused":
        out.append(f"note: {r['features_note']}")
    out += ["", f"{'summary':<28} {'same view':>10} {'cross-view':>10}   (mean of A=B; median over A!=B)"]
    out += [f"{name:<28} {_fmt(v['same_view']):>10} {_fmt(v['cross_view']):>10}" for name, v in r["summary"].items()]
    c = r["cosine"]
    out += [
        "",
        format_matrix("centred cosine, same state (rows A, columns B; A=B is 1)", c["centred"]),
        "",
        format_matrix("centred cosine, shuffled states (baseline)", c["centred_mismatched"]),
        "",
        format_matrix("raw cosine, same state", c["raw"]),
        "",
        format_matrix("raw cosine, shuffled states (baseline)", c["raw_mismatched"]),
        "",
        format_matrix(
            f"linear probe R² of the privileged state ({len(r['linear_probe']['target_dims'])} dims): "
            "fit on A (train episodes), tested on B (held-out episodes)",
            r["linear_probe"]["r2"],
        ),
    ]
    rt = r["retrieval"]
    near = next(k for k in rt if k.startswith("within_"))
    out += [
        "",
        format_matrix(
            f"retrieval top-1, A -> B among {rt['n']} held-out frames (chance {rt['chance']:.3f})", rt["top1"]
        ),
        "",
        format_matrix(f"retrieval within ±{near.split('_')[1]} steps of the same episode", rt[near]),
    ]
    fp = r.get("future_positions")
    if fp and "mse" in fp:
        for horizon, m in fp["mse"].items():
            out += ["", format_matrix(f"future position MSE (m²) {horizon} ahead, features of A + goal, fit on A, tested on "
                                      f"B; goal and velocity alone: {fp['goal_only'][horizon]:.3f}", m)]  # fmt: skip
    la = r.get("latent_action")
    if la:
        out += [
            "",
            format_matrix(
                f"latent-action cosine z_A vs z_B, same (t, t+{la['k']}), {la['n']} transitions", la["cosine"]
            ),
            "",
            format_matrix("latent-action cosine, shuffled transitions (baseline)", la["cosine_mismatched"]),
            "",
            format_matrix("latent-action centred cosine, same transition", la["cosine_centred"]),
        ]
    nf = r.get("next_frame")
    if nf and "table" in nf:
        out += ["", f"next-frame prediction (ego {nf['ego']}, exo {nf['exo']}, k = {nf['k']}, {nf['n']} transitions)"]
        out += [f"  {name:<20} PSNR {v['psnr']:6.2f} dB   MSE {v['mse']:.5f}" for name, v in nf["table"].items()]
    elif nf:
        out += ["", f"next-frame prediction skipped: {nf['skipped']}"]
    return "\n".join(out)
