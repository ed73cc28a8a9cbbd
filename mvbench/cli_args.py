"""A command's options from its config dataclass: fields -> argparse options, and parsed args -> the config.

Every field of a config is an option of its command, ``--field-name`` (underscores as dashes), with the
field's default; a field without a default is required. ``field(metadata=option(...))`` says the rest:

    @dataclass
    class EvalConfig:
        encoder: str = field(metadata=option("encoder id (`mvbench ls encoders`)"))
        demos: int = field(default=50, metadata=option("expert demos to train on (default %(default)s)"))
        seeds: list[int] = field(default_factory=lambda: [0], metadata=option("run seeds", parse=INTS))
        checkpoint: str | None = field(default=None, metadata=not_an_option("why, and where it is read instead"))

    add_options(subparser, EvalConfig)            # mvbench/cli.py, in build_parser
    cfg = to_config(EvalConfig, args)             # in the command, after parse_args

An ``int`` or ``float`` field (or ``| None``) is read with that type by argparse (a bad number is argparse's
one-line error); a ``str`` field as it is; a ``bool`` field is a switch (``store_true``); any other type
needs a :class:`Converter` (``parse=``), which :func:`to_config` applies to the string the command line
gave, raising :class:`~mvbench.errors.MvbenchError` (``--seeds must be comma-separated integers, got 'a'``).
Help texts may use argparse's ``%(default)s``; a converted field's default is shown in its command-line form.
"""

from __future__ import annotations

import argparse
import dataclasses
import types
import typing
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from mvbench.errors import MvbenchError

KEY = "mvbench.cli"
"""The key of a field's :class:`Option` in its ``metadata``."""


@dataclass(frozen=True)
class Converter:
    """Command-line text -> a field's value; a ``ValueError`` becomes ``<flag> must be <expects>, got <text>``."""

    parse: Callable[[str], Any]
    expects: str
    """What the text must be, for the error: ``comma-separated integers``."""

    def __call__(self, flag: str, text: str) -> Any:
        try:
            return self.parse(text)
        except MvbenchError:
            raise  # already says what is wrong
        except ValueError:
            raise MvbenchError(f"{flag} must be {self.expects}, got {text!r}") from None


def _names(text: str) -> list[str]:
    return [v.strip() for v in text.split(",") if v.strip()]


def _ints(text: str) -> list[int]:
    return [int(x) for x in text.split(",") if x.strip()]


NAMES = Converter(_names, "comma-separated names")
"""``front, left,`` -> ``["front", "left"]`` (``""``: ``[]``, which the command refuses with its own message)."""
INTS = Converter(_ints, "comma-separated integers")
"""``0,1,2`` -> ``[0, 1, 2]``."""
INT_TUPLE = Converter(lambda text: tuple(_ints(text)), INTS.expects)
"""``100,200`` -> ``(100, 200)``."""
EMPTY_IS_NONE = Converter(lambda text: text or None, "a path, or '' for none")
"""``''`` -> ``None`` (``--video ''``: no video), anything else as it is."""


# help texts of options that several commands share
ENV_HELP = "env id (default %(default)s; see `mvbench ls envs`)"
VIEWS_HELP = "comma-separated view names (default: all of the env's)"
QUALITY_HELP = "render quality: fast (default) or full"
ENCODER_HELP = "encoder id (`mvbench ls encoders`), module:Class or file.py:Class"


@dataclass(frozen=True)
class Option:
    """How a config field is read from the command line (:func:`option`, :func:`not_an_option`)."""

    help: str | None = None
    flag: str | None = None
    """The option's name where it is not ``--field-name`` (probe's ``out`` is ``--json``)."""
    choices: tuple | None = None
    """A fixed set of values argparse itself checks (a set a library validates with its own message: leave out)."""
    parse: Converter | None = None
    metavar: str | None = None
    required: bool | None = None
    """None: required exactly when the field has no default (``--out`` of collect is required on the command
    line although the Python API has a default)."""
    positional: bool = False
    excluded: str | None = None
    """Why the field is not an option (and which explicit option, if any, sets it instead)."""


def option(help: str | None = None, **kw) -> dict:
    """``field(metadata=option("what it does", flag=..., choices=..., parse=..., metavar=..., required=...))``."""
    return {KEY: Option(help, **kw)}


def not_an_option(why: str) -> dict:
    """``field(metadata=not_an_option("why"))``: the field is set from Python only, or by an explicit option."""
    return {KEY: Option(excluded=why)}


def options(cls) -> list[tuple[dataclasses.Field, Option]]:
    """The fields of ``cls`` that are options, each with its :class:`Option` (the default one where it has none)."""
    pairs = [(f, f.metadata.get(KEY, Option())) for f in dataclasses.fields(cls)]
    return [(f, opt) for f, opt in pairs if opt.excluded is None]


def flag(f: dataclasses.Field, opt: Option) -> str:
    return opt.flag or "--" + f.name.replace("_", "-")


def _default(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return dataclasses.MISSING


def _base_type(hint) -> type:
    """``int | None`` -> int; ``list[str] | None`` -> list; ``str`` -> str."""
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        hint = args[0] if len(args) == 1 else hint
    return typing.get_origin(hint) or hint


def _command_line_form(value: Any) -> Any:
    """A converted field's default as one would type it (what ``--help`` shows and the converter reads back)."""
    return ",".join(map(str, value)) if isinstance(value, (list, tuple)) else value


def add_options(parser: argparse.ArgumentParser, cls, explicit: dict[str, Callable] | None = None) -> None:
    """Add an option for every field of the config dataclass ``cls`` that is one (:func:`options`).

    ``explicit`` maps a field's name to a function of the parser that adds options written by hand, where that
    field stands (so that ``--help`` lists them in the dataclass's order; the field itself may be one of them)."""
    hints, explicit = typing.get_type_hints(cls), explicit or {}
    if set(explicit) - set(hints):
        raise TypeError(f"{cls.__name__} has no field {sorted(set(explicit) - set(hints))}")
    for f in dataclasses.fields(cls):
        if f.name in explicit:
            explicit[f.name](parser)
        opt = f.metadata.get(KEY, Option())
        if opt.excluded is None:
            name, kw = _argument(cls.__name__, f, opt, hints[f.name])
            parser.add_argument(name, **kw)


def _argument(owner: str, f: dataclasses.Field, opt: Option, hint) -> tuple[str, dict]:
    """``add_argument``'s name and keywords for field ``f`` of the config named ``owner``."""
    default, kw, base = _default(f), {"help": opt.help}, _base_type(hint)
    if opt.parse is not None:
        typed, default = default, _command_line_form(default)
        if isinstance(default, str) and opt.parse(flag(f, opt), default) != typed:
            raise TypeError(f"{owner}.{f.name}: the default {typed!r} does not read back from {default!r}")
    elif base is bool:
        if default is not False:
            raise TypeError(f"{owner}.{f.name}: a switch (bool) must default to False")
        kw["action"] = "store_true"
    elif base in (int, float):
        kw["type"] = base
    elif base is not str:
        raise TypeError(f"{owner}.{f.name}: a {hint} field needs option(parse=...) or not_an_option(...)")
    if opt.choices is not None:
        kw["choices"] = opt.choices
    if opt.metavar is not None or (opt.flag and base is not bool):  # argparse's own would be the field's name
        kw["metavar"] = opt.metavar or flag(f, opt).lstrip("-").replace("-", "_").upper()
    if opt.positional:
        if default is not dataclasses.MISSING:
            raise TypeError(f"{owner}.{f.name}: a positional argument has no default")
        return f.name, kw
    kw["required"] = opt.required if opt.required is not None else default is dataclasses.MISSING
    if not kw["required"]:
        kw["default"] = default
    return flag(f, opt), {"dest": f.name, **kw}


def to_config(cls, args: argparse.Namespace, **given):
    """The config ``cls`` from parsed ``args`` (its converters applied to the strings), with ``given`` fields
    (those set by explicit options) on top. A bad string raises :class:`~mvbench.errors.MvbenchError`."""
    values = {}
    for f, opt in options(cls):
        if f.name in given:
            continue
        value = getattr(args, f.name)
        values[f.name] = opt.parse(flag(f, opt), value) if opt.parse is not None and isinstance(value, str) else value
    return cls(**values, **given)
