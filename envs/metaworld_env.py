"""MultiView Meta-World environments: one Meta-World v3 task, several jittered cameras per step."""

from __future__ import annotations

import functools
import pickle
import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from mvbench._mujoco import mujoco
from mvbench.cameras import (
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
from mvbench.envs.tasks import BY_METAWORLD_NAME, METAWORLD_VIEWS
from mvbench.errors import MvbenchError, unknown
from mvbench.jitter import Jitter, Shake, for_view_kind, parse_jitter
from mvbench.render import MultiViewRenderer, get_quality
from mvbench.timing import timed

# Meta-World mutates these model arrays at every reset to place objects and goals; a stored
# simulator state must carry them to be restored (and re-rendered) exactly.
_MODEL_FIELDS = ("body_pos", "body_quat", "site_pos", "site_quat")
_STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION


class MultiViewMetaWorldEnv(gym.Env):
    """A Meta-World v3 task seen through several cameras at once.

    **Views**
        ``front``, ``left``, ``right`` and ``top`` orbit the table (nominal poses in
        :data:`mvbench.envs.tasks.METAWORLD_VIEWS`; front faces the robot across the table, left and
        right are 60 degrees of azimuth to either side, top looks almost straight down), ``wrist``
        is mounted on the gripper. Each view's offset is drawn once per episode from its jitter.

    **Observation**
        ``{"pixels": {view: uint8 (H, W, 3)}, "state": float32 (4,)}``; ``state`` is the robot's
        proprioception only: end-effector position (x, y, z, metres) and gripper opening in [0, 1].
        Objects and goals (drawn as small coloured markers) must be read from the pixels. The
        privileged 39-d Meta-World observation (goal visible) is ``info["privileged_state"]``.

    **Action**
        ``Box(-1, 1, (4,), float32)``: end-effector displacement (x, y, z; 1 = 1 cm per step) and
        gripper effort (1 closes).

    **Success**
        Meta-World's own criterion, ``info["success"]`` (bool).

    **Episode end**
        ``terminated`` when the task succeeds (if ``terminate_on_success``), ``truncated`` after
        ``max_episode_steps`` steps.

    **Arguments** (plain JSON values, so a config file can hold them)
        task: Meta-World v3 task name (the registered ids fix it).
        views: names from the table above and/or view dicts (see :func:`mvbench.cameras.view_from_dict`).
        width, height: image size of every view (default 64x64).
        jitter: a preset name, ``"param=lo:hi"`` string or dict of ranges for all views, or a dict
            ``{view: spec}`` for per-view jitter (views not listed get none).
        shake: std (degrees) of a per-step random walk of mounted cameras' angles; 0 turns it off.
        quality: ``"fast"`` (default) or ``"full"`` (see :mod:`mvbench.render`).
        max_episode_steps: truncation horizon (default from the task table).
        terminate_on_success: end the episode at the first success (default True).
        render_mode: ``"rgb_array"`` or None; ``render()`` returns the views side by side.
        render_threads: threads that render the views in parallel, each with its own GL context
            (default: one per view, at most one per CPU core and at most 4; use 1 when many envs
            already share the cores, e.g. in an async vector env). Images do not depend on it.

    **Info**
        ``success``, ``privileged_state``, ``cameras[view]`` (``intrinsics`` 3x3, ``extrinsics``
        4x4 world-to-camera in the OpenCV convention, ``params`` the parameters used, ``offset`` the
        sampled offset, ``angular_distance`` degrees from the nominal pose), ``sim_state`` (see
        :meth:`get_sim_state`), and Meta-World's reward terms under ``metaworld``.

    **Version history**
        v0: first release (Meta-World 3.1.1, MuJoCo 3.3.0).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 80}

    def __init__(
        self,
        task: str = "pick-place-v3",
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
    ) -> None:
        if task not in BY_METAWORLD_NAME:
            raise unknown("task", task, BY_METAWORLD_NAME)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise unknown("render_mode", render_mode, self.metadata["render_modes"])
        self._kwargs = dict(
            task=task, views=list(views) if views is not None else None, width=width, height=height,
            jitter=jitter, shake=shake, quality=quality, max_episode_steps=max_episode_steps,
            terminate_on_success=terminate_on_success, render_mode=render_mode, render_threads=render_threads,
        )  # fmt: skip
        self.task_spec = BY_METAWORLD_NAME[task]
        self.views: list[View] = _resolve_views(views, width, height)
        self.jitters: dict[str, Jitter] = _resolve_jitter(jitter, self.views)
        if isinstance(shake, bool) or not isinstance(shake, (int, float)) or not 0 <= shake < float("inf"):
            raise MvbenchError(f"shake must be a finite number >= 0 (degrees), got {shake!r}")
        self.shake = float(shake)
        self.quality = get_quality(quality).name
        if max_episode_steps is not None and (
            isinstance(max_episode_steps, bool) or not isinstance(max_episode_steps, int) or max_episode_steps <= 0
        ):  # 0 would otherwise fall back to the default horizon silently
            raise MvbenchError(f"max_episode_steps must be a positive integer or None, got {max_episode_steps!r}")
        self.max_episode_steps = int(max_episode_steps or self.task_spec.max_episode_steps)
        self.terminate_on_success = bool(terminate_on_success)
        self.render_mode = render_mode
        if render_threads is not None and (not isinstance(render_threads, int) or render_threads < 1):
            raise MvbenchError(f"render_threads must be a positive integer or None, got {render_threads!r}")
        self.render_threads = render_threads
        self.metadata = {**type(self).metadata, "instruction": self.task_spec.instruction, "task": task}

        self._mw = _make_metaworld(task)
        self.model, self.data = self._mw.model, self._mw.data
        self.action_space = spaces.Box(-1.0, 1.0, (4,), dtype=np.float32)
        self.observation_space = spaces.Dict(
            {
                "pixels": spaces.Dict(
                    {v.name: spaces.Box(0, 255, (v.height, v.width, 3), dtype=np.uint8) for v in self.views}
                ),
                "state": spaces.Box(-np.inf, np.inf, (4,), dtype=np.float32),
            }
        )
        self._renderer: MultiViewRenderer | None = None
        self._cam_rng = np.random.default_rng(0)
        self._offsets: dict[str, ViewOffset] = {v.name: ViewOffset() for v in self.views}
        self._shakes = {v.name: Shake(self.shake) for v in self.views if isinstance(v, MountView)}
        self._t = 0
        self._last_pixels: dict[str, np.ndarray] | None = None
        self._mw_obs: np.ndarray | None = None

    # ------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Reset; ``options={"offsets": {view: {"azimuth": 30, ...}}}`` fixes views' offsets this episode."""
        fixed = self._fixed_offsets(options)  # checked before the episode changes anything
        super().reset(seed=seed)
        # two independent streams from the master RNG: the task layout does not depend on the cameras
        task_seed, cam_seed = (int(x) for x in self.np_random.integers(0, 2**63 - 1, size=2))
        self._mw.np_random = np.random.default_rng(task_seed)
        self._cam_rng = np.random.default_rng(cam_seed)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self._mw_obs, _ = self._mw.reset()
        self._sync_target_sites()
        mujoco.mj_kinematics(self.model, self.data)
        self._offsets = {v.name: self.jitters[v.name].sample(self._cam_rng) for v in self.views}
        self._offsets.update(fixed)
        for shake in self._shakes.values():
            shake.reset()
        self._t = 0
        return self._observe({"success": 0.0})

    RESET_OPTIONS = ("offsets",)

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

    def step(self, action):
        """One control step. Actions outside [-1, 1] are clipped (Meta-World's convention); an action of
        another shape, or with NaN or inf in it, is refused (it would make the simulation unstable)."""
        try:
            action = np.asarray(action, dtype=np.float32)
        except (TypeError, ValueError):
            raise MvbenchError(f"action must be 4 numbers (shape (4,)), got {action!r}") from None
        if action.shape != (4,):
            raise MvbenchError(f"action must have shape (4,), got {action.shape}")
        if not np.all(np.isfinite(action)):
            raise MvbenchError(f"action must be finite, got {action.tolist()}")
        if self._mw_obs is None:
            raise RuntimeError("call reset() before step()")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with timed("physics"):
                self._mw_obs, reward, _, _, mw_info = self._mw.step(action)
        self._t += 1
        obs, info = self._observe(mw_info)
        terminated = bool(info["success"]) and self.terminate_on_success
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

    def render_views(self, poses: Mapping) -> dict[str, np.ndarray]:
        """Render the given poses (one per view, in view order) of the current simulator state."""
        if self._renderer is None:
            self._renderer = MultiViewRenderer(
                self.model, [(v.width, v.height) for v in self.views], self.quality, self.render_threads
            )
        with timed("render"):
            images = self._renderer.render(self.model, self.data, [poses[v.name] for v in self.views])
        return {v.name: img for v, img in zip(self.views, images, strict=False)}

    def camera_info(self, poses: Mapping, offsets: Mapping[str, ViewOffset]) -> dict[str, dict]:
        out = {}
        for v in self.views:
            pose, off = poses[v.name], offsets[v.name]
            extr = pose.extrinsics()
            params = {"fovy": pose.fovy}
            if not isinstance(v, MountView):
                params.update(
                    azimuth=v.azimuth + off.azimuth, elevation=v.elevation + off.elevation,
                    distance=v.distance + off.distance, roll=v.roll + off.roll,
                )  # fmt: skip
            out[v.name] = {
                "intrinsics": intrinsics(v.width, v.height, pose.fovy),
                "extrinsics": extr,
                "params": params,
                "offset": off.as_dict(),
                "angular_distance": _offset_angle(v, off),
            }
        return out

    def _observe(self, mw_info: Mapping[str, Any]):
        for shake in self._shakes.values():
            if self._t > 0:
                shake.step(self._cam_rng)
        offsets = self.current_offsets()
        poses = self.camera_poses(offsets)
        pixels = self.render_views(poses)
        self._last_pixels = pixels
        mw_obs = self._mw_obs
        state = np.concatenate([mw_obs[:3], mw_obs[3:4]]).astype(np.float32)
        info = {
            "success": bool(mw_info.get("success", 0.0)),
            "privileged_state": np.asarray(mw_obs, dtype=np.float64).copy(),
            "cameras": self.camera_info(poses, offsets),
            "sim_state": self.get_sim_state(),
            "metaworld": {k: float(v) for k, v in mw_info.items() if k != "success"},
        }
        return {"pixels": pixels, "state": state}, info

    # ------------------------------------------------------------------ simulator state
    def get_sim_state(self) -> np.ndarray:
        """Flat float64 vector restoring everything that is rendered (see :func:`get_sim_state`)."""
        return get_sim_state(self.model, self.data)

    def set_sim_state(self, flat: np.ndarray) -> None:
        """Restore a vector from :meth:`get_sim_state` (for re-rendering; the episode's Python-side
        bookkeeping, such as the step counter, is not changed)."""
        set_sim_state(self.model, self.data, flat)

    def _sync_target_sites(self) -> None:
        """Meta-World writes goal markers straight into ``data.site_xpos``; put world-attached ones
        into the model too, so that the simulator state alone reproduces them."""
        for name, pos in self._mw._target_site_config:
            site = self.model.site(name)
            if self.model.site_bodyid[site.id] == 0:
                site.pos[:] = pos

    # ------------------------------------------------------------------ pickling
    def __getstate__(self):
        mw_attrs, mw_views = {}, {}
        for key, value in self._mw.__dict__.items():
            if key in ("model", "data", "mujoco_renderer", "_ezpickle_args", "_ezpickle_kwargs"):
                continue
            view = _data_view(self.data, value)
            if view is not None:  # Meta-World keeps some live views into MjData (e.g. init_left_pad)
                mw_views[key] = view
                continue
            try:
                pickle.dumps(value)
            except Exception:  # noqa: BLE001 - skip whatever cannot travel (GL handles, ...)
                continue
            mw_attrs[key] = value
        return {
            "kwargs": self._kwargs,
            "np_random": self._np_random,
            "cam_rng": self._cam_rng,
            "offsets": self._offsets,
            "shakes": self._shakes,
            "t": self._t,
            "mw_obs": self._mw_obs,
            "mw_attrs": mw_attrs,
            "mw_views": mw_views,
            "sim_state": self.get_sim_state(),
        }

    def __setstate__(self, state):
        self.__init__(**state["kwargs"])
        self._np_random = state["np_random"]
        self._cam_rng, self._offsets, self._shakes = state["cam_rng"], state["offsets"], state["shakes"]
        self._t, self._mw_obs = state["t"], state["mw_obs"]
        self._mw.__dict__.update(state["mw_attrs"])
        for key, (field_name, row) in state["mw_views"].items():
            setattr(self._mw, key, getattr(self.data, field_name)[row])
        self.set_sim_state(state["sim_state"])


@functools.lru_cache(maxsize=4096)
def _offset_angle(view: View, off: ViewOffset) -> float:
    """Degrees between a view's nominal orientation and its orientation with ``off`` (independent
    of where a mounted camera's body is, so it is computed in the body frame)."""
    if isinstance(view, MountView):
        at, eye = np.zeros(3), np.eye(3)
        return angular_distance(mount_pose(view, at, eye, off).extrinsics(), mount_pose(view, at, eye).extrinsics())
    return angular_distance(orbit_pose(view, off).extrinsics(), orbit_pose(view).extrinsics())


def get_sim_state(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """MuJoCo's integration state plus the model arrays Meta-World moves at reset (body/site poses)."""
    state = np.empty(mujoco.mj_stateSize(model, _STATE_SPEC))
    mujoco.mj_getState(model, data, state, _STATE_SPEC)
    return np.concatenate([state] + [getattr(model, f).ravel() for f in _MODEL_FIELDS])


def set_sim_state(model: mujoco.MjModel, data: mujoco.MjData, flat: np.ndarray) -> None:
    """Restore a :func:`get_sim_state` vector into ``model``/``data`` and recompute positions."""
    flat = np.asarray(flat, dtype=np.float64)
    n = mujoco.mj_stateSize(model, _STATE_SPEC)
    sizes = [getattr(model, f).size for f in _MODEL_FIELDS]
    if flat.shape != (n + sum(sizes),):
        raise MvbenchError(f"sim state has {flat.size} values, this env needs {n + sum(sizes)}")
    mujoco.mj_setState(model, data, flat[:n], _STATE_SPEC)
    start = n
    for f, size in zip(_MODEL_FIELDS, sizes):
        arr = getattr(model, f)
        arr[:] = flat[start : start + size].reshape(arr.shape)
        start += size
    mujoco.mj_forward(model, data)
    # mj_forward re-solves the constraints from the warm start and writes it back: restore the
    # stored one so that stepping on from here is bit-identical to the original run
    mujoco.mj_setState(model, data, flat[:n], _STATE_SPEC)


_VIEW_FIELDS = ("xipos", "xpos", "site_xpos", "geom_xpos")


def _data_view(data: mujoco.MjData, value: Any) -> tuple[str, int] | None:
    """``(field, row)`` if ``value`` is a row view into one of MjData's position arrays."""
    if not isinstance(value, np.ndarray) or value.base is None:
        return None
    for name in _VIEW_FIELDS:
        arr = getattr(data, name)
        if np.shares_memory(value, arr):
            offset = value.__array_interface__["data"][0] - arr.__array_interface__["data"][0]
            return name, offset // arr.strides[0]
    return None


def _make_metaworld(task: str):
    from metaworld.env_dict import ALL_V3_ENVIRONMENTS

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mw = ALL_V3_ENVIRONMENTS[task]()
    mw._partially_observable = False  # goal position in the privileged state, as the experts need
    mw.__dict__.pop("sawyer_observation_space", None)  # cached property: recompute with the goal
    mw._set_task_called = True
    mw._freeze_rand_vec = False  # a fresh object/goal layout every episode ...
    mw.seeded_rand_vec = True  # ... drawn from the env's own seeded RNG
    mw.max_path_length = 10**9  # mvbench truncates; Meta-World must never raise
    return mw


def _resolve_views(views, width: int, height: int) -> list[View]:
    if views is None:
        views = list(METAWORLD_VIEWS)
    if isinstance(views, str):
        views = [v.strip() for v in views.split(",") if v.strip()]
    if not views:
        raise MvbenchError(f"at least one view is needed; valid choices: {', '.join(METAWORLD_VIEWS)}")
    out: list[View] = []
    for v in views:
        if isinstance(v, str):
            if v not in METAWORLD_VIEWS:
                raise unknown("view", v, METAWORLD_VIEWS)
            out.append(METAWORLD_VIEWS[v].resized(width, height))
        elif isinstance(v, Mapping):
            d = {"width": width, "height": height, **v}
            out.append(view_from_dict(d))
        else:
            raise MvbenchError(f"a view must be a name or a dict, got {v!r}")
    names = [v.name for v in out]
    if len(set(names)) != len(names):
        raise MvbenchError(f"view names must be unique, got {names}")
    return out


def _resolve_jitter(jitter, views: list[View]) -> dict[str, Jitter]:
    names = [v.name for v in views]
    if isinstance(jitter, Mapping) and jitter and set(jitter) <= set(METAWORLD_VIEWS) | set(names):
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
