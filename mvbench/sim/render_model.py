"""A low-triangle copy of a MuJoCo model, used only to upload meshes to the GL context.

Software GL spends most of its time rasterising the robot's meshes (about 67k triangles for
Meta-World's Sawyer, most of them invisible at 64x64). :func:`decimated_copy` returns a copy of the
model whose large meshes are simplified in place, keeping every mesh's compiled frame, so that the
*simulation* model and data still place every geom: the copy only ever feeds ``mujoco.MjrContext``.
Nothing about the physics changes.

Why not plain edge-collapse decimation: the Sawyer meshes are CAD exports made of thousands of open
patches (27k border edges in 67k triangles, seams with ~0.5 mm gaps). Quadric edge collapse pulls
those borders apart (cracks), and keeping them (``preserve_border``) keeps most triangles.

Method (error-bounded vertex clustering, Lindstrom-style, adaptive):

1. Each vertex gets the area-weighted plane quadrics of its faces.
2. Vertices are grouped in an octree of axis-aligned cells (56 mm down to 3.5 mm, per mesh frame).
   Each cell's representative is the point minimising its summed quadric (so corners and creases
   stay sharp), clamped to the cell's vertices' bounding box; its error is the RMS distance of the
   cell's face planes to that point.
3. A vertex uses the coarsest cell whose error is <= ``tol``; faces are re-indexed to cell
   representatives, and degenerate and duplicate (same orientation) faces dropped. Clustering
   ignores topology, so seams and gaps narrower than a cell close instead of opening.
4. One ``tol`` is shared by all meshes of the model (so triangles go where the geometry needs them,
   not where the CAD export had them) and bisected so the total triangle count meets ``fraction``.
5. Normals are not recomputed: every kept face keeps the original normal indices of the face it
   came from (MuJoCo indexes normals per face corner), so creases and smooth patches shade as
   they did on the full mesh.

Fidelity against the full-mesh render is measured by ``scripts/render_fidelity.py``.
"""

from __future__ import annotations

import copy
import hashlib

import mujoco
import numpy as np

_CACHE: dict[tuple[str, float, int], list[tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]]] = {}

COARSEST_CELL = 0.056
"""Edge of the largest clustering cell, metres."""
LEVELS = 5
"""Octree levels: cells of 56, 28, 14, 7 and 3.5 mm."""
_REG = 1e-2
"""Pull of a cell's representative towards its vertices' mean (relative to the quadric's trace)."""


def _mesh_arrays(model: mujoco.MjModel, i: int):
    """A mesh's vertices, faces, per-corner normal indices (into its own normal array) and per-corner
    texture-coordinate indices (None for a mesh without texture coordinates)."""
    va, vn = model.mesh_vertadr[i], model.mesh_vertnum[i]
    fa, fn = model.mesh_faceadr[i], model.mesh_facenum[i]
    verts = np.asarray(model.mesh_vert[va : va + vn], dtype=np.float64)
    faces = np.asarray(model.mesh_face[fa : fa + fn], dtype=np.int64)
    normal_idx = np.asarray(model.mesh_facenormal[fa : fa + fn], dtype=np.int64)
    tex_idx = np.asarray(model.mesh_facetexcoord[fa : fa + fn], dtype=np.int64) if model.mesh_texcoordnum[i] else None
    return verts, faces, normal_idx, tex_idx


def _vertex_quadrics(verts: np.ndarray, faces: np.ndarray):
    """Per-vertex sums of area-weighted face-plane quadrics: (A 3x3, b 3, c, weight)."""
    cross = np.cross(verts[faces[:, 1]] - verts[faces[:, 0]], verts[faces[:, 2]] - verts[faces[:, 0]])
    w = np.linalg.norm(cross, axis=1)
    n = cross / np.maximum(w[:, None], 1e-30)
    d = -np.einsum("ij,ij->i", n, verts[faces[:, 0]])
    face_q = (w[:, None, None] * n[:, :, None] * n[:, None, :], (w * d)[:, None] * n, w * d * d, w)
    out = [np.zeros((len(verts),) + q.shape[1:]) for q in face_q]
    for k in range(3):
        for acc, q in zip(out, face_q):
            np.add.at(acc, faces[:, k], q)
    return out


class _ClusterTree:
    """Cells of every octree level of one mesh: vertex labels, representatives, RMS errors."""

    def __init__(self, verts: np.ndarray, faces: np.ndarray, normal_idx: np.ndarray, tex_idx: np.ndarray | None = None,
                 coarsest: float = COARSEST_CELL, levels: int = LEVELS):  # fmt: skip
        self.faces = faces
        self.normal_idx = normal_idx
        self.tex_idx = tex_idx
        qa, qb, qc, qw = _vertex_quadrics(verts, faces)
        origin = verts.min(axis=0)
        self.labels, self.points, self.errors = [], [], []
        for k in range(levels):
            cells = np.floor((verts - origin) / (coarsest / 2**k)).astype(np.int64)
            _, lab = np.unique(cells, axis=0, return_inverse=True)
            lab = lab.ravel()
            point, err = self._solve(verts, lab, qa, qb, qc, qw)
            self.labels.append(lab)
            self.points.append(point)
            self.errors.append(err)

    @staticmethod
    def _solve(verts, lab, qa, qb, qc, qw):
        m = int(lab.max()) + 1
        count = np.bincount(lab, minlength=m)
        mean = np.stack([np.bincount(lab, weights=verts[:, j], minlength=m) for j in range(3)], axis=1) / count[:, None]
        a = np.zeros((m, 3, 3))
        np.add.at(a, lab, qa)
        b = np.zeros((m, 3))
        np.add.at(b, lab, qb)
        c = np.bincount(lab, weights=qc, minlength=m)
        w = np.bincount(lab, weights=qw, minlength=m)
        lam = _REG * np.trace(a, axis1=1, axis2=2) + 1e-30
        rhs = -(np.einsum("nij,nj->ni", a, mean) + b)
        x = mean + np.linalg.solve(a + lam[:, None, None] * np.eye(3), rhs[:, :, None])[:, :, 0]
        lo = np.full((m, 3), np.inf)
        hi = np.full((m, 3), -np.inf)
        np.minimum.at(lo, lab, verts)
        np.maximum.at(hi, lab, verts)
        x = np.clip(x, lo, hi)
        e = np.einsum("ni,nij,nj->n", x, a, x) + 2 * np.einsum("ni,ni->n", b, x) + c
        return x, np.sqrt(np.maximum(e, 0.0) / np.maximum(w, 1e-30))

    def cut(self, tol: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        """(vertices, faces, face normal indices, face texture-coordinate indices) when every vertex uses
        its coarsest cell with error <= ``tol``. Each kept face keeps its source face's *original* corner
        normals (and texture coordinates)."""
        label = np.empty(len(self.labels[0]), dtype=np.int64)
        active = np.ones(len(label), dtype=bool)
        points, base = [], 0
        for k, (lab, pts, err) in enumerate(zip(self.labels, self.points, self.errors)):
            stop = active & ((err[lab] <= tol) | (k == len(self.labels) - 1))
            cells, inv = np.unique(lab[stop], return_inverse=True)
            label[stop] = base + inv.ravel()
            points.append(pts[cells])
            base += len(cells)
            active &= ~stop
        faces, src, start = _clean_faces(label[self.faces])
        rows, turn = np.arange(len(src))[:, None], (start[:, None] + np.arange(3)) % 3
        normals = self.normal_idx[src][rows, turn]
        tex = None if self.tex_idx is None else self.tex_idx[src][rows, turn]
        used, inv = np.unique(faces, return_inverse=True)
        return np.concatenate(points)[used], inv.reshape(-1, 3), normals, tex


def _clean_faces(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Drop degenerate faces and duplicates of the same orientation (both sides of a thin sheet stay).

    Returns the kept faces (corners rotated to start at the smallest index), the index of each
    one's source face, and that rotation.
    """
    src = np.nonzero((faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2]))[0]
    faces = faces[src]
    start = np.argmin(faces, axis=1)
    rows = np.arange(len(faces))
    canon = np.stack([faces[rows, (start + j) % 3] for j in range(3)], axis=1)
    _, first = np.unique(canon, axis=0, return_index=True)
    first = np.sort(first)
    return canon[first], src[first], start[first]


def _budget_cut(trees: list[_ClusterTree], budget: int, iters: int = 14) -> list[tuple[np.ndarray, ...]]:
    """Cuts of all trees with one shared tolerance, the smallest found whose total is <= budget."""
    lo, hi = 1e-5, 0.05  # metres: log-bisect the shared tolerance
    best = [t.cut(hi) for t in trees]  # (verts, faces, normal indices) per tree
    for _ in range(iters):
        mid = np.sqrt(lo * hi)
        cuts = [t.cut(mid) for t in trees]
        if sum(len(c[1]) for c in cuts) <= budget:
            hi, best = mid, cuts
        else:
            lo = mid
    return best


def _textured_meshes(model: mujoco.MjModel) -> set[int]:
    """Meshes drawn with a texture: some geom shows them with a material that has one."""
    out = set()
    for g in np.flatnonzero((model.geom_type == mujoco.mjtGeom.mjGEOM_MESH) & (model.geom_matid >= 0)):
        if (model.mat_texid[model.geom_matid[g]] >= 0).any():
            out.add(int(model.geom_dataid[g]))
    return out


def _simplify(model: mujoco.MjModel, fraction: float, min_faces: int):
    # textured meshes keep their faces: moving vertices would drag the texture with them. Texture
    # coordinates alone (robosuite's meshes carry them, under plain materials) are kept per corner.
    textured = _textured_meshes(model)
    big = [i for i in range(model.nmesh) if model.mesh_facenum[i] >= min_faces and i not in textured]
    trees = [_ClusterTree(*_mesh_arrays(model, i)) for i in big]
    budget = int(fraction * sum(int(model.mesh_facenum[i]) for i in big))
    return [
        (i, verts.astype(np.float32), faces.astype(np.int32), normal_idx.astype(np.int32),
         None if tex is None else tex.astype(np.int32))  # fmt: skip
        for i, (verts, faces, normal_idx, tex) in zip(big, _budget_cut(trees, budget))
    ]


def _model_key(model: mujoco.MjModel) -> str:
    h = hashlib.sha1()
    h.update(np.ascontiguousarray(model.mesh_vert).tobytes())
    h.update(np.ascontiguousarray(model.mesh_face).tobytes())
    h.update(np.ascontiguousarray(model.mesh_facenum).tobytes())
    return h.hexdigest()


def decimated_copy(model: mujoco.MjModel, fraction: float, min_faces: int = 1000) -> mujoco.MjModel:
    """Copy of ``model`` whose meshes of ``>= min_faces`` triangles are simplified for rendering.

    ``fraction`` is a triangle budget: the simplified meshes together keep at most ``fraction`` of
    the triangles those meshes had (the budget is shared out by geometric error, not per mesh).
    Deterministic; cached per process by mesh content, so building many envs is cheap.
    """
    key = (_model_key(model), float(fraction), int(min_faces))
    if key not in _CACHE:
        _CACHE[key] = _simplify(model, fraction, min_faces)
    out = copy.deepcopy(model)
    for i, verts, faces, normal_idx, tex_idx in _CACHE[key]:
        va, fa = out.mesh_vertadr[i], out.mesh_faceadr[i]
        nv, nf = len(verts), len(faces)
        out.mesh_vert[va : va + nv] = verts
        out.mesh_face[fa : fa + nf] = faces
        out.mesh_facenormal[fa : fa + nf] = normal_idx  # the original normals, untouched, per corner
        if tex_idx is not None:
            out.mesh_facetexcoord[fa : fa + nf] = tex_idx
        out.mesh_vertnum[i] = nv
        out.mesh_facenum[i] = nf
    return out
