"""Camera conditioning: the Plücker map's geometry, the policy's input block, and cells with each condition."""

import gymnasium as gym
import numpy as np
import pytest
import torch

from mvbench.errors import MvbenchError
from mvbench.evaluation.conditioning import (
    PLUCKER_GRID,
    camera_dim,
    camera_input,
    plucker_map,
    policy_input,
)
from mvbench.evaluation.evaluate import EvalConfig, evaluate

ENV = "MultiView-Reach-v0"
pytestmark = pytest.mark.usefixtures("mvbench_cache")


def _camera():
    env = gym.make(ENV, views=["front"], width=64, height=64)
    _, info = env.reset(seed=0)
    env.close()
    return info["cameras"]["front"]


def test_plucker_rays_start_at_the_camera_and_point_through_their_pixels():
    cam = _camera()
    K, E = cam["intrinsics"], cam["extrinsics"]
    m = plucker_map(K, E, 64, 64)
    assert m.shape == (6, PLUCKER_GRID, PLUCKER_GRID)
    d, moment = m[:3].reshape(3, -1).T, m[3:].reshape(3, -1).T
    assert np.allclose(np.linalg.norm(d, axis=1), 1, atol=1e-5)
    centre = -E[:3, :3].T @ E[:3, 3]
    assert np.allclose(moment, np.cross(centre, d), atol=1e-5)  # the moment of a ray through the camera centre
    # a point 1 m along each ray projects back into its own grid cell's centre
    from mvbench.sim.cameras import project

    uv = project(centre + d, K, E)
    cells = (np.arange(PLUCKER_GRID) + 0.5) * 64 / PLUCKER_GRID
    uu, vv = np.meshgrid(cells, cells)
    assert np.allclose(uv, np.stack([uu.ravel(), vv.ravel()], 1), atol=1e-3)


def test_camera_input_sizes_and_bad_condition():
    cams = {"front": _camera()}
    assert camera_input("none", cams, ["front"], 64).shape == (0,)
    assert np.array_equal(camera_input("extrinsics", cams, ["front"], 64), cams["front"]["extrinsics"].ravel().astype(np.float32))
    assert camera_input("plucker", cams, ["front"], 64).shape == (camera_dim("plucker", 1),)
    with pytest.raises(MvbenchError, match="unknown condition 'pluker'.*valid choices: extrinsics, none, plucker"):
        camera_dim("pluker", 1)


def test_the_plucker_block_standardises_the_rest_and_trains_its_conv_net():
    dim_map = camera_dim("plucker", 1)
    block = policy_input(4 + dim_map + 3, plucker=[4, 1])
    x = np.random.default_rng(0).normal(size=(32, 4 + dim_map + 3)).astype(np.float32)
    block.fit(x)
    rest = np.concatenate([x[:, :4], x[:, 4 + dim_map :]], 1)
    assert torch.allclose(block.norm.mean, torch.as_tensor(rest.mean(0)), atol=1e-6)
    out = block(torch.as_tensor(x))
    assert out.shape == (32, block.out_dim) and block.out_dim == 7 + 32
    out.sum().backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in block.camera.parameters())
    assert not policy_input(10).trainable and policy_input(10).out_dim == 10  # none / extrinsics: a Normalizer


def tiny(out, **kw) -> EvalConfig:
    base = dict(encoder="random-cnn", env=ENV, train_views="front", eval_views="front,front@+30", demos=3, episodes=2,
                budget=30, out=str(out))  # fmt: skip
    return EvalConfig(**{**base, **kw})


@pytest.mark.integration  # three whole cells per protocol (~40 s); the default lane has the blocks' unit tests
@pytest.mark.parametrize("protocol", ["bc", "diffusion"])
def test_every_condition_is_a_cell_of_its_own_and_none_keeps_the_old_hash(tmp_path, protocol):
    rows = {c: evaluate(tiny(tmp_path, condition=c, protocol=protocol), progress=False) for c in
            ("none", "extrinsics", "plucker")}  # fmt: skip
    assert "conditioning" not in rows["none"][0]["config"]  # the identity every earlier cell has
    for c, rs in rows.items():
        assert [r["conditioning"] for r in rs] == [c, c]
        assert all(0 <= r["success"] <= 1 for r in rs)
    hashes = [r["cell_hash"] for rs in rows.values() for r in rs]
    assert len(set(hashes)) == 6
    import json

    metas = [json.loads(p.read_text()) for p in (tmp_path / "policies").glob("*.json")]
    assert sorted(m["dims"].get("plucker", [0, 0])[1] for m in metas) == [0, 0, 1]  # the Plücker policy's map


@pytest.mark.parametrize("protocol", ["ppo", "sac"])
def test_sb3_encodes_a_plucker_map_with_a_features_extractor(protocol):
    from mvbench.evaluation.policies import policy_class

    dim_map = camera_dim("plucker", 1)
    pol = policy_class(protocol)(obs_dim=4 + dim_map, proprio_dim=3, action_dim=2, plucker=[4, 1])
    x = np.random.default_rng(0).normal(size=(64, 4 + dim_map + 3)).astype(np.float32)
    pol._fit_norm(x)
    assert torch.all(pol.norm.mean[4 : 4 + dim_map] == 0) and torch.all(pol.norm.std[4 : 4 + dim_map] == 1)
    assert torch.allclose(pol.norm.mean[:4], torch.as_tensor(x[:, :4].mean(0)), atol=1e-6)  # the rest standardised
    extractors = [m for m in pol.net.modules() if type(m).__name__ == "PluckerExtractor"]
    assert extractors and all(e.features_dim == 4 + 3 + 32 for e in extractors)
    a = pol.act(x[:5, : 4 + dim_map], x[:5, 4 + dim_map :])
    assert a.shape == (5, 2) and np.all(np.abs(a) <= 1)
    # the map reaches the action: change it alone and the action changes
    moved = x[:5, : 4 + dim_map].copy()
    moved[:, 4:] = np.random.default_rng(1).normal(size=(5, dim_map))
    assert not np.allclose(pol.act(moved, x[:5, 4 + dim_map :]), a)
    # and the state dict rebuilds the same policy, as the harness stores and reloads it
    again = policy_class(protocol)(obs_dim=4 + dim_map, proprio_dim=3, action_dim=2, plucker=[4, 1])
    again.load_state_dict(pol.state_dict())
    assert np.array_equal(again.act(x[:5, : 4 + dim_map], x[:5, 4 + dim_map :]), a)


@pytest.mark.integration  # a whole ppo cell: demos, encoding, online training, evaluation (~25 s)
def test_a_plucker_ppo_cell_trains_online_and_stores_its_map_encoder(tmp_path):
    rows = evaluate(tiny(tmp_path, protocol="ppo", condition="plucker", budget=64, eval_views="front"), progress=False)
    assert [r["conditioning"] for r in rows] == ["plucker"] and 0 <= rows[0]["success"] <= 1
    import json

    (meta,) = [json.loads(p.read_text()) for p in (tmp_path / "policies").glob("*.json")]
    assert meta["dims"]["plucker"][1] == 1


def test_sb3_takes_extrinsics_through_the_frozen_features_wrapper():
    from mvbench.evaluation.frozen import load_frozen
    from mvbench.evaluation.wrappers import FrozenFeatures

    enc = load_frozen("random-cnn")
    plain = FrozenFeatures(gym.make(ENV, views=["front"]), enc)
    cond = FrozenFeatures(gym.make(ENV, views=["front"]), enc, condition="extrinsics")
    assert cond.observation_space.shape[0] == plain.observation_space.shape[0] + 16
    obs, info = cond.reset(seed=0)
    f = enc.fused_dim(["front"])
    assert np.allclose(obs[f : f + 16], info["cameras"]["front"]["extrinsics"].ravel(), atol=1e-6)
    plain.close()
    cond.close()
