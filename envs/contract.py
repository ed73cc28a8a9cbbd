"""The env contract: what every ``MultiView-*`` environment is and does, whatever simulator is behind it.

A backend (``envs/<backend>/``) supplies two things and nothing else; the harness (collect, rerender,
evaluate, probe, bench, check_encoder) reads everything it needs from them:

* :class:`~mvbench.envs.spec.TaskSpec` rows, one per registered id, given to :func:`mvbench.envs.registry.register_task`:
  the id, the backend's name, the instruction, the horizon, the nominal views, the size of the
  privileged state, the entry point that builds the env and the one that builds its scripted expert.
  The harness validates ids and view names against these rows without building an env.
* a subclass of :class:`MultiViewEnv` (a :class:`gymnasium.Env`). The base class owns everything about
  cameras: views and their jitter, per-episode offsets, camera poses, matrices and ``info["cameras"]``,
  rendering any pose of the current state, the reset option that fixes offsets, exact simulator state
  for re-rendering, and pickling. The subclass owns the simulator, through six hooks:

  ========================  ===================================================================
  ``_make_sim()``           build the simulator; return MuJoCo's ``(MjModel, MjData)``
  ``_reset_sim(seed)``      a new episode, its layout drawn from ``seed`` (an int)
  ``_step_sim(action)``     one control step; return ``(reward, success, extra_info)``
  ``_proprio()``            the robot's proprioception: ``obs["state"]``
  ``_privileged()``         object and goal positions etc.: ``info["privileged_state"]`` (experts, oracle)
  ``_backend_state()``      the Python-side state a pickle must carry (``_restore_backend_state``)
  ``_failed()``             optional: whether this step ended the episode in failure (a collision)
  ``_scene_parts()``        optional: which geoms are the table, floor and walls, which lights to vary and
                            where distractors may stand (a :class:`~mvbench.sim.scenes.SceneParts`);
                            without it the env has only the ``fixed`` scene
  ========================  ===================================================================

  plus ``self.action_space`` (a ``Box``, set in ``_make_sim``), ``STATE_DIM`` (the length of ``obs["state"]``) and
  ``SIM_MODEL_FIELDS``, the MjModel arrays the backend changes at reset (they are part of the
  simulator state a dataset stores).

docs/environments.md is the page a backend author reads; tests/toy_backend/ is the smallest backend.
"""

from __future__ import annotations

import dataclasses
import functools
import json
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding

from mvbench.envs.spec import TaskSpec
from mvbench.errors import MvbenchError, unknown
from mvbench.sim._mujoco import mujoco
from mvbench.sim.cameras import (
    PARAMS,
    MountView,
    View,
    ViewOffset,
    angular_distance,
    intrinsics,
    mount_pose,
    orbit_pose,
    view_from_dict,
)
from mvbench.sim.jitter import Jitter, Shake, for_view_kind, parse_jitter
from mvbench.sim.render import MultiViewRenderer, RenderQuality, get_quality
from mvbench.sim.scenes import FIXED, SCENES, Scene, SceneParts, Scenery, primitives
from mvbench.timing import timed

_STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION
_SCENE_STREAM = 0x5CE4E
"""Mixed with an episode's task and camera seeds to seed its scene: a third stream, drawn from neither."""


class MultiViewEnv(gym.Env):
    """A simulated task seen through several cameras at once (the contract; see the module docstring).

    **Observation** ``{"pixels": {view: uint8 (H, W, 3)}, "state": float32 proprioception}``.
    **Info** ``success`` (bool), ``privileged_state``, ``cameras[view]`` (``intrinsics`` 3x3,
    ``extrinsics`` 4x4 world-to-camera in the OpenCV convention, ``params`` the parameters used,
    ``offset`` the sampled offset, ``angular_distance`` degrees from the nominal pose), ``sim_state``
    (see :meth:`get_sim_state`), ``scene`` (the episode's scene: ``name``, ``id``, ``params``; see
    :mod:`mvbench.sim.scenes`) and the backend's own terms under ``info[backend]``.

    **Arguments** common to every backend (plain JSON values, so a config file can hold them)
        views: names from the task's view table and/or view dicts (see :func:`mvbench.sim.cameras.view_from_dict`).
        width, height: image size of every view (default 64x64).
        jitter: a preset name, ``"param=lo:hi"`` string or dict of ranges for all views, or a dict
            ``{view: spec}`` for per-view jitter (views not listed get none).
        shake: std (degrees) of a per-step random walk of mounted cameras' angles; 0 turns it off.
        quality: ``"fast"`` (default) or ``"full"`` (see :mod:`mvbench.sim.render`).
        max_episode_steps: truncation horizon (default from the task spec).
        terminate_on_success: end the episode at the first success (default True).
        render_mode: ``"rgb_array"`` or None; ``render()`` returns the views side by side.
        render_threads: threads that render the views in parallel, each with its own GL context
            (default: one per view, at most one per CPU core and at most 4; use 1 when many envs
            already share the cores, e.g. in an async vector env). Images do not depend on it.
        scene: ``"fixed"`` (default: the backend's own scene), ``"randomised"`` (table, floor and wall
            colours, lights and distractors drawn per episode from the episode's seed) or
            ``"randomised-heldout"`` (drawn from disjoint ranges); see :mod:`mvbench.sim.scenes`. The
            simulation, the privileged state and the expert do not depend on it, only the pixels.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 20}
    action_space: spaces.Box
    #: Length of ``obs["state"]`` (the proprioception).
    STATE_DIM: ClassVar[int]
    #: MjModel arrays the backend changes at reset; stored with the integration state (see :meth:`get_sim_state`).
    SIM_MODEL_FIELDS: ClassVar[tuple[str, ...]] = ()
    #: Fields of the ``fast`` preset (:class:`mvbench.sim.render.RenderQuality`) this backend's scene
    #: changes, e.g. ``{"mesh_fraction": 0.4}`` where the preset's triangle budget fails the fidelity
    #: check (scripts/render_fidelity.py); empty: the preset as it is.
    FAST_QUALITY: ClassVar[dict[str, Any]] = {}
    RESET_OPTIONS = ("offsets",)

    # ------------------------------------------------------------------ the backend's hooks
    def _make_sim(self) -> tuple[Any, Any]:
        raise NotImplementedError

    def _reset_sim(self, seed: int) -> None:
        raise NotImplementedError

    def _step_sim(self, action: np.ndarray) -> tuple[float, bool, dict[str, float]]:
        raise NotImplementedError

    def _proprio(self) -> np.ndarray:
        raise NotImplementedError

    def _privileged(self) -> np.ndarray:
        raise NotImplementedError

    def _backend_state(self) -> dict[str, Any]:
        return {}

    def _failed(self) -> bool:
        """Whether the step just taken ended the episode in failure (``terminated`` without success)."""
        return False

    def _restore_backend_state(self, state: dict[str, Any]) -> None:
        pass

    def _scene_parts(self) -> SceneParts | None:
        """The table, floor and wall geoms, the lights and the distractors' free areas of this env's model
        (called once, after ``_make_sim``); None: the env has only the ``fixed`` scene."""
        return None

    # ------------------------------------------------------------------ construction
    def __init__(
        self,
        spec: TaskSpec,
        views: Sequence[str | Mapping[str, Any]] | None = None,
        width: int = 64,
        height: int = 64,
        jitter: str | Mapping[str, Any] | None = "none",
        shake: float = 0.0,
        quality: str = "fast",
        max_episode_steps: int | None = None,
        terminate_on_success: bool = True,
        render_mode: str | None = None,
        render_threads: int | None = None,
        scene: str = "fixed",
    ) -> None:
        if not isinstance(scene, str) or scene not in SCENES:
            raise unknown("scene", scene, SCENES)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise unknown("render_mode", render_mode, self.metadata["render_modes"])
        self.task_spec = spec
        self._common_kwargs = dict(
            views=list(views) if views is not None else None, width=width, height=height,
            jitter=jitter, shake=shake, quality=quality, max_episode_steps=max_episode_steps,
            terminate_on_success=terminate_on_success, render_mode=render_mode, render_threads=render_threads,
            scene=scene,
        )  # fmt: skip
        self.views: list[View] = _resolve_views(spec.views, views, width, height)
        self.jitters: dict[str, Jitter] = _resolve_jitter(jitter, spec.views, self.views)
        if isinstance(shake, bool) or not isinstance(shake, (int, float)) or not 0 <= shake < float("inf"):
            raise MvbenchError(f"shake must be a finite number >= 0 (degrees), got {shake!r}")
        self.shake = float(shake)
        self.quality = get_quality(quality).name
        if max_episode_steps is not None and (
            isinstance(max_episode_steps, bool) or not isinstance(max_episode_steps, int) or max_episode_steps <= 0
        ):  # 0 would otherwise fall back to the default horizon silently
            raise MvbenchError(f"max_episode_steps must be a positive integer or None, got {max_episode_steps!r}")
        self.max_episode_steps = int(max_episode_steps or spec.max_episode_steps)
        self.terminate_on_success = bool(terminate_on_success)
        self.render_mode = render_mode
        if render_threads is not None and (not isinstance(render_threads, int) or render_threads < 1):
            raise MvbenchError(f"render_threads must be a positive integer or None, got {render_threads!r}")
        self.render_threads = render_threads
        self.metadata = {**type(self).metadata, "instruction": spec.instruction, "task": spec.task,
                         "env_id": spec.env_id, "backend": spec.backend}  # fmt: skip

        self.model, self.data = self._make_sim()
        self.scene = scene
        self._scenery: Scenery | None = None
        self._scene: Scene = FIXED
        self._scene_record = json.dumps(FIXED.to_dict())
        self._scene_extras: tuple = ()
        if scene != "fixed":
            self._scenery_for(spec.env_id)  # no hook: refused now, not at the first reset
        self.observation_space = spaces.Dict(
            {
                "pixels": spaces.Dict(
                    {v.name: spaces.Box(0, 255, (v.height, v.width, 3), dtype=np.uint8) for v in self.views}
                ),
                "state": spaces.Box(-np.inf, np.inf, (self.STATE_DIM,), dtype=np.float32),
            }
        )
        self._renderer: MultiViewRenderer | None = None
        self._cam_rng = np.random.default_rng(0)
        self._offsets: dict[str, ViewOffset] = {v.name: ViewOffset() for v in self.views}
        self._shakes = {v.name: Shake(self.shake) for v in self.views if isinstance(v, MountView)}
        self._t = 0
        self._started = False
        self._last_pixels: dict[str, np.ndarray] | None = None

    # ------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Reset; ``options={"offsets": {view: {"azimuth": 30, ...}}}`` fixes views' offsets this episode."""
        fixed = self._fixed_offsets(options)  # checked before the episode changes anything
        super().reset(seed=seed)
        task_seed, cam_seed = _episode_seeds(self.np_random)
        self._cam_rng = np.random.default_rng(cam_seed)
        self._reset_sim(task_seed)
        self.set_scene(self._draw_scene(task_seed, cam_seed))
        self._started = True
        self._offsets = {v.name: self.jitters[v.name].sample(self._cam_rng) for v in self.views}
        self._offsets.update(fixed)
        for shake in self._shakes.values():
            shake.reset()
        self._t = 0
        return self._observe(False, {})

    def set_jitter(self, jitter: str | Mapping[str, Any] | None) -> None:
        """Replace the views' jitter: ``jitter`` as the constructor takes it (a preset, a ``"param=lo:hi"`` string,
        ranges, or ``{view: spec}``), checked the same way; it applies from the next :meth:`reset` on.

        A reset leaves nothing of earlier episodes behind (every backend's episode from a reused env equals a
        fresh env's, tests/test_env_reuse.py), so the closed loop keeps its envs across a config's cells and
        changes only their jitter (a turned camera, ``front@+20``, is a shifted jitter) instead of making new
        ones, which cost more than a short episode (robosuite: about 2 s each)."""
        self.jitters = _resolve_jitter(jitter, self.task_spec.views, self.views)
        self._common_kwargs["jitter"] = jitter

    def step(self, action):
        """One control step. Actions outside the action space are clipped by the backend; an action of
        another shape, or with NaN or inf in it, is refused (it would make the simulation unstable)."""
        shape = self.action_space.shape
        try:
            action = np.asarray(action, dtype=np.float32)
        except (TypeError, ValueError):
            raise MvbenchError(f"action must be {shape[0]} numbers (shape {shape}), got {action!r}") from None
        if action.shape != shape:
            raise MvbenchError(f"action must have shape {shape}, got {action.shape}")
        if not np.all(np.isfinite(action)):
            raise MvbenchError(f"action must be finite, got {action.tolist()}")
        if not self._started:
            raise RuntimeError("call reset() before step()")
        with timed("physics"):
            reward, success, extra = self._step_sim(action)
        self._t += 1
        obs, info = self._observe(success, extra)
        terminated = bool(info["success"]) and self.terminate_on_success or self._failed()
        truncated = self._t >= self.max_episode_steps
        return obs, float(reward), terminated, truncated, info

    def render(self):
        if self.render_mode != "rgb_array" or self._last_pixels is None:
            return None
        return np.concatenate([self._last_pixels[v.name] for v in self.views], axis=1)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def _fixed_offsets(self, options: Any) -> dict[str, ViewOffset]:
        """The ``offsets`` reset option, checked: known option names, views and parameters, finite numbers,
        and poses a camera can take (so a bad option fails before the episode starts, not mid-render)."""
        if options is None:
            return {}
        if not isinstance(options, Mapping):
            raise MvbenchError(f"reset options must be a dict such as {{'offsets': {{...}}}}, got {options!r}")
        for key in options:
            if key not in self.RESET_OPTIONS:
                raise unknown("reset option", key, self.RESET_OPTIONS)
        given = options.get("offsets") or {}
        if not isinstance(given, Mapping):
            raise MvbenchError(f"reset option 'offsets' must be a dict {{view: {{param: value}}}}, got {given!r}")
        views = {v.name: v for v in self.views}
        out = {}
        for name, params in given.items():
            if name not in views:
                raise unknown("view", name, views)
            if not isinstance(params, Mapping):
                raise MvbenchError(f"offsets for view {name!r} must be a dict {{param: value}}, got {params!r}")
            bad = sorted(set(params) - set(PARAMS))
            if bad:
                raise unknown("offset parameter", bad[0], PARAMS)
            for param, value in params.items():
                if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) or not np.isfinite(value):
                    raise MvbenchError(f"offset {param} of view {name!r} must be a finite number, got {value!r}")
            off = ViewOffset(**{k: float(v) for k, v in params.items()})
            _check_reachable(views[name], Jitter({p: ((x, x),) for p, x in off.as_dict().items() if x}))
            out[name] = off
        return out

    # ------------------------------------------------------------------ scenes
    def current_scene(self) -> Scene:
        """The scene this episode is drawn in (``info["scene"]`` is its :meth:`~mvbench.sim.scenes.Scene.to_dict`)."""
        return self._scene

    def scene_for_seed(self, seed: int) -> Scene:
        """The scene ``reset(seed=seed)`` draws under this env's ``scene`` argument (nothing changes)."""
        return self._draw_scene(*_episode_seeds(seeding.np_random(seed)[0]))

    def set_scene(self, scene: Scene | Mapping[str, Any] | None) -> None:
        """Show ``scene`` (a :class:`~mvbench.sim.scenes.Scene`, a stored ``info["scene"]`` record, or None for
        ``fixed``) from now on, e.g. to re-render a stored episode; the simulator state is not touched."""
        scene = scene if isinstance(scene, Scene) else Scene.from_dict(scene)
        if scene.name == "fixed" and self._scene.name == "fixed":
            return  # the backend's own scene: no model array is ever written
        self._scenery_for(self.task_spec.env_id).apply(self.model, scene)
        mujoco.mj_camlight(self.model, self.data)  # the lights' world directions, for this frame's render
        self._scene, self._scene_record, self._scene_extras = scene, json.dumps(scene.to_dict()), primitives(scene)

    def _draw_scene(self, task_seed: int, cam_seed: int) -> Scene:
        if self.scene == "fixed":
            return FIXED
        rng = np.random.default_rng([task_seed, cam_seed, _SCENE_STREAM])
        return self._scenery_for(self.task_spec.env_id).sample(self.scene, rng)

    def _scenery_for(self, env_id: str) -> Scenery:
        if self._scenery is None:
            parts = self._scene_parts()
            if parts is None:
                raise MvbenchError(f"{env_id} has only the fixed scene (its backend names no scene parts); "
                                   f"valid choices: fixed")  # fmt: skip
            self._scenery = Scenery(self.model, parts)
        return self._scenery

    # ------------------------------------------------------------------ cameras and rendering
    def camera_poses(self, offsets: Mapping[str, ViewOffset] | None = None) -> dict:
        """World poses of every view for the current simulator state (offsets default to this episode's)."""
        offsets = self.current_offsets() if offsets is None else dict(offsets)
        poses = {}
        for v in self.views:
            off = offsets.get(v.name, ViewOffset())
            if isinstance(v, MountView):
                body = self.data.body(v.body)
                poses[v.name] = mount_pose(v, body.xpos.copy(), body.xmat.reshape(3, 3).copy(), off)
            else:
                poses[v.name] = orbit_pose(v, off)
        return poses

    def current_offsets(self) -> dict[str, ViewOffset]:
        """This step's offset of every view: the episode's sample plus any per-step shake."""
        out = dict(self._offsets)
        for name, shake in self._shakes.items():
            if shake.std > 0:
                out[name] = out[name] + ViewOffset(*shake.state[:2], 0.0, shake.state[2])
        return out

    def render_quality(self) -> RenderQuality:
        """The preset this env renders with: ``quality``, with the backend's changes where it is ``fast``."""
        quality = get_quality(self.quality)
        return dataclasses.replace(quality, **self.FAST_QUALITY) if quality.name == "fast" else quality

    def render_views(self, poses: Mapping) -> dict[str, np.ndarray]:
        """Render the given poses (one per view, in view order) of the current simulator state."""
        if self._renderer is None:
            self._renderer = MultiViewRenderer(
                self.model, [(v.width, v.height) for v in self.views], self.render_quality(), self.render_threads
            )
        with timed("render"):
            images = self._renderer.render(
                self.model, self.data, [poses[v.name] for v in self.views], self._scene_extras
            )
        return {v.name: img for v, img in zip(self.views, images, strict=False)}

    def camera_info(self, poses: Mapping, offsets: Mapping[str, ViewOffset]) -> dict[str, dict]:
        out = {}
        for v in self.views:
            pose, off = poses[v.name], offsets[v.name]
            params = {"fovy": pose.fovy}
            if not isinstance(v, MountView):
                params.update(
                    azimuth=v.azimuth + off.azimuth, elevation=v.elevation + off.elevation,
                    distance=v.distance + off.distance, roll=v.roll + off.roll,
                )  # fmt: skip
            out[v.name] = {
                "intrinsics": intrinsics(v.width, v.height, pose.fovy),
                "extrinsics": pose.extrinsics(),
                "params": params,
                "offset": off.as_dict(),
                "angular_distance": _offset_angle(v, off),
            }
        return out

    def _observe(self, success: bool, extra: Mapping[str, float]):
        for shake in self._shakes.values():
            if self._t > 0:
                shake.step(self._cam_rng)
        offsets = self.current_offsets()
        poses = self.camera_poses(offsets)
        pixels = self.render_views(poses)
        self._last_pixels = pixels
        info = {
            "success": bool(success),
            "privileged_state": np.asarray(self._privileged(), dtype=np.float64).copy(),
            "cameras": self.camera_info(poses, offsets),
            "sim_state": self.get_sim_state(),
            "scene": json.loads(self._scene_record),  # fresh objects every step (a buffer may keep them)
            self.task_spec.backend: dict(extra),
        }
        return {"pixels": pixels, "state": np.asarray(self._proprio(), dtype=np.float32)}, info

    # ------------------------------------------------------------------ simulator state
    def get_sim_state(self) -> np.ndarray:
        """Flat float64 vector restoring everything that is rendered (see :func:`get_sim_state`)."""
        return get_sim_state(self.model, self.data, self.SIM_MODEL_FIELDS)

    def set_sim_state(self, flat: np.ndarray) -> None:
        """Restore a vector from :meth:`get_sim_state` (for re-rendering; the episode's Python-side
        bookkeeping, such as the step counter, is not changed)."""
        set_sim_state(self.model, self.data, flat, self.SIM_MODEL_FIELDS)

    # ------------------------------------------------------------------ pickling
    def _init_kwargs(self) -> dict[str, Any]:
        """The constructor arguments that rebuild this env (the backend's own ones plus the common ones)."""
        return dict(self._common_kwargs)

    def __getstate__(self):
        return {
            "kwargs": self._init_kwargs(),
            "np_random": self._np_random,
            "cam_rng": self._cam_rng,
            "offsets": self._offsets,
            "shakes": self._shakes,
            "t": self._t,
            "started": self._started,
            "backend": self._backend_state(),
            "scene": self._scene.to_dict(),
            "sim_state": self.get_sim_state(),
        }

    def __setstate__(self, state):
        self.__init__(**state["kwargs"])
        self._np_random = state["np_random"]
        self._cam_rng, self._offsets, self._shakes = state["cam_rng"], state["offsets"], state["shakes"]
        self._t, self._started = state["t"], state["started"]
        self._restore_backend_state(state["backend"])
        self.set_scene(state.get("scene"))
        self.set_sim_state(state["sim_state"])


def _episode_seeds(rng: np.random.Generator) -> tuple[int, int]:
    """An episode's task and camera seeds, two independent streams from the master RNG (so the task layout
    does not depend on the cameras); its scene's seed mixes both (:meth:`MultiViewEnv._draw_scene`)."""
    task_seed, cam_seed = (int(x) for x in rng.integers(0, 2**63 - 1, size=2))
    return task_seed, cam_seed


@functools.lru_cache(maxsize=4096)
def _offset_angle(view: View, off: ViewOffset) -> float:
    """Degrees between a view's nominal orientation and its orientation with ``off`` (independent
    of where a mounted camera's body is, so it is computed in the body frame)."""
    if isinstance(view, MountView):
        at, eye = np.zeros(3), np.eye(3)
        return angular_distance(mount_pose(view, at, eye, off).extrinsics(), mount_pose(view, at, eye).extrinsics())
    return angular_distance(orbit_pose(view, off).extrinsics(), orbit_pose(view).extrinsics())


def get_sim_state(model, data, model_fields: Sequence[str] = ()) -> np.ndarray:
    """MuJoCo's integration state plus the model arrays ``model_fields`` (those a backend moves at reset)."""
    state = np.empty(mujoco.mj_stateSize(model, _STATE_SPEC))
    mujoco.mj_getState(model, data, state, _STATE_SPEC)
    return np.concatenate([state] + [getattr(model, f).ravel() for f in model_fields])


def set_sim_state(model, data, flat: np.ndarray, model_fields: Sequence[str] = ()) -> None:
    """Restore a :func:`get_sim_state` vector into ``model``/``data`` and recompute positions."""
    flat = np.asarray(flat, dtype=np.float64)
    n = mujoco.mj_stateSize(model, _STATE_SPEC)
    sizes = [getattr(model, f).size for f in model_fields]
    if flat.shape != (n + sum(sizes),):
        raise MvbenchError(f"sim state has {flat.size} values, this env needs {n + sum(sizes)}")
    mujoco.mj_setState(model, data, flat[:n], _STATE_SPEC)
    start = n
    for f, size in zip(model_fields, sizes):
        arr = getattr(model, f)
        arr[:] = flat[start : start + size].reshape(arr.shape)
        start += size
    mujoco.mj_forward(model, data)
    # mj_forward re-solves the constraints from the warm start and writes it back: restore the
    # stored one so that stepping on from here is bit-identical to the original run
    mujoco.mj_setState(model, data, flat[:n], _STATE_SPEC)


def _resolve_views(table: Mapping[str, View], views, width: int, height: int) -> list[View]:
    if views is None:
        views = list(table)
    if isinstance(views, str):
        views = [v.strip() for v in views.split(",") if v.strip()]
    if not views:
        raise MvbenchError(f"at least one view is needed; valid choices: {', '.join(table)}")
    out: list[View] = []
    for v in views:
        if isinstance(v, str):
            if v not in table:
                raise unknown("view", v, table)
            out.append(table[v].resized(width, height))
        elif isinstance(v, Mapping):
            d = {"width": width, "height": height, **v}
            out.append(view_from_dict(d))
        else:
            raise MvbenchError(f"a view must be a name or a dict, got {v!r}")
    names = [v.name for v in out]
    if len(set(names)) != len(names):
        raise MvbenchError(f"view names must be unique, got {names}")
    return out


def _resolve_jitter(jitter, table: Mapping[str, View], views: list[View]) -> dict[str, Jitter]:
    names = [v.name for v in views]
    if isinstance(jitter, Mapping) and jitter and set(jitter) <= set(table) | set(names):
        per_view = {name: parse_jitter(spec) for name, spec in jitter.items()}
        bad = sorted(set(per_view) - set(names))
        if bad:
            raise unknown("view in jitter", bad[0], names)
    else:
        spec = parse_jitter(jitter)
        per_view = {name: spec for name in names}
    out = {v.name: for_view_kind(per_view.get(v.name, parse_jitter(None)), v.kind) for v in views}
    for v in views:
        _check_reachable(v, out[v.name])
    return out


def _check_reachable(view: View, jitter: Jitter) -> None:
    """Refuse, at construction, a jitter that could put a view's distance or fovy out of range."""

    def extremes(param: str) -> tuple[float, float]:
        iv = jitter.ranges.get(param, ((0.0, 0.0),))
        return min(lo for lo, _ in iv), max(hi for _, hi in iv)

    lo, hi = extremes("fovy")
    if not (0.0 < view.fovy + lo and view.fovy + hi < 180.0):
        raise MvbenchError(
            f"jitter fovy offsets [{lo:g}, {hi:g}] take view {view.name!r} (fovy {view.fovy:g}) outside (0, 180) degrees"
        )
    if not isinstance(view, MountView):
        lo, _ = extremes("distance")
        if view.distance + lo <= 0:
            raise MvbenchError(
                f"jitter distance offset {lo:g} m takes view {view.name!r} (distance {view.distance:g} m) to <= 0"
            )
