"""A command's options are its config's fields (mvbench/cli_args.py): one line in the dataclass is the flag,
its help, its default and its conversion; and ``mvbench ls`` columns fit their longest id."""

from __future__ import annotations

import argparse
import dataclasses
import re
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from mvbench.cli import build_parser, main
from mvbench.cli_args import INTS, KEY, NAMES, add_options, not_an_option, option, options, to_config
from mvbench.data.collect import CollectConfig
from mvbench.diagnostics.bench import BenchConfig
from mvbench.diagnostics.probe import ProbeConfig
from mvbench.diagnostics.rollout import RenderConfig
from mvbench.errors import MvbenchError
from mvbench.evaluation.evaluate import EvalConfig
from mvbench.evaluation.sweep import SweepOptions
from mvbench.train.pretrain import PretrainConfig

ROOT = Path(__file__).resolve().parents[1]

# command -> (its config, argv for its required options, the same as config fields)
COMMANDS = {
    "evaluate": (EvalConfig, ["--encoder", "random-cnn"], {"encoder": "random-cnn"}),
    "collect": (CollectConfig, ["--out", "data/x"], {"out": "data/x"}),
    "pretrain": (PretrainConfig, ["--encoder", "mae", "--dataset", "d", "--out", "o"],
                 {"encoder": "mae", "dataset": "d", "out": "o"}),
    "probe": (ProbeConfig, ["--encoder", "random-cnn"], {"encoder": "random-cnn"}),
    "render": (RenderConfig, [], {}),
    "bench": (BenchConfig, [], {}),
    "sweep": (SweepOptions, ["smoke.yaml"], {"config": "smoke.yaml"}),
}  # fmt: skip
# the fields that are not options, each set by an explicit option in mvbench/cli.py or from Python only
NOT_OPTIONS = {("evaluate", "checkpoint"), ("collect", "env_kwargs"), ("pretrain", "encoder_config")}


@pytest.fixture(scope="module")
def subparsers() -> dict[str, argparse.ArgumentParser]:
    p = build_parser()
    return next(a for a in p._actions if isinstance(a, argparse._SubParsersAction)).choices


def _by_dest(sp: argparse.ArgumentParser) -> dict[str, argparse.Action]:
    return {a.dest: a for a in sp._actions}


@pytest.mark.parametrize("command", COMMANDS)
def test_every_config_field_is_an_option_but_the_documented_exclusions(command, subparsers):
    cls = COMMANDS[command][0]
    actions = _by_dest(subparsers[command])
    for f in dataclasses.fields(cls):
        why = f.metadata.get(KEY) and f.metadata[KEY].excluded
        if (command, f.name) in NOT_OPTIONS:
            assert why, f"{cls.__name__}.{f.name} is listed as not an option but has no not_an_option(why)"
        else:
            assert not why, f"{cls.__name__}.{f.name} is not an option ({why}): list it in NOT_OPTIONS"
            assert f.name in actions, f"{cls.__name__}.{f.name} has no option in `mvbench {command}`"


@pytest.mark.parametrize("command", COMMANDS)
def test_the_command_line_defaults_are_the_configs(command, subparsers):
    """Nothing given but the required options: the config is the dataclass's own defaults, field for field."""
    cls, argv, required = COMMANDS[command]
    assert to_config(cls, build_parser().parse_args([command, *argv])) == cls(**required)


def test_evaluate_help_shows_each_flag_with_its_default(capsys):
    assert main(["evaluate", "--help"]) == 0
    out = " ".join(capsys.readouterr().out.split())  # argparse wraps lines
    for f, _ in options(EvalConfig):
        assert f"--{f.name.replace('_', '-')}" in out
    assert "--checkpoint DIR [DIR ...]" in out and "--pretrain-seeds" in out  # the explicit ones
    for text in ["env id (default MultiView-ButtonPress-v0)", "comma-separated run seeds (default 0)",
                 "frames between the two prompt frames of a latent action (default 8)", "(default bc)"]:  # fmt: skip
        assert text in out


def test_a_field_added_to_a_config_is_a_flag_with_its_help_default_and_choices(capsys):
    @dataclass
    class Toy:
        name: str = field(metadata=option("what to call it"))
        size: int = 3

    toy = dataclasses.make_dataclass("Toy2", [
        ("colour", str, field(default="red", metadata=option("paint (default %(default)s)", choices=("red", "blue")))),
        ("seeds", list[int], field(default_factory=lambda: [0, 1], metadata=option("seeds (default %(default)s)",
                                                                                   parse=INTS))),
        ("ratio", float | None, field(default=None, metadata=option("a number", flag="--frac"))),
        ("dry_run", bool, False),
        ("secret", dict, field(default_factory=dict, metadata=not_an_option("Python only"))),
    ], bases=(Toy,))  # fmt: skip
    p = argparse.ArgumentParser(prog="toy")
    add_options(p, toy)
    actions = _by_dest(p)
    assert "secret" not in actions
    assert actions["name"].required and actions["name"].option_strings == ["--name"]
    assert (actions["size"].type, actions["size"].default, actions["size"].help) == (int, 3, None)
    assert actions["colour"].choices == ("red", "blue") and actions["colour"].default == "red"
    assert actions["seeds"].default == "0,1"  # shown as one would type it
    assert actions["ratio"].option_strings == ["--frac"] and actions["ratio"].type is float
    assert actions["ratio"].metavar == "FRAC"
    assert isinstance(actions["dry_run"], argparse._StoreTrueAction)

    p.print_help()
    out = " ".join(capsys.readouterr().out.split())
    assert "--colour {red,blue} paint (default red)" in out and "seeds (default 0,1)" in out
    assert "--name NAME what to call it" in out and "--frac FRAC a number" in out and "--dry-run" in out

    cfg = to_config(toy, p.parse_args(["--name", "x", "--seeds", "4, 5", "--frac", "0.5", "--dry-run"]), secret={1: 2})
    assert cfg == toy(name="x", size=3, colour="red", seeds=[4, 5], ratio=0.5, dry_run=True, secret={1: 2})
    assert to_config(toy, p.parse_args(["--name", "x"])) == toy(name="x")
    with pytest.raises(SystemExit):
        p.parse_args(["--name", "x", "--colour", "green"])
    with pytest.raises(MvbenchError, match=r"^--seeds must be comma-separated integers, got '1,x'$"):
        to_config(toy, p.parse_args(["--name", "x", "--seeds", "1,x"]))


def test_a_field_no_command_line_can_give_is_refused_when_the_parser_is_built():
    @dataclass
    class Bad:
        views: list[str] = field(default_factory=list)

    with pytest.raises(TypeError, match=r"Bad\.views.*option\(parse=\.\.\.\)"):
        add_options(argparse.ArgumentParser(), Bad)

    @dataclass
    class BadDefault:
        seeds: list[int] = field(default_factory=lambda: [1, 2], metadata=option(parse=NAMES))  # reads back as strs

    with pytest.raises(TypeError, match="does not read back"):
        add_options(argparse.ArgumentParser(), BadDefault)


@pytest.mark.parametrize("argv, message", [
    (["evaluate", "--encoder", "random-cnn", "--seeds", "0,a"], "--seeds must be comma-separated integers, got '0,a'"),
    (["pretrain", "--encoder", "mae", "--dataset", "d", "--out", "o", "--snapshots", "5,x"],
     "--snapshots must be comma-separated integers, got '5,x'"),
    (["evaluate", "--encoder", "mae", "--pretrain-seeds", "1,b"],
     "--pretrain-seeds must be comma-separated integers, got '1,b'"),
    (["bench", "--threads", "two"], "bench: argument --threads: invalid int value: 'two'"),
    (["sweep", "x.yaml", "--backend", "slurm"], "sweep: argument --backend: invalid choice: 'slurm'"),
])  # fmt: skip
def test_a_bad_string_is_one_line(argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith(f"mvbench: error: {message}")
    assert list(tmp_path.iterdir()) == []


def test_the_converted_strings_are_the_configs_values():
    p = build_parser()
    cfg = to_config(PretrainConfig, p.parse_args(["pretrain", "--encoder", "mae", "--dataset", "d", "--out", "o",
                                                  "--snapshots", "10,20"]))  # fmt: skip
    assert cfg.snapshots == (10, 20)
    cfg = to_config(RenderConfig, p.parse_args(["render", "--views", "front, wrist,", "--video", ""]))
    assert (cfg.views, cfg.video) == (["front", "wrist"], None)
    cfg = to_config(ProbeConfig, p.parse_args(["probe", "--encoder", "pixels", "--json", "p.json"]))
    assert cfg.out == "p.json"
    cfg = to_config(BenchConfig, p.parse_args(["bench", "--threads", "2"]))
    assert cfg.render_threads == 2


def test_every_flag_the_docs_give_a_command_is_one_of_its_options(subparsers):
    flags = {name: {s for a in sp._actions for s in a.option_strings} for name, sp in subparsers.items()}
    checked = 0
    for path in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        text = path.read_text().replace("\\\n", " ")
        for m in re.finditer(r"mvbench ([a-z][a-z-]*)([^`\n|;&#]*)", text):
            if m.group(1) not in flags:
                continue
            for flag in re.findall(r"(?<![\w-])(--[a-z][a-z-]*)", m.group(2)):
                assert flag in flags[m.group(1)], f"{path.name}: `{m.group(0).strip()}`: no {flag}"
                checked += 1
    assert checked > 50


def _column_starts(lines: list[str], column: int) -> set[int]:
    """Where the ``column``-th column (0: the first) of each line starts."""
    return {[m.start() for m in re.finditer(r"(?:^|(?<= ))\S", line)][column] for line in lines}


def test_ls_encoders_columns_fit_the_longest_id(capsys, monkeypatch):
    import mvbench.encoders.registry as registry

    long_id = "a-plugin-with-a-very-long-encoder-id"
    known = {**registry.known_encoders(), long_id: "somewhere.far:Encoder"}
    monkeypatch.setattr(registry, "known_encoders", lambda: known)
    assert main(["ls", "encoders"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == len(known)
    (start,) = _column_starts(lines, 1)  # one column for the kind, one for the target
    assert start == len(long_id) + 1
    assert len(_column_starts(lines, 2)) == 1
    words = [ln.split() for ln in lines]
    assert [w[1] for w in words].count("plugin") == 1 and "vipila-self-view" in {w[0] for w in words}


@pytest.mark.parametrize("what", ["envs", "views", "jitter", "quality"])
def test_ls_columns_fit_their_longest_cell(what, capsys):
    assert main(["ls", what]) == 0
    lines = capsys.readouterr().out.splitlines()
    ids = [ln.split()[0] for ln in lines]
    (start,) = _column_starts(lines, 1)
    assert start == max(map(len, ids)) + 1
