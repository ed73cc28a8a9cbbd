"""``ppo`` and ``sac``: Stable-Baselines3 on frozen features, trained online in the env.

The policy sees what ``bc`` sees, [frozen features of the train views; proprioception], standardised
with the statistics of the same demos (stored with the policy), but it learns from the env's own
reward: the harness hands :meth:`SB3Policy.fit` a function that builds the training env (the train
views with the train jitter, wrapped in :class:`mvbench.wrappers.FrozenFeatures`). The budget is env
steps, not gradient steps. Training layouts are seeded from ``TRAIN_SEED + 1000 * seed + i`` (env i of
``n_envs``), never a demo's or an evaluation episode's seed.

Every ``save_every`` env steps (at the first rollout boundary after them) the run is saved with SB3's
own ``save`` (and SAC's replay buffer) under the harness's work directory, so that a killed cell resumes from there; the finished policy is stored
like any other (safetensors), and the work directory is removed. ``bc_steps > 0`` first regresses the
actor's mean action onto the demos' expert actions for that many steps (``bc_steps`` is in the cell's
identity, so such a cell says so). The learning curve (``history``) is one row per finished training
episode: env steps so far, return, success, length.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from tqdm import tqdm

from mvbench.evaluation.conditioning import camera_dim
from mvbench.evaluation.policies.base import Normalizer, Policy, stack_episodes
from mvbench.storage import write_atomic

TRAIN_SEED = 200_000
"""Training env i of policy seed s starts from layout seed ``TRAIN_SEED + 1000 s + i``."""


CLIP = 10.0
"""Standardised inputs are clipped to [-CLIP, CLIP] (as SB3's VecNormalize does): a feature that hardly
varied in the demos may vary online."""


class _Standardise(gym.ObservationWrapper):
    """Fixed standardisation of a Box observation (the policy's :class:`Normalizer`, fitted on the demos)."""

    def __init__(self, env: gym.Env, norm: Normalizer):
        super().__init__(env)
        self.mean, self.std = norm.mean.numpy().copy(), norm.std.numpy().copy()
        self.observation_space = spaces.Box(-CLIP, CLIP, env.observation_space.shape, dtype=np.float32)

    def observation(self, observation):
        return np.clip((observation - self.mean) / self.std, -CLIP, CLIP).astype(np.float32)


class SB3Policy(Policy):
    """Base of the SB3 protocols: the algorithm's MLP policy as a submodule, trained by the algorithm."""

    online: ClassVar[bool] = True
    code_version = 1
    default_steps = 20_000
    save_every: ClassVar[int] = 5000
    """Env steps between two saves of a run in progress (how much a kill can lose; not a number-moving setting)."""

    def __init__(self, obs_dim: int, proprio_dim: int, action_dim: int, prompt_dim: int = 0,
                 plucker: Sequence[int] | None = None, net_arch: tuple[int, ...] = (256, 256),
                 learning_rate: float = 3e-4, gamma: float = 0.99, n_envs: int = 1, bc_steps: int = 0):  # fmt: skip
        super().__init__(obs_dim, proprio_dim, action_dim, prompt_dim, plucker)
        self.net_arch, self.learning_rate, self.gamma = tuple(int(h) for h in net_arch), float(learning_rate), float(gamma)
        self.n_envs, self.bc_steps = int(n_envs), int(bc_steps)
        d_in = obs_dim + proprio_dim
        self.norm = Normalizer(d_in)
        self.observation_space = spaces.Box(-CLIP, CLIP, (d_in,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (action_dim,), dtype=np.float32)
        self.net = self._algo().policy_aliases["MlpPolicy"](
            self.observation_space, self.action_space, lambda _: self.learning_rate, **self._policy_kwargs()
        )

    def _policy_kwargs(self) -> dict[str, Any]:
        """SB3's ``policy_kwargs``: the MLP's layers and, with a Plücker map in the input, the features extractor
        that encodes it (:class:`~mvbench.evaluation.policies.sb3_plucker.PluckerExtractor`)."""
        kwargs: dict[str, Any] = {"net_arch": list(self.net_arch)}
        if self.plucker is not None:
            from mvbench.evaluation.policies.sb3_plucker import PluckerExtractor

            start, n_views = self.plucker
            # actor and critic each get their own map encoder (SAC's default; PPO's default shares one, whose
            # tensors would then be stored three times over under three names, which safetensors refuses)
            kwargs.update(features_extractor_class=PluckerExtractor, share_features_extractor=False,
                          features_extractor_kwargs={"start": start, "n_views": n_views})  # fmt: skip
        return kwargs

    def _fit_norm(self, x: np.ndarray) -> None:
        """The demos' statistics; a Plücker map's columns pass unstandardised (its conv net takes rays and
        moments as they are, as the offline protocols' :class:`~mvbench.evaluation.conditioning.PluckerInput` does)."""
        self.norm.fit(x)
        if self.plucker is not None:
            a = self.plucker[0]
            b = a + camera_dim("plucker", self.plucker[1])
            self.norm.mean[a:b], self.norm.std[a:b] = 0.0, 1.0

    def config(self) -> dict[str, Any]:
        return {"net_arch": list(self.net_arch), "learning_rate": self.learning_rate, "gamma": self.gamma,
                "n_envs": self.n_envs, "bc_steps": self.bc_steps}  # fmt: skip

    # ------------------------------------------------------------------ what each algorithm sets
    @staticmethod
    def _algo():
        raise NotImplementedError

    def _algo_kwargs(self, steps: int) -> dict[str, Any]:
        return {}

    def _mean_action(self, policy, obs: torch.Tensor) -> torch.Tensor:
        """The deterministic action, differentiable (for the optional BC start)."""
        raise NotImplementedError

    # ------------------------------------------------------------------ training
    def _venv(self, env_fn: Callable[[], gym.Env], seed: int):
        """``n_envs`` training envs, standardised and monitored (episode return, length and success); SB3
        seeds env i with the algorithm's seed + i (``TRAIN_SEED + 1000 seed + i``)."""
        from stable_baselines3.common.monitor import Monitor
        from stable_baselines3.common.vec_env import DummyVecEnv

        def make():
            return Monitor(_Standardise(env_fn(), self.norm), info_keywords=("success",))

        return DummyVecEnv([make] * self.n_envs)

    def fit(self, episodes, steps, seed, progress=False, on_checkpoint=None, checkpoint_at=(),
            env_fn: Callable[[], gym.Env] | None = None, workdir: str | Path | None = None):  # fmt: skip
        """Train for ``steps`` env steps in ``n_envs`` envs made by ``env_fn`` (observations: [features;
        proprio]), resuming from ``workdir`` if a killed run saved there."""
        if env_fn is None:
            raise ValueError(f"protocol {self.name!r} trains online: fit needs env_fn")
        from stable_baselines3.common.callbacks import BaseCallback

        algo = self._algo()
        feats, proprio, actions = stack_episodes(episodes)
        x = np.concatenate([feats, proprio], axis=1)
        self._fit_norm(x)
        work = Path(workdir) if workdir is not None else None
        saved = work / "model.zip" if work is not None else None
        curve_file = work / "curve.json" if work is not None else None
        venv = self._venv(env_fn, seed)
        torch.manual_seed(seed)
        if saved is not None and saved.exists():
            model = algo.load(str(saved), env=venv, device="cpu")
            if (work / "replay.pkl").exists():
                model.load_replay_buffer(str(work / "replay.pkl"))
            curve = json.loads(curve_file.read_text())
        else:
            model = algo("MlpPolicy", venv, learning_rate=self.learning_rate, gamma=self.gamma,
                         seed=TRAIN_SEED + 1000 * seed, device="cpu",
                         policy_kwargs=self._policy_kwargs(), verbose=0, **self._algo_kwargs(steps))  # fmt: skip
            if self.bc_steps:
                self._bc_start(model.policy, x, actions, seed)
            curve = []
        me = self

        class Track(BaseCallback):
            def _on_training_start(self) -> None:
                self.bar = tqdm(total=steps, initial=self.model.num_timesteps, desc=me.name, unit="step",
                                disable=not progress, leave=False)  # fmt: skip
                self.saved_at = self.model.num_timesteps

            def _on_rollout_start(self) -> None:
                # between rollouts: everything collected so far has been trained on (PPO's rollout buffer
                # is not saved, so a save inside a rollout would resume past steps it never learnt from)
                if work is not None and self.num_timesteps - self.saved_at >= me.save_every:
                    me._save(self.model, work, curve)
                    self.saved_at = self.num_timesteps

            def _on_step(self) -> bool:
                self.bar.update(self.training_env.num_envs)
                for info in self.locals["infos"]:
                    if "episode" in info:
                        ep = info["episode"]
                        curve.append({"env_steps": int(self.num_timesteps), "return": float(ep["r"]),
                                      "length": int(ep["l"]), "success": bool(info["success"])})  # fmt: skip
                return True

            def _on_training_end(self) -> None:
                self.bar.close()

        left = steps - model.num_timesteps
        if left > 0:
            model.learn(left, callback=Track(), reset_num_timesteps=False)
        venv.close()
        self.net.load_state_dict(model.policy.state_dict())
        self.eval()
        if work is not None:
            shutil.rmtree(work, ignore_errors=True)
        return curve

    def _save(self, model, work: Path, curve: list[dict]) -> None:
        """SB3's own save, then the curve: a kill between the two loses only the curve rows since the last save
        (``curve`` is rewritten to match the saved model's step count)."""
        work.mkdir(parents=True, exist_ok=True)
        model.save(str(work / "model.tmp.zip"))
        if hasattr(model, "save_replay_buffer"):
            model.save_replay_buffer(str(work / "replay.tmp.pkl"))
            Path(work / "replay.tmp.pkl").replace(work / "replay.pkl")
        write_atomic(work / "curve.json", json.dumps([r for r in curve if r["env_steps"] <= model.num_timesteps]))
        Path(work / "model.tmp.zip").replace(work / "model.zip")

    def _bc_start(self, policy, x: np.ndarray, actions: np.ndarray, seed: int, batch: int = 256) -> None:
        """Regress the actor's deterministic action onto the expert's (MSE, Adam, ``bc_steps`` minibatches)."""
        gen = torch.Generator().manual_seed(seed)
        xs = self.norm(torch.as_tensor(x, dtype=torch.float32)).clamp(-CLIP, CLIP)
        ys = torch.as_tensor(actions, dtype=torch.float32)
        params = [p for p in policy.parameters() if p.requires_grad]
        opt = torch.optim.Adam(params, lr=1e-3)
        for _ in range(self.bc_steps):
            idx = torch.randint(0, len(xs), (min(batch, len(xs)),), generator=gen)
            loss = torch.nn.functional.mse_loss(self._mean_action(policy, xs[idx]), ys[idx])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()

    # ------------------------------------------------------------------ acting
    @torch.no_grad()
    def act(self, features, proprio, prompts=None):
        x = torch.as_tensor(np.concatenate([features, proprio], axis=1), dtype=torch.float32)
        a = self.net._predict(self.norm(x).clamp(-CLIP, CLIP), deterministic=True)
        return np.clip(a.cpu().numpy(), -1.0, 1.0).astype(np.float32)


class PPOPolicy(SB3Policy):
    """PPO (clipped surrogate, GAE), SB3's defaults but for the rollout: the budget in whole rollouts of at
    most 1024 steps per env (20,000 steps: 20 rollouts of 1000), so that PPO, which only stops between
    rollouts, trains for the budget and not up to a rollout more."""

    name = "ppo"
    code_version = 2

    @staticmethod
    def _algo():
        from stable_baselines3 import PPO

        return PPO

    def _algo_kwargs(self, steps: int) -> dict[str, Any]:
        per_env = max(2, -(-steps // self.n_envs))  # SB3 needs batches of 2 or more
        rollouts = -(-per_env // 1024)
        n_steps = -(-per_env // rollouts)
        return {"n_steps": n_steps, "batch_size": min(64, n_steps * self.n_envs)}

    def _mean_action(self, policy, obs):
        return policy.get_distribution(obs).distribution.mean


class PPOFromBCPolicy(PPOPolicy):
    """``ppo-bc``: :class:`PPOPolicy` whose actor first clones the demos (1000 minibatches of 256, MSE on the
    mean action), then learns online as ``ppo`` does; the cell's ``policy_config`` records ``bc_steps``."""

    name = "ppo-bc"
    code_version = 1

    def __init__(self, obs_dim: int, proprio_dim: int, action_dim: int, prompt_dim: int = 0,
                 plucker: Sequence[int] | None = None, net_arch: tuple[int, ...] = (256, 256),
                 learning_rate: float = 3e-4, gamma: float = 0.99, n_envs: int = 1, bc_steps: int = 1000):  # fmt: skip
        super().__init__(obs_dim, proprio_dim, action_dim, prompt_dim, plucker, net_arch, learning_rate, gamma, n_envs,
                         bc_steps)  # fmt: skip


class SACPolicy(SB3Policy):
    """SAC (twin Q, entropy tuned automatically), SB3's defaults with a replay buffer the size of the budget."""

    name = "sac"
    code_version = 1

    @staticmethod
    def _algo():
        from stable_baselines3 import SAC

        return SAC

    def _algo_kwargs(self, steps: int) -> dict[str, Any]:
        return {"buffer_size": max(steps, 1000), "learning_starts": min(1000, steps // 10), "batch_size": 256}

    def _mean_action(self, policy, obs):
        return policy.actor(obs, deterministic=True)
