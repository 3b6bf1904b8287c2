"""Subcommands of the hpsp command line; each module has ``register(subparsers)``."""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator
from pathlib import Path

# Order shown in `hpsp --help`. Each name is a module here with a register() function.
COMMAND_MODULES = (
    "demo",
    "run",
    "render",
    "compare",
    "probe",
    "pretrain",
    "imitate",
    "train",
    "plot",
    "experiment",
    "world",
    "sound",
)


class UsageError(ValueError):
    """Bad input to a command; the CLI prints the message (which names the option) and exits 2.

    Only this type reads as bad input: any other exception is a bug and shows its traceback.
    """


def check_number(option: str, value: float, low: float, high: float = math.inf) -> None:
    """Refuses ``value`` outside ``[low, high]`` (or not finite) with the option's name."""
    if not (math.isfinite(value) and low <= value <= high):
        accepted = f"in [{low:g}, {high:g}]" if math.isfinite(high) else f"at least {low:g}"
        raise UsageError(f"{option} must be {accepted}, got {value:g}")


@contextlib.contextmanager
def refused_as(option: str | None, *errors: type[Exception]) -> Iterator[None]:
    """Turns the validation errors ``errors`` raised inside into a UsageError for ``option``.

    Wrap only the call that validates what the user gave, so that the same error type from
    elsewhere (a bug) keeps its traceback.
    """
    try:
        yield
    except errors as e:
        raise UsageError(f"{option}: {e}" if option else str(e)) from e


def output_dir(path: Path, option: str = "--out") -> Path:
    """Creates the folder ``path`` (and its parents) and checks that files can be written there.

    Called before any work, so that a bad path costs nothing.
    """
    from hpsp.training.specs import output_folder

    return _named(option, output_folder, path)


def new_output_dir(path: Path, option: str = "--out") -> Path:
    """``output_dir`` for a run folder, which must be new or empty (no run is written over)."""
    from hpsp.training.specs import new_output_folder

    return _named(option, new_output_folder, path)


def _named(option: str, check, path: Path) -> Path:
    """``check(path)``, its SpecError a UsageError naming ``option``."""
    from hpsp.training.specs import SpecError

    try:
        return check(path)
    except SpecError as e:
        raise UsageError(f"{option}: {e.message}") from e
