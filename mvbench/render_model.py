"""A low-triangle copy of a MuJoCo model, used only to upload meshes to the GL context.

Software GL spends most of its time rasterising the robot's meshes (about 67k triangles for
Meta-World's Sawyer, most of them invisible at 64x64). :func:`decimated_copy` returns a copy of the
model whose large meshes are simplified in place with quadric error decimation
(`fast-simplification`), keeping every mesh's compiled frame, so that the *simulation* model and
data still place every geom: the copy only ever feeds ``mujoco.MjrContext``. Nothing about the
physics changes.
"""

from __future__ import annotations

import copy
import hashlib

import mujoco
import numpy as np

_CACHE: dict[tuple[str, float, int], list[tuple[int, np.ndarray, np.ndarray]]] = {}


def _vertex_normals(verts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals (what MuJoCo computes for a mesh given without normals)."""
    tri = verts[faces]
    face_n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normals = np.zeros_like(verts)
    for k in range(3):
        np.add.at(normals, faces[:, k], face_n)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return normals / np.maximum(length, 1e-12)


def _simplify(model: mujoco.MjModel, fraction: float, min_faces: int):
    import fast_simplification

    out = []
    for i in range(model.nmesh):
        nface = int(model.mesh_facenum[i])
        if nface < min_faces:
            continue
        va, vn = model.mesh_vertadr[i], model.mesh_vertnum[i]
        fa = model.mesh_faceadr[i]
        verts = np.asarray(model.mesh_vert[va : va + vn], dtype=np.float64)
        faces = np.asarray(model.mesh_face[fa : fa + nface], dtype=np.int64)
        new_v, new_f = fast_simplification.simplify(verts, faces, target_reduction=1.0 - fraction)
        out.append((i, new_v.astype(np.float32), new_f.astype(np.int32)))
    return out


def _model_key(model: mujoco.MjModel) -> str:
    h = hashlib.sha1()
    h.update(np.ascontiguousarray(model.mesh_vert).tobytes())
    h.update(np.ascontiguousarray(model.mesh_face).tobytes())
    return h.hexdigest()


def decimated_copy(model: mujoco.MjModel, fraction: float, min_faces: int = 1000) -> mujoco.MjModel:
    """Copy of ``model`` with every mesh of ``>= min_faces`` triangles cut to ``fraction`` of them.

    Simplified meshes are cached per process by mesh content, so building many envs is cheap.
    """
    key = (_model_key(model), float(fraction), int(min_faces))
    if key not in _CACHE:
        _CACHE[key] = _simplify(model, fraction, min_faces)
    out = copy.deepcopy(model)
    for i, verts, faces in _CACHE[key]:
        va, fa, na = out.mesh_vertadr[i], out.mesh_faceadr[i], out.mesh_normaladr[i]
        nv, nf = len(verts), len(faces)
        out.mesh_vert[va : va + nv] = verts
        out.mesh_normal[na : na + nv] = _vertex_normals(verts.astype(np.float64), faces)
        out.mesh_face[fa : fa + nf] = faces
        out.mesh_facenormal[fa : fa + nf] = faces
        out.mesh_vertnum[i] = nv
        out.mesh_normalnum[i] = nv
        out.mesh_facenum[i] = nf
    return out


def triangle_count(model: mujoco.MjModel) -> int:
    return int(np.sum(model.mesh_facenum))
