"""The sweep config file: its schema, its validation, and its expansion into units of work.

    sweep = load_sweep("leaderboard/sweeps/smoke.yaml")   # every value checked, every cell planned
    sweep.units        # one Unit per (encoder, pretraining seed, pretraining budget, env)
    sweep.cells        # how many result files the sweep will have written

docs/sweeps.md documents the schema. A bad config raises :class:`~mvbench.errors.MvbenchError`
with one line that names the file, the key and the bad value, before anything is pretrained,
collected or written.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import yaml

from mvbench import checks
from mvbench.errors import MvbenchError, unknown
from mvbench.evaluation.closed_loop import SPLITS
from mvbench.evaluation.evaluate import EvalConfig, plan
from mvbench.sim.cameras import MAX_IMAGE_SIZE
from mvbench.sim.render import get_quality

#: Top-level keys: the lists the sweep crosses, where the results go, and settings shared by every cell.
LIST_KEYS = ("encoders", "envs", "pretrain_seeds", "seeds", "protocols", "evaluations")
SETTING_KEYS = ("demos", "episodes", "budget", "curve", "width", "quality", "prompt_views", "prompt_k", "split",
                "device")  # fmt: skip
TOP_KEYS = ("out", *LIST_KEYS, "pretrain_steps", "pair_seeds", "pretrain_on", "pretrain_per_task", *SETTING_KEYS)
#: ``pretrain_on``: ``per-task`` (each env's checkpoint pretrained on its own demos) or ``all`` (one checkpoint per
#: encoder, seed and budget, pretrained on the demos of every env of the sweep and evaluated on each: R3M's and
#: VC-1's setting, and the sweep's cost lever); an encoder that cannot pretrain on several tasks
#: (``multi_task = False``; none of mvbench's own) stays per task, as do the pretrained encoders listed in
#: ``pretrain_per_task`` (v2: ``supervised-state``, whose target is one task's privileged state).
PRETRAIN_ON = ("per-task", "all")
REQUIRED_KEYS = ("out", "encoders", "envs")
#: Keys of one entry of ``evaluations``: what the policy is trained on and what it is evaluated on (views,
#: jitters, camera conditioning, scenes), and for which of the sweep's encoders (``encoders``, default all: an
#: encoder that cannot encode a view, like mv-mae a view it was not pretrained on, gets an entry of its own
#: without it) and envs (``envs``, default all: a task whose train camera is another view gets its own entry).
EVALUATION_KEYS = ("train_views", "eval_views", "train_jitter", "eval_jitter", "condition", "train_scene", "eval_scene",
                   "encoders", "envs")  # fmt: skip


@dataclass
class Unit:
    """One unit of work: an encoder's checkpoint for one pretraining seed (None: nothing to pretrain) and
    budget, and every evaluation of it on one env. Units are independent: any worker may run them, in any
    order."""

    encoder: str
    pretrain_seed: int | None
    env: str
    configs: list[EvalConfig]
    """One per (evaluation, protocol); ``checkpoint`` is None: the worker resolves the default one."""
    cells: int
    pretrain_steps: int | None = None
    """The pretraining budget of the checkpoint (None: the encoder's CPU default, or nothing to pretrain)."""
    init_seed: int | None = None
    """The seed of an encoder built without a checkpoint (random-cnn's initialisation; None: its default)."""
    pretrain_envs: tuple[str, ...] | None = None
    """Multi-task (``pretrain_on: all``): the envs whose demos the one checkpoint is pretrained on; the unit then
    evaluates it on every env its configs name, and ``env`` reads ``all``. None: pretrained on ``env``'s own."""

    @property
    def pretrain_on(self) -> str | tuple[str, ...]:
        """What :func:`mvbench.train.quick.default_checkpoint` is given for this unit's checkpoint."""
        return self.pretrain_envs or self.env

    @property
    def name(self) -> str:
        steps = "" if self.pretrain_steps is None else f", {self.pretrain_steps} steps"
        seed = "" if self.pretrain_seed is None else f" (pretrain seed {self.pretrain_seed}{steps})"
        init = "" if self.init_seed is None else f" (init seed {self.init_seed})"
        seeds = self.configs[0].seeds if self.configs else [0]
        policy = f", policy seed {seeds[0]}" if len(seeds) == 1 and seeds != [0] else ""  # a paired run's
        where = f"{len(self.pretrain_envs)} tasks (pretrained on all)" if self.pretrain_envs else self.env
        return f"{self.encoder}{seed}{init} on {where}{policy}"


@dataclass
class Sweep:
    path: str
    out: str
    """Absolute, so that workers with another working directory write to the same place."""
    units: list[Unit]

    @property
    def cells(self) -> int:
        return sum(u.cells for u in self.units)


class _UniqueKeyLoader(yaml.SafeLoader):
    """YAML's safe loader, except that a key given twice is an error (YAML keeps the last one silently)."""

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                raise MvbenchError(f"key {key!r} is given twice (line {key_node.start_mark.line + 1})")
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


def _read(path: str) -> dict:
    p = Path(path)
    if not p.is_file():
        raise MvbenchError("does not exist" if not p.exists() else "is not a file")
    try:
        data = yaml.load(p.read_text(), Loader=_UniqueKeyLoader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark else ""
        raise MvbenchError(f"is not valid YAML{where}: {getattr(exc, 'problem', None) or exc}") from None
    if not isinstance(data, dict):
        raise MvbenchError(f"must be a mapping of keys ({', '.join(TOP_KEYS)}); got {type(data).__name__}")
    return data


def _keys(data: dict, known: tuple[str, ...], what: str = "key") -> None:
    for key in data:
        if key not in known:
            raise unknown(what, key, known)


def _list(key: str, value, example: str, check) -> list:
    """A non-empty YAML list of items that pass ``check``, without repeats (a repeated entry would be the
    same units or cells twice)."""
    if not isinstance(value, list) or not value:
        raise MvbenchError(f"{key} must be a non-empty list, e.g. {example}; got {value!r}")
    for i, item in enumerate(value):
        check(item)
        if item in value[:i]:
            raise MvbenchError(f"{key} repeats {item!r}; give each once")
    return value


def _names(key: str, value, example: str) -> list[str]:
    def check(item):
        if not isinstance(item, str) or not item:
            raise MvbenchError(f"{key} must be a list of names, e.g. {example}; got {item!r} in it")

    return _list(key, value, example, check)


def _seeds(key: str, value) -> list[int]:
    def check(item):
        if not checks.is_int(item) or item < 0:
            raise MvbenchError(f"{key} must be a list of integers >= 0, e.g. [0, 1, 2]; got {item!r} in it")

    return _list(key, value, "[0, 1, 2]", check)


def _budgets(key: str, value) -> list[int]:
    """Pretraining budgets: an integer >= 1, or a non-empty list of them (one unit each)."""

    def check(item):
        if not checks.is_int(item) or item < 1:
            raise MvbenchError(f"{key} must be an integer >= 1 or a list of them, e.g. 600 or [300, 600]; got {item!r}")

    return _list(key, value if isinstance(value, list) else [value], "[300, 600]", check)


def _pretrain_steps(value, encoders: list[str], pretrained: list[str]) -> dict[str, list[int]]:
    """``{encoder: [steps, ...]}`` from ``{encoder: steps or [steps, ...]}``, for pretrained encoders of the sweep."""
    if not isinstance(value, dict) or not value:
        raise MvbenchError("pretrain_steps must be a mapping of encoder id to steps, e.g. {vipila: 600} or "
                           f"{{vipila: [300, 600, 1200]}}; got {value!r}")  # fmt: skip
    for encoder in value:
        if encoder not in encoders:
            raise MvbenchError(f"pretrain_steps: {unknown('encoder', encoder, encoders)}")
        if encoder not in pretrained:
            raise MvbenchError(f"pretrain_steps: encoder {encoder!r} has nothing to pretrain; give steps only for "
                               f"pretrained encoders ({', '.join(pretrained) or 'none in encoders'})")  # fmt: skip
    return {encoder: _budgets(f"pretrain_steps.{encoder}", steps) for encoder, steps in value.items()}


def _views(key: str, value) -> str:
    """A view-set list as ``mvbench evaluate`` takes it: ``"front,front@+30"`` or ``[front, front@+30]``."""
    if isinstance(value, str) and value.strip():
        return value
    if isinstance(value, list) and value and all(isinstance(v, str) and v.strip() for v in value):
        return ",".join(value)
    raise MvbenchError(f"{key} must be view sets, e.g. 'front,front@+30' or [front, front@+30]; got {value!r}")


def _string(key: str, value) -> str:
    if not isinstance(value, str) or not value:
        raise MvbenchError(f"{key} must be a string; got {value!r}")
    return value


def _demos(value, envs: list[str]) -> int | dict[str, int]:
    """``demos``: one count for every env, or a mapping of env id to its count (tasks need their own: the
    admission table's), with an optional ``default`` for the envs it leaves out."""
    if not isinstance(value, dict):
        return checks.positive_int("demos", value)
    for key, n in value.items():
        if key != "default" and key not in envs:
            raise MvbenchError(f"demos: {unknown('env id', key, [*envs, 'default'])} (the sweep's envs, or default)")
        checks.positive_int(f"demos.{key}", n)
    missing = [e for e in envs if e not in value and "default" not in value]
    if missing:
        raise MvbenchError(f"demos gives no count for {missing[0]!r}; give every env one, or a default")
    return dict(value)


def _env_settings(settings: dict, env: str) -> dict:
    """The shared settings as one env's cells take them (``demos`` per env)."""
    demos = settings["demos"]
    return {**settings, "demos": demos.get(env, demos.get("default")) if isinstance(demos, dict) else demos}


def _settings(data: dict) -> dict:
    """The shared EvalConfig settings, each checked under its YAML name (plan() would name a CLI flag)."""
    d = EvalConfig(encoder="")
    s = {k: data.get(k, getattr(d, k)) for k in SETTING_KEYS}
    s["demos"] = _demos(s["demos"], data["envs"])
    for key in ("episodes", "prompt_k"):
        checks.positive_int(key, s[key])
    checks.positive_int("width", s["width"], MAX_IMAGE_SIZE)
    if s["budget"] is not None:
        checks.positive_int("budget", s["budget"])
    checks.non_negative_int("curve", s["curve"])
    get_quality(_string("quality", s["quality"]))
    if _string("split", s["split"]) not in SPLITS:
        raise unknown("split", s["split"], SPLITS)
    s["prompt_views"] = _views("prompt_views", s["prompt_views"])
    return s


def _evaluations(value, encoders: list[str], envs: list[str]) -> list[dict]:
    """Each entry with the EvalConfig defaults filled in for the keys it leaves out (views left out: each
    env's own, ``TaskSpec.train_views`` / ``eval_views``; ``encoders`` left out: all of the sweep's)."""

    def check(entry):
        if not isinstance(entry, dict):
            raise MvbenchError(f"evaluations must be a list of mappings of {', '.join(EVALUATION_KEYS)}; got {entry!r}")

    d, out = EvalConfig(encoder=""), []
    for i, entry in enumerate(_list("evaluations", value, "[{train_views: front, eval_views: 'front,left'}]", check)):
        where = f"evaluations[{i}]"
        try:
            _keys(entry, EVALUATION_KEYS)
        except MvbenchError as exc:
            raise MvbenchError(f"{where}: {exc}") from None
        ev = {k: entry.get(k, getattr(d, k)) for k in EVALUATION_KEYS if k not in ("encoders", "envs")}
        ev["encoders"] = entry.get("encoders", encoders)
        for e in _names(f"{where}.encoders", ev["encoders"], f"[{encoders[0]}]"):
            if e not in encoders:
                raise MvbenchError(f"{where}.encoders: {unknown('encoder', e, encoders)} (the sweep's encoders)")
        ev["envs"] = entry.get("envs", envs)
        for e in _names(f"{where}.envs", ev["envs"], f"[{envs[0]}]"):
            if e not in envs:
                raise MvbenchError(f"{where}.envs: {unknown('env id', e, envs)} (the sweep's envs)")
        for k in ("train_views", "eval_views"):  # left out: the task's own (plan() resolves it per env)
            if k in entry:
                ev[k] = _views(f"{where}.{k}", ev[k])
        for k in ("train_jitter", "eval_jitter", "condition", "train_scene", "eval_scene"):
            _string(f"{where}.{k}", ev[k])
        out.append(ev)
    for e in encoders:
        if not any(e in ev["encoders"] for ev in out):
            raise MvbenchError(f"encoder {e!r} is in no entry of evaluations; add it to one entry's encoders")
    for e in envs:
        if not any(e in ev["envs"] for ev in out):
            raise MvbenchError(f"env {e!r} is in no entry of evaluations; add it to one entry's envs")
    return out


def _unit(encoder: str, pretrain_seed: int | None, pretrain_steps: int | None, env: str, data: dict,
          evaluations: list[dict], settings: dict, seeds: list[int], init_seed: int | None = None) -> Unit:  # fmt: skip
    """The unit's EvalConfigs (policy seeds ``seeds``), each validated by plan(); two evaluations may not share
    a cell."""
    configs, cells, seen = [], 0, {}
    for i, entry in enumerate(evaluations):
        if encoder not in entry["encoders"] or env not in entry["envs"]:
            continue
        ev = {k: v for k, v in entry.items() if k not in ("encoders", "envs")}
        for protocol in data["protocols"]:
            cfg = EvalConfig(encoder=encoder, checkpoint=None, env=env, protocol=protocol, seeds=list(seeds),
                             out=data["out"], threads=1, init_seed=init_seed, **ev,
                             **_env_settings(settings, env))  # fmt: skip
            try:
                p = plan(cfg)
            except MvbenchError as exc:
                raise MvbenchError(f"evaluations[{i}] with encoder {encoder!r}, env {env!r}, protocol {protocol!r}: "
                                   f"{exc}") from None  # fmt: skip
            for vs in p.eval_sets:  # the same cell twice would be counted twice and computed by two units
                key = (protocol, tuple(p.train_sets), cfg.train_jitter, cfg.eval_jitter, cfg.condition, cfg.train_scene,
                       cfg.eval_scene, vs)  # fmt: skip
                if key in seen:
                    raise MvbenchError(f"evaluations[{seen[key]}] and evaluations[{i}] both evaluate view set "
                                       f"{vs.label!r} (same train views and jitters); give each cell once")  # fmt: skip
                seen[key] = i
            configs.append(cfg)
            cells += len(p.eval_sets) * len(cfg.seeds) * max(1, len(p.prompt_views))
    return Unit(encoder, pretrain_seed, env, configs, cells, pretrain_steps, init_seed)


def _runs(encoder: str, data: dict, pretrained: list[str]) -> list[tuple[int | None, int | None, list[int]]]:
    """(pretraining seed, init seed, policy seeds) of each of ``encoder``'s units.

    Crossed (the default): every pretraining seed with every policy seed; an encoder with nothing to pretrain
    has one unit with every policy seed. Paired (``pair_seeds: true``): run i is (``pretrain_seeds[i]``,
    ``seeds[i]``), so that each run varies both; an encoder with nothing to pretrain whose constructor takes a
    ``seed`` (random-cnn) has its initialisation seeded by ``pretrain_seeds[i]`` in run i, others one unit with
    every policy seed."""
    if encoder in pretrained:
        if data["pair_seeds"]:
            return [(ps, None, [s]) for ps, s in zip(data["pretrain_seeds"], data["seeds"], strict=True)]
        return [(ps, None, list(data["seeds"])) for ps in data["pretrain_seeds"]]
    if data["pair_seeds"] and _takes_seed(encoder):
        return [(None, ps, [s]) for ps, s in zip(data["pretrain_seeds"], data["seeds"], strict=True)]
    return [(None, None, list(data["seeds"]))]


def _takes_seed(encoder: str) -> bool:
    import inspect

    from mvbench.encoders.registry import encoder_class

    return "seed" in inspect.signature(encoder_class(encoder).__init__).parameters


def _parse(path: str, data: dict) -> Sweep:
    from mvbench.encoders.registry import encoder_class
    from mvbench.envs.registry import TASKS
    from mvbench.evaluation.policies import DEFAULT_PROTOCOL, policy_class
    from mvbench.train.quick import needs_checkpoint

    _keys(data, TOP_KEYS)
    for key in REQUIRED_KEYS:
        if key not in data:
            raise MvbenchError(f"the key {key!r} is required (required: {', '.join(REQUIRED_KEYS)})")
    out = checks.out_dir("out", _string("out", data["out"]))
    data = {"pretrain_seeds": [0], "seeds": [0], "protocols": [DEFAULT_PROTOCOL], "evaluations": [{}], **data,
            "out": os.path.abspath(out)}  # fmt: skip
    for e in _names("encoders", data["encoders"], "[state, random-cnn]"):
        try:
            encoder_class(e)
        except MvbenchError as exc:
            raise MvbenchError(f"encoders: {exc}") from None
    for e in _names("envs", data["envs"], "[MultiView-Reach-v0]"):
        if e not in TASKS:
            raise MvbenchError(f"envs: {unknown('env id', e, TASKS)}")
    for p in _names("protocols", data["protocols"], "[bc]"):
        try:
            policy_class(p)
        except MvbenchError as exc:
            raise MvbenchError(f"protocols: {exc}") from None
    _seeds("pretrain_seeds", data["pretrain_seeds"])
    _seeds("seeds", data["seeds"])
    data.setdefault("pair_seeds", False)
    if not isinstance(data["pair_seeds"], bool):
        raise MvbenchError(f"pair_seeds must be true or false; got {data['pair_seeds']!r}")
    if data["pair_seeds"] and len(data["pretrain_seeds"]) != len(data["seeds"]):
        raise MvbenchError(f"pair_seeds pairs pretrain_seeds[i] with seeds[i]: give as many of each; got "
                           f"{len(data['pretrain_seeds'])} pretrain_seeds and {len(data['seeds'])} seeds")  # fmt: skip
    pretrained = [e for e in data["encoders"] if needs_checkpoint(e)]
    budgets = _pretrain_steps(data["pretrain_steps"], data["encoders"], pretrained) if "pretrain_steps" in data else {}
    pretrain_on = data.get("pretrain_on", "per-task")
    if pretrain_on not in PRETRAIN_ON:
        raise unknown("pretrain_on", pretrain_on, PRETRAIN_ON)
    per_task = data.get("pretrain_per_task", [])
    if not isinstance(per_task, list) or not all(isinstance(e, str) for e in per_task):
        raise MvbenchError(f"pretrain_per_task must be a list of encoder ids; got {per_task!r}")
    for e in per_task:
        if e not in pretrained:
            raise unknown("encoder in pretrain_per_task (the sweep's pretrained encoders)", e, pretrained)
    multi = [e for e in pretrained if pretrain_on == "all" and e not in per_task
             and getattr(encoder_class(e), "multi_task", True)]  # fmt: skip
    evaluations, settings = _evaluations(data["evaluations"], data["encoders"], data["envs"]), _settings(data)
    # Seed-major order: the encoders with nothing to pretrain first, then every pretrained encoder's units of
    # the first pretraining seed, then of the next, so that a sweep stopped part-way (it runs over days) has
    # every encoder at the same number of pretraining seeds, and its table is a fair, smaller one.
    runs = {e: _runs(e, data, pretrained) for e in data["encoders"]}
    units = [
        _unit(encoder, ps, steps, env, data, evaluations, settings, seeds, init)
        for phase in [None, *range(len(data["pretrain_seeds"]))]
        for encoder in data["encoders"]
        for i, (ps, init, seeds) in enumerate(runs[encoder])
        if (phase is None) == (encoder not in pretrained) and (phase is None or i == phase)
        for steps in budgets.get(encoder, [None])  # None: the encoder's CPU default
        for env in data["envs"]
    ]
    units = [u for u in units if u.configs]  # an (encoder, env) that no evaluation entry covers has no unit
    if multi and len(data["envs"]) > 1:
        units = _merge_multi_task(units, multi, tuple(data["envs"]))
    return Sweep(path, data["out"], units)


def _merge_multi_task(units: list[Unit], multi: list[str], envs: tuple[str, ...]) -> list[Unit]:
    """One unit per (encoder, pretraining seed, budget) of the multi-task encoders, holding every env's configs:
    one worker pretrains the shared checkpoint once, instead of several waiting on its lock."""
    out: list[Unit] = []
    merged: dict[tuple, Unit] = {}
    for u in units:
        if u.encoder not in multi:
            out.append(u)
            continue
        key = (u.encoder, u.pretrain_seed, u.pretrain_steps)
        if key not in merged:
            merged[key] = Unit(u.encoder, u.pretrain_seed, "all", [], 0, u.pretrain_steps, u.init_seed, envs)
            out.append(merged[key])
        merged[key].configs.extend(u.configs)
        merged[key].cells += u.cells
    return out


def load_sweep(path: str | os.PathLike) -> Sweep:
    """Read, validate and expand a sweep config; every unit's every EvalConfig has passed ``plan()``.

    Raises:
        MvbenchError: one line, ``PATH: what is wrong``; nothing has been written.
    """
    try:
        return _parse(str(path), _read(str(path)))
    except MvbenchError as exc:
        raise MvbenchError(f"sweep config {str(path)!r}: {exc}") from None
