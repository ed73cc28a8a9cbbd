"""The env contract: a backend is a folder. A toy backend registered from tests/toy_backend through the
contract alone goes through collect -> evaluate with no change to mvbench, and nothing outside a backend's
folder names a backend."""

import ast
import json
import pickle
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import toy_backend  # noqa: F401 - registers Toy-Reach-v0 (tests/ is on sys.path)
from gymnasium.utils.env_checker import check_env

from mvbench.envs.contract import MultiViewEnv
from mvbench.envs.registry import get_task, register_task
from mvbench.envs.spec import TaskSpec, expert_for
from mvbench.errors import MvbenchError

REPO = Path(__file__).resolve().parents[1]
TOY = "Toy-Reach-v0"


def test_the_toy_backend_is_registered_through_the_contract():
    spec = get_task(TOY)
    assert spec.backend == "toy" and list(spec.views) == ["cam"] and TOY in gym.registry
    env = gym.make(TOY)
    try:
        assert isinstance(env.unwrapped, MultiViewEnv)
        check_env(env.unwrapped, skip_render_check=True)
        obs, info = env.reset(seed=1)
        assert obs["pixels"]["cam"].shape == (64, 64, 3) and obs["state"].shape == (2,)
        assert info["privileged_state"].shape == (spec.privileged_dim,)
        assert set(info["cameras"]["cam"]) >= {"intrinsics", "extrinsics", "angular_distance"}
    finally:
        env.close()


def test_registering_another_spec_under_a_taken_id_is_refused():
    spec = get_task(TOY)
    assert register_task(spec) is spec  # the same row again: nothing
    other = TaskSpec(**{**spec.__dict__, "instruction": "something else"})
    with pytest.raises(MvbenchError, match="registered twice"):
        register_task(other)


def test_the_toy_expert_reaches_and_episodes_are_deterministic():
    def run(seed):
        env = gym.make(TOY)
        obs, info = env.reset(seed=seed)
        expert, frames, done = expert_for(env), [obs["pixels"]["cam"]], False
        while not done:
            obs, _, term, trunc, info = env.step(expert(obs, info))
            frames.append(obs["pixels"]["cam"])
            done = term or trunc
        env.close()
        return info["success"], np.stack(frames)

    wins = [run(s)[0] for s in range(10)]
    assert sum(wins) >= 9
    (_, a), (_, b), (_, c) = run(3), run(3), run(4)
    assert np.array_equal(a, b) and not np.array_equal(a[0], c[0])


def test_the_toy_env_pickles_mid_episode():
    env = gym.make(TOY).unwrapped
    obs, info = env.reset(seed=2)
    for _ in range(3):
        obs, *_ = env.step(np.array([0.5, -0.5], np.float32))
    twin = pickle.loads(pickle.dumps(env))
    a, b = env.step(np.array([0.2, 0.1], np.float32)), twin.step(np.array([0.2, 0.1], np.float32))
    assert np.array_equal(a[0]["pixels"]["cam"], b[0]["pixels"]["cam"]) and np.array_equal(a[0]["state"], b[0]["state"])
    env.close()
    twin.close()


def test_collect_then_evaluate_on_the_toy_backend(tmp_path, monkeypatch):
    from mvbench.data.collect import CollectConfig, collect
    from mvbench.evaluation.evaluate import EvalConfig, evaluate

    monkeypatch.setenv("MVBENCH_CACHE", str(tmp_path / "cache"))
    root = collect(CollectConfig(env=TOY, episodes=3, out=str(tmp_path / "demos"), views=["cam"]), progress=False)
    cfg = json.loads((Path(root) / "config.json").read_text())
    assert cfg["env"] == TOY and cfg["views"] == ["cam"]
    rows = evaluate(EvalConfig(encoder="state", env=TOY, train_views="cam", eval_views="cam,cam@+30",
                               train_jitter="none", demos=10, episodes=6, budget=400, out=str(tmp_path / "eval")),
                    progress=False)  # fmt: skip
    assert [r["eval_view"] for r in rows] == ["cam", "cam@+30"]
    assert all(r["env"] == TOY and r["n"] == 6 for r in rows)
    assert rows[0]["success"] >= 0.5, rows  # the privileged state reaches the disc from any camera


def test_views_are_validated_against_the_task_not_a_backend():
    from mvbench.evaluation.evaluate import EvalConfig, plan

    with pytest.raises(MvbenchError, match="unknown train view 'front'; valid choices: cam"):
        plan(EvalConfig(encoder="state", env=TOY, train_views="front", eval_views="cam"))
    plan(EvalConfig(encoder="state", env=TOY, train_views="cam", eval_views="cam@+20"))


def _backend_names() -> set[str]:
    return {p.name for p in (REPO / "envs").iterdir() if p.is_dir() and (p / "__init__.py").exists()}


def _named(path: Path, names: set[str], root: Path = REPO) -> list[str]:
    """Backend names in ``path``'s imports and string constants (docstrings and comments may mention them)."""
    tree = ast.parse(path.read_text())
    docstrings = {id(n.body[0].value) for n in ast.walk(tree)
                  if isinstance(n, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and n.body
                  and isinstance(n.body[0], ast.Expr) and isinstance(n.body[0].value, ast.Constant)}  # fmt: skip
    hits = []
    for node in ast.walk(tree):
        texts = []
        if isinstance(node, ast.Import):
            texts = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            texts = [node.module or ""]
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docstrings:
            texts = [node.value]
        hits += [f"{path.relative_to(root)}:{node.lineno}: {t!r}" for t in texts
                 if any(n in t.lower().replace("-", "").split(".") or f"{n}." in t.lower() for n in names)]  # fmt: skip
    return hits


def test_no_module_outside_a_backend_folder_names_a_backend():
    names = _backend_names()
    assert "metaworld" in names
    files = [p for folder in ("mvbench", "encoders") for p in (REPO / folder).rglob("*.py")]
    files += [p for p in (REPO / "envs").glob("*.py")]
    hits = [h for p in files for h in _named(p, names)]
    assert not hits, "\n".join(hits)


def test_the_backend_check_sees_imports_and_strings_not_docstrings(tmp_path):
    f = tmp_path / "x.py"
    f.write_text('"""metaworld in a docstring is fine"""\n# and in a comment\n'
                 'from mvbench.envs.metaworld.tasks import TASKS\nX = "metaworld.env_dict"\n')
    assert [h.split(": ", 1)[1] for h in _named(f, {"metaworld"}, tmp_path)] == [
        "'mvbench.envs.metaworld.tasks'", "'metaworld.env_dict'"]
