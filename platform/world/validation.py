"""The one validation system for what users write: typed dataclasses, checked field by field.

A schema is a dataclass whose type hints say what each field takes (``bool``, ``int``,
``float``, ``str``, ``tuple[...]``, ``list[...]``, ``dict``, another dataclass, ``X | None``),
with ``Annotated[float, Check(0.0, 1.0)]`` for ranges, choices and list lengths. ``build``
makes an instance from a user's table (a TOML section, keyword arguments), ``validate_fields``
checks one in its ``__post_init__``. Every refusal has one shape: where (file and section,
table and entry, or nothing for keyword arguments), the key, what it accepts, the value given:
``mine.toml [[slots]] #0: key 'team' must be a string, got 1``. Scenarios, FSM profiles, world
parameters, ``CombatConfig``, plans read back from JSON and the material and weapon tables
(through ``tables.Field``) all go through it.

Why our own and not a library (measured on this 2-core VM, Python 3.11, pydantic 2.14.4,
msgspec 0.23.0; prototypes in each library declared the same scenario and profile schemas):

- Speed, validating the 3 shipped scenarios and 3 profiles 1,000 times from parsed TOML:
  ours 0.27-0.63 s, pydantic 0.037-0.070 s, msgspec 0.005-0.012 s (runs on a shared VM vary).
  Through ``load_scenario``/``load_profile`` from the files (ours): 1.4-2.3 s, of which TOML
  parsing alone is 0.8 s.
- Lines: the schemas are one line per field in all three. The machinery here is about 280
  lines, replacing about 140 of checks in four places; a library needs a layer mapping each of
  its error types onto our messages (the prototype's 25 lines for pydantic covered 4 of them).
- Messages: ours name where, key, what is accepted and the value. Pydantic gives one bound of
  a range (``ge`` or ``le``) and "Input should be ..."; msgspec gives "Expected `int` >= 1 -
  at `$.slots[0].count`" and never the value given.
- Types: ``1`` for a bool or ``"4"`` for an int are refused by ours and msgspec; pydantic
  refuses them only in strict mode, which then refuses TOML's lists for tuples. Non-finite
  floats: ours refuse by default, pydantic with ``allow_inf_nan=False``, msgspec has no option.
- Dependency: none; pydantic and pydantic-core are 9.6 MB and 95 ms to import and build these
  schemas; msgspec 0.7 MB and 4 ms.

The libraries validate 7-50 times faster, but a file's validation costs 0.05-0.1 ms against
0.13 ms to parse its TOML and 150-280 ms to build its world, so speed decides nothing here;
what users read does, and both libraries would need a translation layer per error type to
give today's messages (the range both ends, the value, our section names). The load timing:
``python -m timeit -s "from hpsp.platform.env.scenario import load_scenario as s; from
hpsp.agents.fsm.profiles import load_profile as p" "for n in ('arena-deathmatch',
'building-clearance', 'shooting-range'): s(n)" "for n in ('easy', 'normal', 'hard'): p(n)"``.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Annotated, Any, NoReturn, TypeVar

T = TypeVar("T")
SHOWN_CHARS = 120  # a value longer than this is cut short in messages


# eq=False: typing caches Annotated[...] by its metadata's equality, and Check(0, 100) == Check(0.0,
# 100.0), so with value equality one field's hint could hand out another's bounds (and wording).
@dataclass(frozen=True, eq=False)
class Check:
    """What a value must be besides its type, given as ``Annotated[type, Check(...)]``.

    Numbers (a list's numbers too) must lie in ``[low, high]`` (``(low, high]`` with
    ``low_open``) and be finite; strings (a list's strings too) must be one of ``choices`` when
    given; a list must hold ``min_items`` to ``max_items`` items.
    """

    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False
    choices: tuple = ()
    min_items: int = 0
    max_items: int | None = None

    def span(self) -> str:
        """The range as users read it: ``in [1, 8]``, ``in (0, 3600]``, ``>= 0``; "" for none."""
        low_finite, high_finite = math.isfinite(self.low), math.isfinite(self.high)
        if low_finite and high_finite:
            return f"in {'(' if self.low_open else '['}{self.low}, {self.high}]"
        if low_finite:
            return f"{'>' if self.low_open else '>='} {self.low}"
        return f"<= {self.high}" if high_finite else ""

    def holds(self, number: float) -> bool:
        above = number > self.low if self.low_open else number >= self.low
        return above and number <= self.high


NO_CHECK = Check()


@dataclass(frozen=True)
class Where:
    """Where values come from, for error messages: a file and its section, or keyword arguments.

    Attributes:
        place: ``"mine.toml [rewards]"``, ``"table 'materials', entry 'concrete'"``; "" for the
            keyword arguments of a Python call, whose messages name the bare parameter.
        noun: what a key is called there: key, field, parameter.
        error: the ValueError subclass raised (ScenarioError, TableError, ...).
    """

    place: str = ""
    noun: str = "parameter"
    error: type[ValueError] = ValueError

    def within(self, suffix: str) -> Where:
        """A section of this place: ``where.within(" [observation]")``."""
        return dataclasses.replace(self, place=self.place + suffix)

    def label(self, key: str) -> str:
        return f"{self.noun} '{key}'" if self.place else key

    def fail(self, message: str) -> NoReturn:
        raise self.error(f"{self.place}: {message}" if self.place else message)

    def bad(self, key: str, accepted: str, value: Any) -> NoReturn:
        self.fail(f"{self.label(key)} must be {accepted}, got {_show(value)}")


def _show(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= SHOWN_CHARS else text[: SHOWN_CHARS - 4] + " ..."


@dataclass(frozen=True)
class ValueSpec:
    """One field's type hint taken apart: the type, its Check and whether None is allowed."""

    kind: Any
    check: Check
    optional: bool
    extras: tuple = ()  # the hint's other Annotated extras (a command line's help, ...)


@dataclass(frozen=True)
class FieldSpec:
    """One field of a schema: its name, its ValueSpec and whether the user must give it."""

    name: str
    spec: ValueSpec
    required: bool


@cache
def _spec(hint: Any) -> ValueSpec:
    optional = False
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if len(args) != 1:
            raise TypeError(f"unsupported type hint {hint!r}: only `X | None` unions are checked")
        hint, optional = args[0], True
    check, extras = NO_CHECK, ()
    if typing.get_origin(hint) is Annotated:
        hint, *extras = typing.get_args(hint)
        check = next((e for e in extras if isinstance(e, Check)), NO_CHECK)
    return ValueSpec(hint, check, optional, tuple(e for e in extras if e is not check))


@cache
def schema(cls: type) -> tuple[FieldSpec, ...]:
    """The fields of dataclass ``cls`` with their types and checks (resolved once per class)."""
    hints = typing.get_type_hints(cls, include_extras=True)
    return tuple(
        FieldSpec(
            f.name,
            _spec(hints[f.name]),
            f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING,
        )
        for f in dataclasses.fields(cls)
        if f.init
    )


def field_spec(name: str, hint: Any, required: bool = True) -> FieldSpec:
    """A field given outside a dataclass (the columns of ``tables.load_table``)."""
    return FieldSpec(name, _spec(hint), required)


def build(cls: type[T], values: Any, where: Where, **given: Any) -> T:
    """An instance of dataclass ``cls`` from a user's table, every field checked and converted.

    Args:
        cls: the dataclass; its type hints (with ``Annotated[..., Check(...)]``) are the schema.
        values: the user's table (a TOML section, keyword arguments).
        where: names the source in error messages.
        **given: fields the program fills in (a row's name), not the user.

    Raises:
        where.error: a missing, unknown or malformed key, naming it, what it accepts and the
            value given. Integers stand for floats; lists for tuples.
    """
    fields = tuple(f for f in schema(cls) if f.name not in given)
    return cls(**check_fields(values, fields, where), **given)


def validate_fields(obj: Any, where: Where) -> None:
    """Checks a dataclass instance in its ``__post_init__``, storing the converted values."""
    fields = schema(type(obj))
    values = {f.name: getattr(obj, f.name) for f in fields}
    for name, value in check_fields(values, fields, where).items():
        object.__setattr__(obj, name, value)


def check_fields(values: Any, fields: tuple[FieldSpec, ...], where: Where) -> dict[str, Any]:
    """The checked, converted values of a table following ``fields`` (see ``build``)."""
    if not isinstance(values, Mapping):
        where.fail(f"expected a table of {where.noun}s, got {_show(values)}")
    known = [f.name for f in fields]
    for key in values:
        if key not in known:
            where.fail(f"unknown {where.noun} '{key}'; known {where.noun}s: {known}")
    out = {}
    for f in fields:
        if f.name in values:
            out[f.name] = check_value(values[f.name], f.spec, where, f.name)
        elif f.required:
            where.fail(f"missing {where.noun} '{f.name}'")
    return out


def check_value(value: Any, spec: ValueSpec, where: Where, key: str) -> Any:
    """One value checked against its spec and converted (int to float, list to tuple)."""
    if value is None and spec.optional:
        return None
    kind, check = spec.kind, spec.check
    if kind in _SCALARS:
        if not _is(value, kind) or (check.choices and value not in check.choices):
            where.bad(key, _accepted(spec), value)
        if kind in (int, float) and not check.holds(value):
            where.bad(key, check.span() + (" or None" if spec.optional else ""), value)
        return float(value) if kind is float else value
    origin = typing.get_origin(kind)
    if origin in (tuple, list):
        return _check_items(value, spec, where, key)
    if kind in (dict, Mapping) or origin in (dict, Mapping):
        if not isinstance(value, Mapping):
            where.bad(key, _accepted(spec), value)
        return dict(value)
    if dataclasses.is_dataclass(kind):
        if isinstance(value, kind):
            return value
        if not isinstance(value, Mapping):
            where.bad(key, _accepted(spec), value)
        return build(kind, value, where.within(f" [{key}]"))
    if kind is not Any and not isinstance(value, kind):
        where.bad(key, _accepted(spec), value)
    return value


_SCALARS = (bool, int, float, str)


def check_number(name: str, value: Any, low: float, high: float, integer: bool = False) -> None:
    """Refuses a keyword argument outside ``[low, high]`` (or not an integer), naming it."""
    spec = ValueSpec(int if integer else float, Check(low, high), False)
    check_value(value, spec, Where(), name)


def _is(value: Any, kind: type) -> bool:
    if kind is bool:
        return isinstance(value, bool)
    if isinstance(value, bool):
        return False  # True is an int to Python, never a number to a user
    if kind is float:
        return isinstance(value, int | float) and math.isfinite(value)
    return isinstance(value, kind)


def _check_items(value: Any, spec: ValueSpec, where: Where, key: str) -> tuple | list:
    args = typing.get_args(spec.kind)
    check = spec.check
    if not isinstance(value, list | tuple):
        where.bad(key, _accepted(spec), value)
    if _fixed(spec.kind):
        item_kinds = args
        count_ok = len(value) == len(args)
    else:
        item_kinds = (args[0],) * len(value)
        count_ok = check.min_items <= len(value) <= (check.max_items or math.inf)
    if not count_ok:
        where.bad(key, _accepted(spec), value)
    out = []
    for i, (item, kind) in enumerate(zip(value, item_kinds, strict=True)):
        item_spec = _spec(kind)
        if item_spec.check is NO_CHECK:  # the list's Check is its items' Check
            item_spec = dataclasses.replace(item_spec, check=check)
        if dataclasses.is_dataclass(item_spec.kind):
            if isinstance(item, item_spec.kind):
                out.append(item)
            elif isinstance(item, Mapping):
                out.append(build(item_spec.kind, item, where.within(f" [[{key}]] #{i}")))
            else:
                where.bad(key, _accepted(spec), value)
            continue
        if not _is(item, item_spec.kind):
            where.bad(key, _accepted(spec), value)
        if item_spec.check.choices and item not in item_spec.check.choices:
            where.bad(key, f"names from {list(item_spec.check.choices)}", item)
        if item_spec.kind in (int, float) and not item_spec.check.holds(item):
            where.bad(key, _accepted(spec), value)
        out.append(float(item) if item_spec.kind is float else item)
    return out if typing.get_origin(spec.kind) is list else tuple(out)


def _fixed(kind: Any) -> bool:
    """Whether a ``tuple[...]`` hint gives one type per item (not ``tuple[X, ...]``, ``list``)."""
    args = typing.get_args(kind)
    return typing.get_origin(kind) is tuple and not (len(args) == 2 and args[1] is Ellipsis)


def _accepted(spec: ValueSpec) -> str:
    """What a value of ``spec`` must be, as a user reads it: "an integer in [1, 8]"."""
    kind, check = spec.kind, spec.check
    origin = typing.get_origin(kind)
    if origin in (tuple, list):
        args = typing.get_args(kind)
        item = _spec(args[0])
        if _fixed(kind):
            count = f"{len(args)} "
        elif check.max_items is not None and check.max_items == check.min_items:
            count = f"{check.min_items} "
        elif check.min_items:
            count = f"{check.min_items} or more "
        else:
            count = ""
        text = f"a list of {count}{_plural(item.kind, check)}"
    elif kind in (dict, Mapping) or origin in (dict, Mapping) or dataclasses.is_dataclass(kind):
        text = "a table"
    elif kind is str:
        text = f"one of {list(check.choices)}" if check.choices else "a string"
    elif kind is float:
        text = f"a number {check.span()}" if check.span() else "a finite number"
    elif kind is int:
        text = f"an integer {check.span()}" if check.span() else "an integer"
    elif kind is bool:
        text = "true or false"
    else:
        text = f"a {getattr(kind, '__name__', kind)}"
    return text + (" or None" if spec.optional else "")


def _plural(kind: Any, check: Check) -> str:
    if kind is float:
        return f"numbers {check.span()}" if check.span() else "finite numbers"
    if kind is str:
        return "strings"
    if dataclasses.is_dataclass(kind):
        return "tables"
    if kind is int:
        return f"integers {check.span()}" if check.span() else "integers"
    return "booleans" if kind is bool else f"{getattr(kind, '__name__', kind)} values"


def read_toml(path: Path, what: str, error: type[ValueError]) -> dict[str, Any]:
    """A TOML file's tables, or one ``error`` naming the file for anything that stops reading.

    Args:
        path: the file.
        what: how messages name it ("scenario file", "table 'materials', file").
        error: the ValueError subclass to raise.
    """
    if not path.is_file():
        raise error(f"{what} '{path}' is not a file")
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except tomllib.TOMLDecodeError as e:
        raise error(f"{what} '{path}' is not valid TOML: {e}") from None
    except UnicodeDecodeError as e:
        raise error(f"{what} '{path}' is not UTF-8 text, as TOML must be: {e}") from None
    except RecursionError:
        raise error(f"{what} '{path}' nests arrays or tables too deeply to read") from None
    except OSError as e:
        raise error(f"{what} '{path}' cannot be read: {e.strerror}") from None
