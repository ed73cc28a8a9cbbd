"""What keeps a result, a checkpoint or a cached feature from going stale: identities and checkpoint checks.

Everything that changes a number is in the key it is stored under: the policy's settings, the
encoder's and the policy's ``code_version``, ``HARNESS_VERSION`` (cells, default checkpoints, demos,
features); a checkpoint is named by the hash of the weights actually loaded; a broken checkpoint is
one clear error. The guard at the end makes every code change that could move a number ask for a
version decision.
"""

from __future__ import annotations

import hashlib
import inspect
import io
import json
import os
import tokenize
from pathlib import Path

import pytest
import torch

from mvbench import versions
from mvbench.encoders.base import LatentActionEncoder
from mvbench.errors import MvbenchError

ENV = "MultiView-Reach-v0"
REPO = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.usefixtures("mvbench_cache")


def _tiny(tmp_path, **kw):
    from mvbench.evaluation.evaluate import EvalConfig

    base = dict(encoder="state", env=ENV, train_views="front", eval_views="front,front@+30", demos=3, episodes=2,
                budget=200, out=str(tmp_path))  # fmt: skip
    return EvalConfig(**{**base, **kw})


def _hashes(tmp_path, **kw) -> list[str]:
    from mvbench.evaluation.evaluate import cells, plan
    from mvbench.evaluation.frozen import load_frozen

    cfg = _tiny(tmp_path, **kw)
    encoder = load_frozen(cfg.encoder)
    return [c.hash for c in cells(plan(cfg), type(encoder), encoder.weights_hash)]


def _with_default(monkeypatch, cls, name, value) -> None:
    """Change the default of constructor argument ``name`` of ``cls`` (as an edit of the code would)."""
    params = inspect.signature(cls.__init__).parameters.values()
    defaults = tuple(value if p.name == name else p.default for p in params if p.default is not p.empty)
    monkeypatch.setattr(cls.__init__, "__defaults__", defaults)


# ------------------------------------------------------------------------------------ cell identity
def test_cell_hash_covers_policy_settings_and_code_versions(tmp_path, monkeypatch):
    from mvbench.encoders.baselines import StateEncoder
    from mvbench.evaluation.policies.bc import BCPolicy

    base = _hashes(tmp_path)
    assert base == _hashes(tmp_path)  # stable
    with monkeypatch.context() as m:
        _with_default(m, BCPolicy, "lr", 3e-4)  # a policy setting
        assert not set(_hashes(tmp_path)) & set(base)
    with monkeypatch.context() as m:
        m.setattr(BCPolicy, "code_version", 99, raising=False)
        assert not set(_hashes(tmp_path)) & set(base)
    with monkeypatch.context() as m:
        m.setattr(StateEncoder, "code_version", 99, raising=False)
        assert not set(_hashes(tmp_path)) & set(base)
    with monkeypatch.context() as m:
        m.setattr(versions, "HARNESS_VERSION", 99, raising=False)
        assert not set(_hashes(tmp_path)) & set(base)
    assert not set(_hashes(tmp_path, threads=2)) & set(base)  # the policy's weights depend on it
    assert _hashes(tmp_path, threads=1) == _hashes(tmp_path) == base


@pytest.mark.parametrize("protocol", ["bc", "diffusion", "latent-prompt"])
def test_default_config_is_what_a_default_policy_reports(protocol):
    from mvbench.evaluation.policies import policy_class

    cls = policy_class(protocol)
    assert cls.default_config() == cls(obs_dim=3, proprio_dim=2, action_dim=4).config()


def test_numbers_do_not_depend_on_the_version_bookkeeping():
    """default_config reads signatures only: building the identity draws no random numbers."""
    from mvbench.evaluation.policies.diffusion import DiffusionPolicy

    torch.manual_seed(0)
    before = torch.rand(3)
    torch.manual_seed(0)
    DiffusionPolicy.default_config()
    assert torch.equal(torch.rand(3), before)


@pytest.mark.integration  # a whole run (7-13 s): out of the 5-minute default lane
def test_the_policy_trained_is_the_one_in_the_identity(tmp_path, monkeypatch):
    from mvbench.evaluation.evaluate import evaluate
    from mvbench.evaluation.policies.bc import BCPolicy

    _with_default(monkeypatch, BCPolicy, "batch_size", 64)
    (row,) = evaluate(_tiny(tmp_path, eval_views="front", episodes=1, budget=20), progress=False)
    assert row["config"]["policy_config"]["batch_size"] == 64
    (meta,) = (tmp_path / "policies").glob("*.json")
    assert json.loads(meta.read_text())["config"] == row["config"]["policy_config"]
    for key in ("encoder_version", "policy_version", "harness_version"):
        assert row[key] == row["config"][key]


# ------------------------------------------------------------------------------------ cache keys
def _no_work(monkeypatch):
    """demo_set without collecting or re-rendering anything: only its cache keys are under test."""
    import mvbench.data.demo_sets as demo_sets

    monkeypatch.setattr(demo_sets, "collect", lambda *a, **k: None)
    monkeypatch.setattr(demo_sets, "rerender", lambda *a, **k: None)


def test_demo_sets_are_keyed_by_harness_version(monkeypatch):
    from mvbench.data.demo_sets import demo_set

    _no_work(monkeypatch)
    before = demo_set(ENV, 3, ["front"], progress=False)
    monkeypatch.setattr(versions, "HARNESS_VERSION", 99, raising=False)
    assert demo_set(ENV, 3, ["front"], progress=False) != before


def test_features_are_recomputed_after_a_code_version_bump(monkeypatch):
    import mvbench.evaluation.features as features
    from mvbench.data.demo_sets import demo_set
    from mvbench.encoders.baselines import RandomCNNEncoder
    from mvbench.evaluation.frozen import load_frozen

    root = demo_set(ENV, 3, ["front"], "none", progress=False)
    enc = load_frozen("random-cnn")
    features.episode_features(enc, root, ("front",), progress=False)
    calls = []
    real = features.encode_frames
    monkeypatch.setattr(features, "encode_frames", lambda *a: calls.append(1) or real(*a))
    features.episode_features(enc, root, ("front",), progress=False)
    assert not calls  # cached
    with monkeypatch.context() as m:
        m.setattr(RandomCNNEncoder, "code_version", 99, raising=False)
        features.episode_features(enc, root, ("front",), progress=False)
    assert calls, "a new encoder code version must not reuse the old features"
    calls.clear()
    monkeypatch.setattr(versions, "HARNESS_VERSION", 99, raising=False)
    features.episode_features(enc, root, ("front",), progress=False)
    assert calls, "a new harness version must not reuse the old features"


class FakeLatent(LatentActionEncoder):
    """A latent-action encoder whose latent is the mean frame difference (cheap; counts its calls)."""

    id = "fake-latent"
    feature_dim, latent_dim = 1, 3
    calls = 0

    def latent_action(self, o_t, o_t_plus_k, view):
        FakeLatent.calls += 1
        d = torch.as_tensor(o_t_plus_k, dtype=torch.float32) - torch.as_tensor(o_t, dtype=torch.float32)
        return d.mean(dim=(1, 2))


def test_latents_are_recomputed_after_a_code_version_bump(monkeypatch):
    from mvbench.data.demo_sets import demo_set
    from mvbench.evaluation.features import episode_latents

    root = demo_set(ENV, 3, ["front"], "none", progress=False)
    enc = FakeLatent()
    enc.weights_hash = "f" * 64
    first = episode_latents(enc, root, "front", 4, progress=False)
    n = FakeLatent.calls
    episode_latents(enc, root, "front", 4, progress=False)
    assert FakeLatent.calls == n  # cached
    monkeypatch.setattr(FakeLatent, "code_version", 99, raising=False)
    again = episode_latents(enc, root, "front", 4, progress=False)
    assert FakeLatent.calls > n and all((a == b).all() for a, b in zip(first, again, strict=True))


def test_default_checkpoints_are_keyed_by_code_versions(tmp_path, monkeypatch):
    import mvbench.data.demo_sets
    import mvbench.train.pretrain
    import mvbench.train.quick
    from mvbench.encoders.mae import MAEEncoder
    from mvbench.train.quick import default_checkpoint

    monkeypatch.setattr(mvbench.data.demo_sets, "demo_set", lambda *a, **k: tmp_path / "data")
    monkeypatch.setattr(mvbench.train.pretrain, "pretrain", lambda cfg, progress=True: Path(cfg.out))
    base = default_checkpoint("mae", ENV, progress=False)
    assert default_checkpoint("mae", ENV, progress=False) == base
    with monkeypatch.context() as m:
        m.setattr(MAEEncoder, "code_version", 99, raising=False)
        assert default_checkpoint("mae", ENV, progress=False) != base
    with monkeypatch.context() as m:
        m.setattr(versions, "HARNESS_VERSION", 99, raising=False)
        assert default_checkpoint("mae", ENV, progress=False) != base
    with monkeypatch.context() as m:
        m.setattr(mvbench.train.quick, "PRETRAIN_THREADS", 3)
        assert default_checkpoint("mae", ENV, progress=False) != base


def test_default_checkpoints_pretrain_on_a_fixed_thread_count(tmp_path, monkeypatch):
    import mvbench.data.demo_sets
    import mvbench.train.pretrain
    from mvbench.train.quick import PRETRAIN_THREADS, default_checkpoint

    got = []
    monkeypatch.setattr(mvbench.data.demo_sets, "demo_set", lambda *a, **k: tmp_path / "data")
    monkeypatch.setattr(mvbench.train.pretrain, "pretrain", lambda cfg, progress=True: got.append(cfg.threads) or Path(cfg.out))
    default_checkpoint("mae", ENV, progress=False)
    assert got == [PRETRAIN_THREADS] == [2]


# ------------------------------------------------------------------------------------ missing cells
def test_a_planned_cell_without_a_result_is_reported(tmp_path):
    from mvbench.evaluation.evaluate import MissingCellsError, _collect_rows, cells, plan
    from mvbench.evaluation.frozen import load_frozen
    from mvbench.evaluation.results import ROW_FIELDS, write_row

    encoder = load_frozen("state")
    planned = cells(plan(_tiny(tmp_path)), type(encoder), encoder.weights_hash)
    assert [c.label for c in planned] == ["front", "front@+30"]
    write_row(tmp_path, {**dict.fromkeys(ROW_FIELDS), "cell_hash": planned[0].hash})
    # front@+30's process died before writing: no result file, and its lock is free.
    with pytest.raises(MissingCellsError, match=r"1 of 2 planned cells have no result.*front@\+30 seed 0") as exc:
        _collect_rows(tmp_path, planned)
    assert "run the same command again" in str(exc.value) and "\n" not in str(exc.value)
    assert [r["cell_hash"] for r in exc.value.rows] == [planned[0].hash]
    assert exc.value.missing == [planned[1]]


# ------------------------------------------------------------------------------------ checkpoints
def _ckpt(tmp_path, seed=0, name="ckpt") -> Path:
    from mvbench.encoders.registry import build_encoder
    from mvbench.encoders.weights import save_encoder

    return save_encoder(build_encoder("random-cnn", seed=seed), tmp_path / name)


def _one_line_error(path, match, **kw) -> str:
    from mvbench.encoders.weights import load_encoder

    with pytest.raises(MvbenchError, match=match) as exc:
        load_encoder(path, **kw)
    text = str(exc.value)
    assert "\n" not in text
    return text


def test_the_weights_hash_is_of_the_weights_loaded(tmp_path):
    from mvbench.encoders.weights import load_encoder

    ckpt = _ckpt(tmp_path)
    old = load_encoder(ckpt).weights_hash
    other = _ckpt(tmp_path, seed=1, name="other")
    (ckpt / "model.safetensors").write_bytes((other / "model.safetensors").read_bytes())
    # config.json still records the old weights: refused, naming both hashes, not cited under the old one
    text = _one_line_error(ckpt, r"model\.safetensors' has SHA-256 .*config\.json' records")
    assert old[:12] in text
    # the same weights with a config that records them: a new hash, the SHA-256 of the bytes loaded
    cfg = json.loads((ckpt / "config.json").read_text())
    real = hashlib.sha256((ckpt / "model.safetensors").read_bytes()).hexdigest()
    (ckpt / "config.json").write_text(json.dumps({**cfg, "weights_hash": real}))
    assert load_encoder(ckpt).weights_hash == real != old


@pytest.mark.parametrize(
    ("edit", "value", "match"),
    [
        ("text", "{not json", r"config\.json.*not valid JSON"),
        ("text", "[1, 2]", r"config\.json.*not an mvbench encoder checkpoint"),
        ("replace", {"architectures": ["BertModel"], "model_type": "bert"}, r"config\.json.*not an mvbench encoder"),
        ("replace", {"env": ENV, "views": ["front"], "width": 64}, r"config\.json.*not an mvbench encoder"),
        ("drop", "weights_hash", r"config\.json.*lacks 'weights_hash'"),
        ("drop", "image_size", r"config\.json.*lacks 'image_size'"),
        ("merge", {"id": "no-such-encoder"}, r"config\.json.*unknown encoder 'no-such-encoder'"),
        ("merge", {"config": [16, 32]}, r"config\.json.*'config' must be an object"),
        ("merge", {"image_size": "64"}, r"config\.json.*'image_size' must be an integer"),
    ],
)
def test_a_broken_config_is_one_clear_error(tmp_path, edit, value, match):
    ckpt = _ckpt(tmp_path)
    path = ckpt / "config.json"
    good = json.loads(path.read_text())
    text = {"text": lambda: value, "replace": lambda: json.dumps(value),
            "merge": lambda: json.dumps({**good, **value}),
            "drop": lambda: json.dumps({k: v for k, v in good.items() if k != value})}[edit]()  # fmt: skip
    path.write_text(text)
    assert str(path) in _one_line_error(ckpt, match)


def test_a_pickle_named_model_safetensors_is_refused(tmp_path):
    ckpt = _ckpt(tmp_path)
    weights = ckpt / "model.safetensors"
    torch.save({"w": torch.zeros(3)}, weights)  # a pickle (zip) under the safetensors name
    assert str(weights) in _one_line_error(ckpt, r"model\.safetensors.*not a safetensors file")
    weights.write_bytes(b"\x80\x04K\x01.")  # a bare protocol-4 pickle
    _one_line_error(ckpt, r"not a safetensors file")


def test_a_checkpoint_of_another_encoder_is_refused(tmp_path):
    _one_line_error(_ckpt(tmp_path), r"config\.json.* holds encoder 'random-cnn', not 'pixels'", expect_id="pixels")


# ------------------------------------------------------------------------------------ the version guard
#: Code whose edits can change a number, and the version that must move when one does.
GUARDED = {
    "encoders": "the code_version of every encoder class whose features or pretrained weights it changes",
    "mvbench/evaluation/policies": "the code_version of the policy class(es) whose trained policies it changes",
    "harness": "HARNESS_VERSION in mvbench/versions.py (demos, rendering, features, pretraining, evaluation)",
}
_NOT_NUMBERS = {"encoders/__init__.py", "encoders/registry.py", "encoders/check.py", "encoders/weights.py",
                "mvbench/evaluation/policies/__init__.py"}  # fmt: skip
_HARNESS = ["mvbench/" + m + ".py" for m in ("sim/cameras", "evaluation/closed_loop", "evaluation/env_threads", "data/collect", "data/dataset",
                                             "data/demos", "data/demo_sets", "evaluation/evaluate", "evaluation/features", "evaluation/frozen",
                                             "sim/jitter", "train/pretrain", "train/quick", "sim/render",
                                             "sim/render_model")] + sorted(  # every env's code, whatever the backend
    p.relative_to(REPO).as_posix() for p in (REPO / "envs").rglob("*.py") if p.name not in ("__init__.py", "registry.py"))
MANIFEST = Path(__file__).parent / "golden" / "code_versions.json"
RECORD = "MVBENCH_RECORD_CODE_VERSIONS"


def _guarded_files() -> dict[str, str]:
    files = {}
    for folder in ("encoders", "mvbench/evaluation/policies"):
        for p in sorted((REPO / folder).glob("*.py")):
            rel = p.relative_to(REPO).as_posix()
            if rel not in _NOT_NUMBERS:
                files[rel] = folder
    return files | dict.fromkeys(_HARNESS, "harness")


def code_fingerprint(path: Path) -> str:
    """sha256 of a module's tokens without comments, docstrings, blank lines or layout: a comment or
    docstring edit, or a reformat, keeps it; any change to the code itself moves it."""
    layout = {tokenize.INDENT, tokenize.DEDENT}
    kept, line = [], []
    for tok in tokenize.generate_tokens(io.StringIO(path.read_text()).readline):
        if tok.type in (tokenize.COMMENT, tokenize.NL, tokenize.ENDMARKER):
            continue
        if tok.type != tokenize.NEWLINE:
            line.append(tok)
            continue
        if all(t.type in layout | {tokenize.STRING} for t in line):  # a docstring (or bare string) statement
            kept += [tokenize.tok_name[t.type] for t in line if t.type in layout]
        else:
            kept += [tokenize.tok_name[t.type] if t.type in layout else t.string for t in line] + ["NEWLINE"]
        line = []
    kept += [tokenize.tok_name[t.type] for t in line]  # the DEDENTs at the end of the file
    return hashlib.sha256(" ".join(kept).encode()).hexdigest()[:16]


def _versions() -> dict:
    from mvbench.encoders.registry import BUILTIN, encoder_class
    from mvbench.evaluation.policies import PROTOCOLS, policy_class
    from mvbench.versions import code_version

    return {"harness": versions.HARNESS_VERSION,
            "encoders": {e: code_version(encoder_class(e)) for e in sorted(BUILTIN)},
            "policies": {p: code_version(policy_class(p)) for p in sorted(PROTOCOLS)}}  # fmt: skip


def _current() -> dict:
    return {"versions": _versions(), "code": {f: code_fingerprint(REPO / f) for f in sorted(_guarded_files())}}


def test_fingerprint_ignores_comments_docstrings_and_layout(tmp_path):
    a, b, c = tmp_path / "a.py", tmp_path / "b.py", tmp_path / "c.py"
    a.write_text('"""Doc."""\n\ndef f(x):\n    """Doc."""\n    return g(x, 1)  # why\n')
    b.write_text('"""Other doc,\nreflowed."""\n\n\ndef f(x):\n    # a comment\n    return g(x,\n             1)\n')
    c.write_text('"""Doc."""\n\ndef f(x):\n    """Doc."""\n    return g(x, 2)\n')
    assert code_fingerprint(a) == code_fingerprint(b) != code_fingerprint(c)


def test_every_builtin_encoder_and_protocol_declares_its_code_version():
    from mvbench.encoders.registry import BUILTIN, encoder_class
    from mvbench.evaluation.policies import PROTOCOLS, policy_class

    classes = [encoder_class(e) for e in BUILTIN] + [policy_class(p) for p in PROTOCOLS]
    undeclared = [c.__name__ for c in classes if "code_version" not in vars(c)]
    assert not undeclared, f"set code_version on {undeclared}"


def test_code_changes_come_with_a_version_decision():
    """Fails when guarded code changed since tests/golden/code_versions.json was recorded.

    If the change can move a number, bump the version named in the message (so old cells, checkpoints
    and features are not reused); either way re-record with
    ``MVBENCH_RECORD_CODE_VERSIONS=1 python -m pytest -q tests/test_identity.py -k version_decision``
    and commit the manifest with the change, where a reviewer sees whether a version moved.
    """
    now = _current()
    if os.environ.get(RECORD):
        MANIFEST.write_text(json.dumps(now, indent=2, sort_keys=True) + "\n")
        return
    assert MANIFEST.exists(), f"no {MANIFEST.name}: record it with {RECORD}=1"
    was = json.loads(MANIFEST.read_text())
    files = _guarded_files()
    changed = sorted(f for f in set(now["code"]) | set(was["code"]) if now["code"].get(f) != was["code"].get(f))
    hints = sorted({GUARDED[files.get(f, "harness")] for f in changed})
    assert not changed and now["versions"] == was["versions"], (
        f"changed since {MANIFEST.name} was recorded: {', '.join(changed) or 'versions only'}. If a number can "
        f"change, bump {'; '.join(hints) or 'nothing more'}; then re-record: {RECORD}=1 python -m pytest -q "
        f"tests/test_identity.py -k version_decision"
    )

