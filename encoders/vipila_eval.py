"""ViPILA's evidence on held-out time-synchronised ego/exo frames (the paper's Figure 4 and Table 2).

    trans = heldout_transitions(demos, "wrist", "front", n=64, k=8, seed=0)
    cross_view_cosine(model, trans)    # cos(z_ego, z_exo) of the same transition, and a shuffled baseline
    next_frame_table(model, trans)     # PSNR / MSE for Ego->Ego, Exo->Ego, Exo->Exo, Ego->Exo

"A->B": the latent from view A's transition, view B's current frame, DDIM-predict view B's frame k
steps later; PSNR = 10 log10(1 / MSE) per image on [0, 1] pixels, averaged over images. Each table
also has a "copy o_t" row (predict no change), the floor a forward model has to beat.
"""

from __future__ import annotations

import numpy as np
import torch

TABLE2 = (("Ego→Ego", "ego", "ego"), ("Exo→Ego", "exo", "ego"), ("Exo→Exo", "exo", "exo"), ("Ego→Exo", "ego", "exo"))


def heldout_transitions(demos, ego: str, exo: str, n: int = 64, k: int = 8, seed: int = 0,
                        episodes: list[int] | None = None) -> dict[str, np.ndarray]:  # fmt: skip
    """``n`` random (t, t+k) transitions of the paired episodes (both views, same t): uint8 arrays."""
    rng = np.random.default_rng(seed)
    eps = [i for i in (episodes if episodes is not None else range(len(demos.episodes)))
           if ego in demos.episodes[i].images and exo in demos.episodes[i].images and len(demos.episodes[i]) > k]  # fmt: skip
    if not eps:
        raise ValueError(f"no paired episodes with views {ego!r} and {exo!r} longer than k = {k}")
    out: dict[str, list] = {"ego_t": [], "ego_tk": [], "exo_t": [], "exo_tk": []}
    for _ in range(n):
        ep = demos.episodes[eps[rng.integers(len(eps))]]
        t = int(rng.integers(0, len(ep) - k))
        for name, view in (("ego", ego), ("exo", exo)):
            out[f"{name}_t"].append(ep.images[view][t])
            out[f"{name}_tk"].append(ep.images[view][t + k])
    return {key: np.stack(v) for key, v in out.items()}


@torch.no_grad()
def latents(model, trans: dict[str, np.ndarray]) -> dict[str, torch.Tensor]:
    return {"ego": model.latent_action(trans["ego_t"], trans["ego_tk"], model.ego),
            "exo": model.latent_action(trans["exo_t"], trans["exo_tk"], model.exo)}  # fmt: skip


@torch.no_grad()
def cross_view_cosine(model, trans: dict[str, np.ndarray]) -> dict[str, float]:
    """Mean cosine of ego vs exo latents of the same transition, and of mismatched transitions (baseline).

    ``cosine`` is the paper's measure; ``cosine_centred`` first subtracts each view's mean latent over the
    transitions, so a latent that barely depends on its input (all z alike: cosine near 1) scores near 0.
    ``view_mean_cosine`` is the cosine between the two views' mean latents and ``offset_to_spread`` the
    norm of their difference over the latents' RMS distance to their view's mean: where the second
    is large, ``cosine`` measures mostly where each view's latents sit, not the transition.
    """
    model.eval()
    z = latents(model, trans)
    cos = torch.nn.functional.cosine_similarity(z["ego"], z["exo"], dim=1)
    shuffled = torch.nn.functional.cosine_similarity(z["ego"], z["exo"].roll(1, dims=0), dim=1)
    me, mx = z["ego"].mean(0), z["exo"].mean(0)
    ce, cx = z["ego"] - me, z["exo"] - mx  # without each view's mean latent
    centred = torch.nn.functional.cosine_similarity(ce, cx, dim=1)
    centred_mis = torch.nn.functional.cosine_similarity(ce, cx.roll(1, dims=0), dim=1)
    health = {f"{k}_{v}": x for v in ("ego", "exo") for k, x in latent_health(z[v]).items()}
    return {"cosine": float(cos.mean()), "cosine_std": float(cos.std()), "cosine_mismatched": float(shuffled.mean()),
            "cosine_centred": float(centred.mean()), "cosine_centred_mismatched": float(centred_mis.mean()),
            "view_mean_cosine": float(torch.nn.functional.cosine_similarity(me, mx, dim=0)),
            "offset_to_spread": float((me - mx).norm() / torch.cat([ce, cx]).norm(dim=1).pow(2).mean().sqrt()),
            **health, "n": len(cos)}  # fmt: skip


def latent_health(z: torch.Tensor) -> dict[str, float]:
    """How many directions one view's latents ``(N, D)`` use: the participation ratio of their covariance's
    eigenvalues, (sum l)^2 / sum l^2 (D for isotropic latents, 1 when they vary along one line; issue "Each
    paper's headline claim": 1.1 of 32 after the multi-task BatchNorm bug), and the share of the variance on
    the first principal component. A cosine between collapsed latents measures little."""
    c = torch.cov(z.double().T)
    lam = torch.linalg.eigvalsh(c).clamp(min=0.0)
    total = float(lam.sum())
    if total <= 0:
        return {"participation_ratio": 0.0, "top_pc_share": 1.0}
    return {"participation_ratio": total**2 / float((lam**2).sum()), "top_pc_share": float(lam.max()) / total}


def _psnr_mse(pred: torch.Tensor, target: torch.Tensor) -> dict[str, float]:
    mse = ((pred - target) ** 2).flatten(1).mean(dim=1).clamp(min=1e-10)
    return {"psnr": float((10 * torch.log10(1.0 / mse)).mean()), "mse": float(mse.mean())}


@torch.no_grad()
def next_frame_table(model, trans: dict[str, np.ndarray], steps: int | None = None, seed: int = 0,
                     batch: int = 32) -> dict[str, dict[str, float]]:  # fmt: skip
    """Table 2: next-frame PSNR / MSE for each (latent view, predicted view), plus the copy-o_t floor."""
    model.eval()
    z = latents(model, trans)
    table = {}
    for name, src, dst in TABLE2:
        g = torch.Generator().manual_seed(seed)
        preds = [model.predict(trans[f"{dst}_t"][i:i + batch], z[src][i:i + batch], steps=steps, generator=g)
                 for i in range(0, len(z[src]), batch)]  # fmt: skip
        table[name] = _psnr_mse(torch.cat(preds).cpu(), model.preprocess(trans[f"{dst}_tk"]).cpu())
    for dst in ("ego", "exo"):
        table[f"copy o_t ({dst.capitalize()})"] = _psnr_mse(model.preprocess(trans[f"{dst}_t"]).cpu(),
                                                             model.preprocess(trans[f"{dst}_tk"]).cpu())  # fmt: skip
    return table


@torch.no_grad()
def z_gain(model, trans: dict[str, np.ndarray], seed: int = 0, repeats: int = 4) -> dict[str, float]:
    """Does the forward model use z? Its held-out diffusion loss with each transition's own latent vs another's.

    Per (latent view, predicted view) of Table 2: ``1 - loss(own z) / loss(z of another transition)``, the
    same noise and diffusion timesteps for both (``repeats`` draws per transition, seeded), no z-dropout.
    Near 0: z is ignored; a collapsed latent scores 0 whatever the forward model does.
    """
    model.eval()
    z = latents(model, trans)
    cur = {v: model.preprocess(trans[f"{v}_t"]) * 2 - 1 for v in ("ego", "exo")}
    fut = {v: model.preprocess(trans[f"{v}_tk"]) * 2 - 1 for v in ("ego", "exo")}
    out = {}
    with torch.random.fork_rng():
        torch.manual_seed(seed)
        for name, src, dst in TABLE2:
            own, other = 0.0, 0.0
            for _ in range(repeats):
                d, d_other = model.fdm.loss(cur[dst], fut[dst], z[src], 0.0, z_other=z[src].roll(1, dims=0))
                own, other = own + float(d.sum()), other + float(d_other.sum())
            out[name] = 1 - own / max(other, 1e-12)
    return out
