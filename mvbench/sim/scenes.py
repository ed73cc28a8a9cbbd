"""Scene variants: the colours of the table, floor and walls, the lights and a few distractors, drawn per episode.

An env's ``scene`` argument names one of :data:`SCENES`:

* ``fixed`` (the default): the backend's own scene, untouched: not one model array is written, so every image
  and dataset is what it was before scenes existed;
* ``randomised``: a new scene every episode, drawn from the training ranges below;
* ``randomised-heldout``: drawn from ranges disjoint from ``randomised``'s in every parameter that is drawn,
  for evaluating on scenes no training episode showed.

==========================  ======================================  ======================================
parameter                   ``randomised``                          ``randomised-heldout``
==========================  ======================================  ======================================
surface hue (table, floor,  [k/6 + 1/96, k/6 + 1/12 - 1/96],        [k/6 + 1/12 + 1/96, (k+1)/6 - 1/96],
walls; fraction of the      k = 0..5 (red, yellow, green, cyan,     k = 0..5 (the hues in between; every
colour circle)              blue, magenta)                          held-out hue is 7.5 degrees or more from
                                                                    every training hue)
surface saturation, value   0.2-0.6, 0.5-1.0                        the same
light tilt (degrees from    0-20                                    25-35
the backend's direction)
light intensity (x the      0.75-1.25                               0.5-0.65 or 1.35-1.5
backend's, headlight too)
light warmth w (colour      -0.1 to 0.1                             -0.25 to -0.15 or 0.15 to 0.25
x (1+w, 1, 1-w))
distractors                 0-3 boxes and spheres, 1.5-3.5 cm       0-3 cylinders and capsules, the same
                            half-sizes, training hues (saturation   sizes, held-out hues
                            0.5-0.9)
==========================  ======================================  ======================================

A surface colour multiplies the backend's texture (a wooden table stays wooden, in another tint); a surface
without texture takes the colour itself. A light keeps its kind and position; its direction is turned by the
tilt about a random axis (away from the vertical only while it still points at least 11.5 degrees down).
Distractors are drawn into the images but are not in the simulation (:class:`mvbench.sim.render.Primitive`):
they stand in rectangles of the table the backend names as free of the task's objects, never collide, and
change no state, so the simulator state vector, the privileged state and the expert's actions are the same
under every scene. (Free bodies would add to ``qpos`` and change the state's layout; pre-allocated geoms do not
exist in the backends' models.)

A backend names its parts with one hook (:meth:`mvbench.envs.contract.MultiViewEnv._scene_parts`, returning
:class:`SceneParts`); :class:`Scenery` does the rest. A draw is a :class:`Scene`: the name, the numbers drawn
and the model values they give, JSON-serialisable, so a dataset stores it with each episode and re-rendering
applies it again exactly.
"""

from __future__ import annotations

import colorsys
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mvbench.errors import MvbenchError
from mvbench.sim._mujoco import mujoco
from mvbench.sim.jitter import Interval, draw_interval
from mvbench.sim.render import Primitive
from mvbench.storage import stable_hash

SURFACES = ("table", "floor", "walls")
_GEOM = mujoco.mjtGeom
_M = 1 / 96  # margin shaved off both ends of every hue band: a 7.5 degree gap between training and held-out hues


@dataclass(frozen=True)
class SceneParts:
    """What a backend's scene is made of: the answer of ``MultiViewEnv._scene_parts()``.

    Geoms are ids in the env's ``MjModel``; a part with no geoms is left as it is (Meta-World has no walls).
    """

    table: tuple[int, ...] = ()
    """Geoms of the table (top, frame, legs): one colour."""
    floor: tuple[int, ...] = ()
    """Geoms of the floor."""
    walls: tuple[int, ...] = ()
    """Geoms of the room's walls."""
    lights: tuple[int, ...] | None = None
    """Lights to vary; None: every light of the model. The headlight, where on, is scaled too."""
    free_areas: tuple[tuple[float, float, float, float, float], ...] = ()
    """Rectangles ``(x_min, x_max, y_min, y_max, z)`` on a surface at height ``z`` (world frame) where no task
    object, goal or expert path goes: where distractors stand. None given: no distractors."""


@dataclass(frozen=True)
class SceneRanges:
    """The ranges one scene name draws from (see the module docstring's table)."""

    hue: tuple[Interval, ...]
    saturation: tuple[Interval, ...]
    value: tuple[Interval, ...]
    light_tilt: tuple[Interval, ...]
    light_scale: tuple[Interval, ...]
    light_warmth: tuple[Interval, ...]
    distractor_shapes: tuple[str, ...]
    distractor_count: tuple[int, int] = (0, 3)
    distractor_size: tuple[Interval, ...] = ((0.015, 0.035),)


RANGES: dict[str, SceneRanges] = {
    "randomised": SceneRanges(
        hue=tuple((k / 6 + _M, k / 6 + 1 / 12 - _M) for k in range(6)),
        saturation=((0.2, 0.6),), value=((0.5, 1.0),),
        light_tilt=((0.0, 20.0),), light_scale=((0.75, 1.25),), light_warmth=((-0.1, 0.1),),
        distractor_shapes=("box", "sphere"),
    ),
    "randomised-heldout": SceneRanges(
        hue=tuple((k / 6 + 1 / 12 + _M, (k + 1) / 6 - _M) for k in range(6)),
        saturation=((0.2, 0.6),), value=((0.5, 1.0),),
        light_tilt=((25.0, 35.0),), light_scale=((0.5, 0.65), (1.35, 1.5)), light_warmth=((-0.25, -0.15), (0.15, 0.25)),
        distractor_shapes=("cylinder", "capsule"),
    ),
}  # fmt: skip

#: Every valid ``scene`` argument: ``fixed`` (the backend's own scene) and the drawn ones.
SCENES: tuple[str, ...] = ("fixed", *RANGES)
_SHAPES = {"box": _GEOM.mjGEOM_BOX, "sphere": _GEOM.mjGEOM_SPHERE, "cylinder": _GEOM.mjGEOM_CYLINDER,
           "capsule": _GEOM.mjGEOM_CAPSULE}  # fmt: skip


@dataclass(frozen=True)
class Scene:
    """One scene: its name and what was drawn (``params``, plain JSON; empty for ``fixed``).

    ``params`` holds, per surface, ``hue``/``saturation``/``value`` and the ``rgb`` they make; per light,
    ``tilt``/``scale``/``warmth`` and the ``dir``/``ambient``/``diffuse``/``specular`` written into the model;
    ``headlight`` (``scale``, ``ambient``, ``diffuse``); and ``distractors`` (``shape``, ``size``, ``pos``,
    ``yaw``, ``rgba``).
    """

    name: str = "fixed"
    params: Mapping[str, Any] = field(default_factory=dict)

    @property
    def id(self) -> str:
        """A short hash of the name and the parameters: two episodes with one id show the same scene."""
        return stable_hash({"name": self.name, "params": self.params}, 12)

    def to_dict(self) -> dict[str, Any]:
        """``info["scene"]`` and what a dataset stores: ``{"name", "id", "params"}``."""
        return {"name": self.name, "id": self.id, "params": self.params}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any] | None) -> Scene:
        """The scene a :meth:`to_dict` record holds (None: ``fixed``, as datasets from before scenes)."""
        if d is None:
            return FIXED
        if d.get("name") not in SCENES:
            raise MvbenchError(f"a stored scene must be named one of {', '.join(SCENES)}, got {d.get('name')!r}")
        return cls(d["name"], d.get("params") or {})


FIXED = Scene()


class Scenery:
    """The scene variants of one model: draws :class:`Scene` s and writes them into the model.

    The backend's own values of every array it writes are kept at construction (the model must still hold
    them then) and written back for ``fixed``.
    """

    def __init__(self, model: mujoco.MjModel, parts: SceneParts):
        for kind in SURFACES:
            bad = [g for g in getattr(parts, kind) if not 0 <= g < model.ngeom]
            if bad:
                raise MvbenchError(f"scene part {kind!r} names geom {bad[0]}; the model has {model.ngeom} geoms")
        lights = tuple(range(model.nlight)) if parts.lights is None else tuple(parts.lights)
        if any(not 0 <= i < model.nlight for i in lights):
            raise MvbenchError(f"scene lights {list(lights)} are not all among the model's {model.nlight} lights")
        self.parts, self.lights = parts, lights
        self._geom_rgba = model.geom_rgba.copy()
        fields = ("light_dir", "light_ambient", "light_diffuse", "light_specular")
        self._light = {f: getattr(model, f).copy() for f in fields}
        head = model.vis.headlight
        self._headlight = (bool(head.active), head.ambient.copy(), head.diffuse.copy())

    def sample(self, name: str, rng: np.random.Generator) -> Scene:
        """A scene drawn from ``name``'s ranges; the draws from ``rng`` come in a fixed order (reproducible)."""
        if name == "fixed":
            return FIXED
        r = RANGES[name]
        params: dict[str, Any] = {}
        for kind in SURFACES:
            if getattr(self.parts, kind):
                h, s, v = (draw_interval(rng, iv) for iv in (r.hue, r.saturation, r.value))
                params[kind] = {"hue": h, "saturation": s, "value": v, "rgb": list(colorsys.hsv_to_rgb(h, s, v))}
        params["lights"] = [self._light_draw(i, r, rng) for i in self.lights]
        if self._headlight[0]:
            scale = draw_interval(rng, r.light_scale)
            params["headlight"] = {"scale": scale, "ambient": (self._headlight[1] * scale).tolist(),
                                   "diffuse": (self._headlight[2] * scale).tolist()}  # fmt: skip
        params["distractors"] = self._distractors(r, rng)
        return Scene(name, params)

    def _light_draw(self, i: int, r: SceneRanges, rng: np.random.Generator) -> dict[str, Any]:
        tilt, turn = draw_interval(rng, r.light_tilt), float(rng.uniform(0.0, 360.0))
        scale, warmth = draw_interval(rng, r.light_scale), draw_interval(rng, r.light_warmth)
        nominal = self._light["light_dir"][i]
        direction = _tilted(nominal, tilt, turn)
        if direction[2] > -0.2 and nominal[2] < -0.2:  # nearly level: tilt the other way (the angle is kept)
            direction = _tilted(nominal, tilt, turn + 180.0)
        tint = np.array([1 + warmth, 1.0, 1 - warmth])
        out = {"light": i, "tilt": tilt, "turn": turn, "scale": scale, "warmth": warmth, "dir": direction.tolist()}
        for f in ("ambient", "diffuse", "specular"):
            out[f] = np.clip(self._light[f"light_{f}"][i] * scale * tint, 0.0, 1.0).tolist()
        return out

    def _distractors(self, r: SceneRanges, rng: np.random.Generator) -> list[dict[str, Any]]:
        areas = self.parts.free_areas
        n = int(rng.integers(r.distractor_count[0], r.distractor_count[1] + 1)) if areas else 0
        weights = np.array([(x1 - x0) * (y1 - y0) for x0, x1, y0, y1, _ in areas])
        out = []
        for _ in range(n):
            shape = r.distractor_shapes[int(rng.integers(len(r.distractor_shapes)))]
            x0, x1, y0, y1, z = areas[int(rng.choice(len(areas), p=weights / weights.sum()))]
            a, b = (draw_interval(rng, r.distractor_size) for _ in range(2))
            half = {"box": [a, b, a], "sphere": [a, a, a], "cylinder": [a, b, 0], "capsule": [a, b, 0]}[shape]
            height = {"box": a, "sphere": a, "cylinder": b, "capsule": a + b}[shape]  # from its centre to the surface
            x, y, yaw = float(rng.uniform(x0, x1)), float(rng.uniform(y0, y1)), float(rng.uniform(0.0, 360.0))
            h, s, v = (draw_interval(rng, iv) for iv in (r.hue, ((0.5, 0.9),), r.value))
            out.append({"shape": shape, "size": half, "pos": [x, y, z + height], "yaw": yaw, "hue": h,
                        "rgba": [*colorsys.hsv_to_rgb(h, s, v), 1.0]})  # fmt: skip
        return out

    def apply(self, model: mujoco.MjModel, scene: Scene) -> None:
        """Write ``scene`` into ``model`` (``fixed``: the backend's own values). Positions of lights in the world
        follow at the next ``mj_camlight`` (or ``mj_forward``)."""
        drawn = [g for kind in SURFACES for g in getattr(self.parts, kind)]
        model.geom_rgba[drawn] = self._geom_rgba[drawn]
        for f, arr in self._light.items():
            getattr(model, f)[list(self.lights)] = arr[list(self.lights)]
        head = model.vis.headlight
        head.ambient[:], head.diffuse[:] = self._headlight[1], self._headlight[2]
        p = scene.params
        for kind in SURFACES:
            if kind in p:
                model.geom_rgba[list(getattr(self.parts, kind)), :3] = p[kind]["rgb"]
        for light in p.get("lights", ()):
            i = light["light"]
            model.light_dir[i] = light["dir"]
            for f in ("ambient", "diffuse", "specular"):
                getattr(model, f"light_{f}")[i] = light[f]
        if "headlight" in p:
            head.ambient[:], head.diffuse[:] = p["headlight"]["ambient"], p["headlight"]["diffuse"]


def primitives(scene: Scene) -> tuple[Primitive, ...]:
    """The distractors of ``scene`` as geoms the renderer adds to every view."""
    out = []
    for d in scene.params.get("distractors", ()):
        yaw = math.radians(d["yaw"])
        c, s = math.cos(yaw), math.sin(yaw)
        mat = np.array([c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0])
        out.append(Primitive(int(_SHAPES[d["shape"]]), np.asarray(d["size"], float), np.asarray(d["pos"], float),
                             mat, np.asarray(d["rgba"], np.float32)))  # fmt: skip
    return tuple(out)


def geoms_of(model: mujoco.MjModel, bodies: Sequence[str] = (), names: Sequence[str] = (),
             visible: Sequence[int] = (0, 1, 2)) -> tuple[int, ...]:  # fmt: skip
    """Ids of the drawn geoms (in the geom groups MuJoCo draws by default, not transparent) of the named
    bodies, and of the named geoms: a backend's helper for :class:`SceneParts`."""
    ids = {model.body(b).id for b in bodies}
    named = {model.geom(n).id for n in names}
    return tuple(
        g for g in range(model.ngeom)
        if (model.geom_bodyid[g] in ids or g in named) and model.geom_group[g] in visible and model.geom_rgba[g, 3] > 0
    )  # fmt: skip


def _tilted(direction: np.ndarray, tilt: float, turn: float) -> np.ndarray:
    """``direction`` (normalised) turned by ``tilt`` degrees towards the perpendicular at angle ``turn`` about it."""
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    helper = np.array([0.0, 0.0, 1.0]) if abs(d[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    u = np.cross(d, helper)
    u /= np.linalg.norm(u)
    w = np.cross(d, u)
    t, a = math.radians(tilt), math.radians(turn)
    axis = math.cos(a) * u + math.sin(a) * w
    return math.cos(t) * d + math.sin(t) * axis
