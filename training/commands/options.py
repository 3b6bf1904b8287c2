"""Command-line options made from a job's spec (``hpsp.training.specs``): one rule for all.

Every field of a spec is one argument, its help, default, range and choices read from the
field (``Annotated[type, Check(...), "help"]``):

- a field marked ``POSITIONAL`` is given without a name (``SCENARIO``);
- every other is an option named after the field, ``-`` for ``_``: ``eval_every_frames`` is
  ``--eval-every-frames``; a trailing ``_`` (a Python keyword, ``in_``) is dropped;
- a flag (bool) off by default is ``--NAME``; one on by default is ``--no-NAME``, a leading
  ``use_`` dropped (``use_audio`` is ``--no-audio``);
- a table (dict) is given as KEY=VALUE, once per key, with the option in the singular
  (``slots``: ``--slot red=fsm``; ``rewards``: ``--reward timeout=-2``);
- a list (tuple) is one option, its items comma separated (``--inputs rgb,audio``).

An option left out keeps the spec's default (or a preset's). A value the spec refuses is
refused with the option's name (``as_options``).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import functools
import math
import re
import typing
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hpsp.platform.world.validation import Check, schema
from hpsp.training.commands import UsageError
from hpsp.training.specs import Arg, SpecError


@dataclass(frozen=True)
class Argument:
    """One field of a spec as the command line has it."""

    field: str
    flag: str  # "--lr", "--no-audio", or the field for a positional
    kind: Any  # the field's type, None and Annotated taken off
    check: Check
    help: str
    default: Any
    arg: Arg


def option_name(field: str, kind: Any = None, default: Any = None) -> str:
    """The option of ``field`` (of type ``kind``, default ``default``) under the module's rule."""
    name = field.rstrip("_")
    if kind is bool and default is True:
        return "--no-" + name.removeprefix("use_").replace("_", "-")
    if _is_table(kind):
        name = name.removesuffix("s")
    return "--" + name.replace("_", "-")


@functools.cache
def arguments(cls: type) -> tuple[Argument, ...]:
    """The arguments of spec ``cls``, in field order."""
    defaults = {f.name: _default(f) for f in dataclasses.fields(cls)}
    out = []
    for f in schema(cls):
        extras = f.spec.extras
        arg = next((e for e in extras if isinstance(e, Arg)), Arg())
        text = next((e for e in extras if isinstance(e, str)), "")
        kind, default = f.spec.kind, defaults[f.name]
        flag = f.name if arg.positional else option_name(f.name, kind, default)
        out.append(Argument(f.name, flag, kind, f.spec.check, text, default, arg))
    return tuple(out)


def add_options(
    parser: argparse.ArgumentParser | argparse._ArgumentGroup,
    cls: type,
    *,
    skip: tuple[str, ...] = (),
) -> None:
    """Adds an argument for every field of spec ``cls`` but ``skip``."""
    for a in arguments(cls):
        if a.field in skip:
            continue
        default = a.default
        if a.arg.positional:
            required = a.default is dataclasses.MISSING
            parser.add_argument(a.field, metavar=a.field.upper(), nargs=None if required else "?",
                                default=None, help=_help(a, default))  # fmt: skip
            continue
        common = {"dest": a.field, "default": None, "help": _help(a, default),
                  "required": a.default is dataclasses.MISSING}  # fmt: skip
        if a.kind is bool:
            parser.add_argument(a.flag, action="store_const", const=not default, **common)
        elif _is_table(a.kind):
            metavar = a.arg.metavar or "KEY=VALUE"
            parser.add_argument(a.flag, action="append", metavar=metavar, **common)
        elif _is_list(a.kind):
            parser.add_argument(a.flag, metavar=a.arg.metavar or "A[,B]", **common)
        else:
            kind = a.kind if a.kind in (int, float, str, Path) else str
            parser.add_argument(a.flag, type=kind, choices=a.check.choices or None,
                                metavar=a.arg.metavar, **common)  # fmt: skip


def given(cls: type, args: argparse.Namespace) -> dict[str, Any]:
    """The values the command line gave for spec ``cls``'s fields, converted: tables as dicts,
    lists as tuples. Fields left out are absent."""
    out: dict[str, Any] = {}
    for a in arguments(cls):
        value = getattr(args, a.field, None)
        if value is None:
            continue
        if _is_table(a.kind):
            value = _table(a, value)
        elif _is_list(a.kind):
            value = _items(a, value)
        out[a.field] = value
    return out


def make_spec(cls: type, args: argparse.Namespace, base: dict | None = None, **fixed: Any):
    """Spec ``cls`` from ``base`` (a preset), what the command line gave and ``fixed`` (which
    win, in that order); a refused value is a UsageError naming its option."""
    with as_options(cls):
        return cls(**(dict(base or {}) | given(cls, args) | fixed))


@contextlib.contextmanager
def as_options(*classes: type, flags: dict[str, str] | None = None) -> Iterator[None]:
    """Turns a SpecError (or a spec's ValueError naming its parameter) about a field of
    ``classes`` into a UsageError naming the field's option; ``flags`` names the options of a
    job's other arguments ({"out": "--out"})."""
    flags = {a.field: a.flag for cls in classes for a in arguments(cls)} | (flags or {})
    try:
        yield
    except SpecError as e:
        if e.field not in flags:
            raise  # another spec's field: an outer as_options names it
        raise UsageError(f"{flags[e.field]}: {e.message}") from e
    except ValueError as e:
        if isinstance(e, UsageError):
            raise
        named = re.search(r"parameter '(\w+)'", str(e))
        if named is None or named.group(1) not in flags:
            raise
        raise UsageError(f"{flags[named.group(1)]}: {e}") from e


def _table(a: Argument, items: list[str]) -> dict[str, Any]:
    """``KEY=VALUE`` items as a dict, each value of the table's value type."""
    value_kind = (typing.get_args(a.kind) or (str, str))[1]
    metavar = a.arg.metavar or "KEY=VALUE"
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        try:
            if not (sep and key.strip() and value.strip()):
                raise ValueError(item)
            out[key.strip()] = value_kind(value.strip())
        except ValueError:
            raise UsageError(f"{a.flag} must be {metavar}, got '{item}'") from None
    return out


def _items(a: Argument, text: str) -> tuple:
    """A comma separated list as a tuple, each item of the list's item type."""
    kinds = [k for k in typing.get_args(a.kind) if k is not Ellipsis] or [str]
    items = [item.strip() for item in text.split(",") if item.strip()]
    try:
        return tuple(
            (kinds[i] if i < len(kinds) else kinds[-1])(item) for i, item in enumerate(items)
        )
    except ValueError:
        raise UsageError(f"{a.flag} must be {a.arg.metavar or 'A[,B]'}, got '{text}'") from None


def _help(a: Argument, default: Any) -> str:
    """The field's help with its range, choices and default."""
    parts = [a.help] if a.help else []
    check = a.check
    if check.high >= 1e9:  # a bound no one meets: the range is its lower end
        check = dataclasses.replace(check, high=math.inf)
    span = check.span() if a.kind in (int, float) else ""
    if span:
        parts.append(span.replace(".0,", ",").replace(".0]", "]"))
    shown = _shown(a, default)
    if shown is not None and not (shown == "none" and "none" in a.help):
        parts.append(f"default {shown}")
    text = parts[0] if parts else ""
    rest = ", ".join(parts[1:])
    return f"{text} ({rest})" if text and rest else text or rest


def _shown(a: Argument, default: Any) -> str | None:
    if default is dataclasses.MISSING or a.kind is bool:
        return None
    if default is None:
        return "none"
    if isinstance(default, float):
        return f"{default:g}"
    if isinstance(default, int):
        return f"{default:,}" if default >= 10_000 else str(default)
    if isinstance(default, dict | tuple | list):
        return ",".join(map(str, default)) if default else "none"
    return str(default) if default != "" else "none"


def _default(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return dataclasses.MISSING


def _is_table(kind: Any) -> bool:
    return kind is dict or typing.get_origin(kind) is dict


def _is_list(kind: Any) -> bool:
    return typing.get_origin(kind) in (tuple, list)
