"""Observations other libraries take: one flat Dict of views, or a Box of frozen features.

Every ``MultiView-*`` env observes ``{"pixels": {view: image}, "state": vector}``, a nested Dict that
Stable-Baselines3 refuses ("Nested observation spaces are not supported"). Two wrappers fix that::

    import gymnasium as gym
    from stable_baselines3 import PPO
    from mvbench.wrappers import FlattenViews, FrozenFeatures
    from mvbench.evaluation.frozen import load_frozen

    env = FlattenViews(gym.make("MultiView-Reach-v0", views=["front", "wrist"]))
    PPO("MultiInputPolicy", env).learn(256)          # obs: {"front": uint8 HxWx3, "wrist": ..., "state": f32}

    env = FrozenFeatures(gym.make("MultiView-Reach-v0", views=["front"]), load_frozen("random-cnn"))
    PPO("MlpPolicy", env).learn(256)                 # obs: float32 [features of front; state]

:class:`FrozenFeaturesVector` does what :class:`FrozenFeatures` does for a whole gymnasium vector env
(``gymnasium.make_vec``), with one encoder forward for all its envs per step.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import VectorEnv, VectorWrapper

from mvbench.encoders.base import FrozenEncoder
from mvbench.errors import MvbenchError
from mvbench.evaluation.conditioning import camera_dim, camera_input
from mvbench.evaluation.features import encode_frames

STATE = "state"


def _views_of(space: spaces.Space) -> list[str]:
    """The view names of a MultiView observation space (an error for anything else)."""
    if not (isinstance(space, spaces.Dict) and isinstance(space.spaces.get("pixels"), spaces.Dict) and STATE in space.spaces):
        raise MvbenchError(
            f"expected a MultiView env's observation space {{'pixels': Dict(views), 'state': Box}}; got {space}"
        )
    return list(space["pixels"].spaces)


class FlattenViews(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """``{"pixels": {view: img}, "state": s}`` -> ``{view: img, ..., "state": s}``: one flat Dict.

    Each view keeps its uint8 ``(H, W, 3)`` Box, so SB3's ``MultiInputPolicy`` gives it a CNN (SB3 moves
    channels first itself); ``state`` is the float32 proprioception. Nothing is copied or resized.
    """

    def __init__(self, env: gym.Env):
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.ObservationWrapper.__init__(self, env)
        views = _views_of(env.observation_space)
        if STATE in views:
            raise MvbenchError(f"a view named {STATE!r} would collide with the state key; rename the view")
        self.views = views
        pixels = env.observation_space["pixels"]
        self.observation_space = spaces.Dict({**{v: pixels[v] for v in views}, STATE: env.observation_space[STATE]})

    def observation(self, observation: Mapping[str, Any]) -> dict[str, np.ndarray]:
        return {**{v: observation["pixels"][v] for v in self.views}, STATE: observation[STATE]}


def _setup(encoder: FrozenEncoder, views: Sequence[str] | None, space: spaces.Dict,
           state: bool, condition: str = "none") -> tuple[list[str], spaces.Box]:  # fmt: skip
    """The views to encode (checked against the env's and the encoder's) and the feature Box; freezes the encoder."""
    available = _views_of(space)
    views = list(views) if views is not None else available
    missing = [v for v in views if v not in available]
    if missing:
        raise MvbenchError(f"view {missing[0]!r} is not rendered by the env; it renders: {', '.join(available)}")
    encoder.check_views(views)
    encoder.freeze()
    dim = encoder.fused_dim(views) + camera_dim(condition, len(views)) + (space[STATE].shape[0] if state else 0)
    return views, spaces.Box(-np.inf, np.inf, (dim,), dtype=np.float32)


def _batch_features(w, obs: Mapping[str, Any], privileged: np.ndarray | None,
                    camera: np.ndarray | None = None) -> np.ndarray:  # fmt: skip
    """``(N, F [+ C] [+ S])`` float32: the harness's fused features of a batch of observations, then the camera
    condition's numbers (when given), then their state."""
    f = encode_frames(w.encoder, {v: np.asarray(obs["pixels"][v]) for v in w.views}, privileged)
    parts = [f] + ([camera] if camera is not None else []) + ([obs[STATE]] if w.state else [])
    return np.concatenate(parts, axis=1).astype(np.float32)


class _Encodes:
    """reset and step that replace the observation by ``self._features(obs, info)`` (info unchanged)."""

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        return self._features(obs, info), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._features(obs, info), reward, terminated, truncated, info


class FrozenFeatures(_Encodes, gym.Wrapper, gym.utils.RecordConstructorArgs):
    """The frozen ``encoder``'s fused features of ``views`` (default: every rendered view), concatenated
    with the camera ``condition``'s numbers (:mod:`mvbench.evaluation.conditioning`; ``none``, the default,
    adds nothing) and ``obs["state"]`` (unless ``state=False``): a float32 Box observation.

    The features are the ones the harness computes (:func:`mvbench.evaluation.features.encode_frames`,
    with ``info["privileged_state"]`` for the ``state`` oracle), in eval mode with no gradients.
    ``info`` is passed through unchanged.
    """

    def __init__(self, env: gym.Env, encoder: FrozenEncoder, views: Sequence[str] | None = None, state: bool = True,
                 condition: str = "none"):  # fmt: skip
        gym.utils.RecordConstructorArgs.__init__(self, encoder=encoder, views=views, state=state, condition=condition)
        gym.Wrapper.__init__(self, env)
        self.encoder, self.state, self.condition = encoder, bool(state), condition
        self.views, self.observation_space = _setup(encoder, views, env.observation_space, self.state, condition)

    def _features(self, obs: Mapping[str, Any], info: Mapping[str, Any]) -> np.ndarray:
        priv = info.get("privileged_state")
        batch = {"pixels": {v: obs["pixels"][v][None] for v in self.views}, STATE: obs[STATE][None]}
        camera = None
        if self.condition != "none":
            width = obs["pixels"][self.views[0]].shape[1]
            camera = camera_input(self.condition, info["cameras"], self.views, width)[None]
        return _batch_features(self, batch, None if priv is None else np.asarray(priv)[None], camera)[0]


class FrozenFeaturesVector(_Encodes, VectorWrapper):
    """:class:`FrozenFeatures` for a gymnasium vector env (``gymnasium.make_vec``, sync or async): one
    encoder forward per step for all ``num_envs`` observations, in the parent process."""

    def __init__(self, env: VectorEnv, encoder: FrozenEncoder, views: Sequence[str] | None = None,
                 state: bool = True):  # fmt: skip
        super().__init__(env)
        self.encoder, self.state = encoder, bool(state)
        self.views, self.single_observation_space = _setup(encoder, views, env.single_observation_space, self.state)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, env.num_envs)

    def _features(self, obs: Mapping[str, Any], info: Mapping[str, Any]) -> np.ndarray:
        priv = info.get("privileged_state")
        return _batch_features(self, obs, None if priv is None else np.asarray(priv))
