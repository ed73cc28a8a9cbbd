"""The ``diffusion`` protocol: learning, determinism, safetensors round trip and the receding-horizon action queue.

One small policy is fitted once per module on a synthetic task whose expert action is a smooth function of
slowly varying features (``actions = tanh(features @ W)``, features = sinusoids with random per-episode phases).
To learn it in a few CPU seconds the test policy is tiny and plans 8 actions and executes 4 (the defaults,
16 and 8, are checked by the action-queue test on an untrained policy).
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from safetensors.torch import load_file, save_file

from mvbench.evaluation.policies import policy_class
from mvbench.evaluation.policies.base import EpisodeFeatures
from mvbench.evaluation.policies.diffusion import DiffusionPolicy

F, P, A = 8, 2, 2
SMALL = {
    "down_dims": (16, 32),
    "step_embed_dim": 16,
    "batch_size": 64,
    "lr": 4e-3,
    "pred_horizon": 8,
    "action_horizon": 4,
}
FIT_STEPS = 400


def synthetic(n_episodes: int, seed: int, T: int = 40) -> list[EpisodeFeatures]:
    """Episodes of one fixed task (frequencies and expert weights), with per-episode phases from ``seed``."""
    task = np.random.default_rng(0)
    omega, w, wp = task.uniform(0.02, 0.06, F), task.normal(0, 1.5 / np.sqrt(F), (F, A)), task.normal(0, 1, (F, P))
    rng, t = np.random.default_rng(seed), np.arange(T)[:, None]
    episodes = []
    for _ in range(n_episodes):
        f = np.sin(omega * t + rng.uniform(0, 2 * np.pi, F)).astype(np.float32)
        episodes.append(EpisodeFeatures(f, np.tanh(f @ wp / 2).astype(np.float32), np.tanh(f @ w).astype(np.float32)))
    return episodes


def rollout(policy: DiffusionPolicy, episodes: list[EpisodeFeatures], steps: int | None = None) -> np.ndarray:
    """Open-loop replay of the episodes' observations (the first ``steps``), in one batch: actions ``(B, T, A)``."""
    policy.reset(batch=len(episodes))
    return np.stack([policy.act(np.stack([e.features[t] for e in episodes]), np.stack([e.proprio[t] for e in episodes]))
                     for t in range(steps or len(episodes[0]))], axis=1)  # fmt: skip


def new_policy(**kw) -> DiffusionPolicy:
    return DiffusionPolicy(F, P, A, **{**SMALL, **kw})


def denoising_loss(policy: DiffusionPolicy, episodes: list[EpisodeFeatures]) -> float:
    """The training objective on every window of ``episodes``, with fixed noise and diffusion steps."""
    obs_np, act_np, obs_idx, act_idx = policy._windows(episodes)
    gen = torch.Generator().manual_seed(0)
    with torch.no_grad():
        cond = policy.norm(torch.as_tensor(obs_np))[obs_idx].flatten(1)
        x0 = policy.normalize_actions(torch.as_tensor(act_np))[act_idx]
        noise = torch.randn(x0.shape, generator=gen)
        t = torch.randint(0, policy.num_train_timesteps, (len(x0),), generator=gen)
        eps = policy.net(policy.noise_scheduler.add_noise(x0, noise, t), t, cond)
    return float(((eps - noise) ** 2).mean())


@pytest.fixture(scope="module")
def train() -> list[EpisodeFeatures]:
    return synthetic(16, seed=1)


@pytest.fixture(scope="module")
def fitted(train) -> tuple[DiffusionPolicy, list[dict]]:
    policy = new_policy()
    return policy, policy.fit(train, FIT_STEPS, seed=0)


def test_registry():
    assert policy_class("diffusion") is DiffusionPolicy


def test_windows_pad_observations_at_start_and_actions_at_end():
    ep = EpisodeFeatures(np.arange(5, dtype=np.float32)[:, None] * np.ones((1, F), np.float32),
                         np.zeros((5, P), np.float32), np.arange(5, dtype=np.float32)[:, None] * np.ones((1, A)))  # fmt: skip
    _, actions, obs_idx, act_idx = new_policy(pred_horizon=4, action_horizon=2)._windows([ep, ep])
    assert obs_idx[:2].tolist() == [[0, 0], [0, 1]] and obs_idx[5].tolist() == [5, 5]
    assert act_idx[3].tolist() == [3, 4, 4, 4] and act_idx[9].tolist() == [9, 9, 9, 9]
    assert actions[act_idx[8], 0].tolist() == [3, 4, 4, 4]


def test_loss_falls(fitted, train):
    policy, history = fitted
    assert [r["step"] for r in history] == [100, 200, 300, 400]
    untrained = new_policy()
    untrained.fit(train, 0, seed=0)  # normalisers and the seed's initial weights
    before, after = denoising_loss(untrained, train), denoising_loss(policy, train)
    assert after < 0.2 * before, (before, after)
    assert history[-1]["loss"] < 0.2 * before, history


def test_act_shape_dtype_range(fitted, train):
    policy, _ = fitted
    policy.reset(batch=3)
    a = policy.act(np.stack([e.features[0] for e in train[:3]]) * 5, np.stack([e.proprio[0] for e in train[:3]]))
    assert a.shape == (3, A) and a.dtype == np.float32 and np.all(np.abs(a) <= 1)
    with pytest.raises(ValueError, match="batch"):
        policy.reset(batch=2)
        policy.act(np.zeros((3, F)), np.zeros((3, P)))


def test_tracks_the_expert_better_than_the_mean(fitted, train):
    policy, _ = fitted
    test = synthetic(8, seed=2)
    expert = np.stack([e.actions for e in test])
    mean = np.concatenate([e.actions for e in train]).mean(0)
    mse_policy, mse_mean = ((rollout(policy, test) - expert) ** 2).mean(), ((mean - expert) ** 2).mean()
    assert mse_policy < 0.6 * mse_mean, (mse_policy, mse_mean)


def test_default_horizons():
    policy = DiffusionPolicy(F, P, A)
    assert (policy.obs_horizon, policy.pred_horizon, policy.action_horizon) == (2, 16, 8)
    assert policy.config()["num_inference_steps"] == 10 and policy.num_train_timesteps == 100
    assert policy.noise_scheduler.config.beta_schedule == "squaredcos_cap_v2"
    assert policy.sampler.config.clip_sample and policy.sampler.config.prediction_type == "epsilon"


@pytest.mark.parametrize("which", ["fitted", "default-size, untrained"])
def test_action_queue_replans_every_action_horizon(which, fitted, train, monkeypatch):
    if which == "fitted":
        policy = fitted[0]
    else:
        policy = DiffusionPolicy(F, P, A)
        policy.fit(train, 0, seed=0)
    ah = policy.action_horizon
    calls: list[tuple[torch.Tensor, torch.Tensor]] = []
    sample = policy.sample

    def counting(cond):
        x = sample(cond)
        calls.append((cond.clone(), x.clone()))
        return x

    monkeypatch.setattr(policy, "sample", counting)
    ep = train[0]
    policy.reset(batch=1)
    actions = []
    for t in range(2 * ah + 1):
        actions.append(policy.act(ep.features[t : t + 1], ep.proprio[t : t + 1]))
        assert len(calls) == 1 + t // ah, t
    # Calls 1..ah execute the first plan's first ah actions, un-normalised and clipped.
    plan = policy.unnormalize_actions(calls[0][1][0, :ah]).clamp(-1, 1).numpy()
    np.testing.assert_allclose(np.concatenate(actions[:ah]), plan, atol=1e-6)
    assert not np.allclose(actions[0], actions[1])
    # The first condition repeats the first observation; the re-plan at step ah sees steps ah-1 and ah.
    obs = policy.norm(torch.as_tensor(np.concatenate([ep.features, ep.proprio], axis=1)))
    torch.testing.assert_close(calls[0][0][0], torch.cat([obs[0], obs[0]]))
    torch.testing.assert_close(calls[1][0][0], torch.cat([obs[ah - 1], obs[ah]]))
    # reset() empties the queue: the next act samples again, with the same noise as after the first reset.
    policy.reset(batch=1)
    np.testing.assert_array_equal(policy.act(ep.features[:1], ep.proprio[:1]), actions[0])
    assert len(calls) == 4


def test_fit_is_deterministic_and_checkpoints_see_ema_weights(train):
    snaps: dict[int, dict[str, torch.Tensor]] = {}
    a, b, c = new_policy(), new_policy(), new_policy()
    ha = a.fit(train, 20, seed=3)
    hb = b.fit(train, 20, seed=3, checkpoint_at=[10, 20],
               on_checkpoint=lambda s: snaps.update({s: {k: v.clone() for k, v in b.state_dict().items()}}))  # fmt: skip
    c.fit(train, 20, seed=4)
    sa, sb = a.state_dict(), b.state_dict()
    assert ha == hb and sa.keys() == sb.keys()
    for k in sa:  # checkpointing swaps the EMA weights in and out without disturbing training
        torch.testing.assert_close(sa[k], sb[k], rtol=0, atol=0, msg=k)
    assert sorted(snaps) == [10, 20]
    for k in sa:  # the last checkpoint is the final (EMA) policy
        torch.testing.assert_close(snaps[20][k], sa[k], rtol=0, atol=0, msg=k)
    assert any(not torch.equal(snaps[10][k], sa[k]) for k in sa)
    assert any(not torch.equal(v, c.state_dict()[k]) for k, v in sa.items())
    np.testing.assert_array_equal(rollout(a, train[:2], 6), rollout(b, train[:2], 6))
    assert not np.array_equal(rollout(a, train[:2], 6), rollout(c, train[:2], 6))


def test_safetensors_round_trip(fitted, train, tmp_path):
    policy, _ = fitted
    save_file(policy.state_dict(), tmp_path / "policy.safetensors")
    loaded = DiffusionPolicy(F, P, A, **policy.config())
    loaded.load_state_dict(load_file(tmp_path / "policy.safetensors"))
    loaded.eval()
    np.testing.assert_array_equal(rollout(loaded, train[:3], 10), rollout(policy, train[:3], 10))
    assert not np.array_equal(rollout(new_policy(), train[:3], 10), rollout(policy, train[:3], 10))
