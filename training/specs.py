"""What every job's spec is made of: the error that names a field, and the markers and checks
its fields use.

A job (playing episodes, comparing, probing, rendering, training, imitating, pretraining) is a
function of one frozen dataclass, its spec, checked by the validation module
(``hpsp.platform.world.validation``) when it is made. A field is typed
``Annotated[type, Check(...), "what it is"]``: the string is its help, which the command line
shows (``hpsp.training.commands.options`` makes every option from the spec's fields); an
``Arg(...)`` marks a field given without a name (the scenario: ``POSITIONAL``) or names what
its value looks like (``Arg(metavar="SLOT=POLICY")``). What only the job can
check (a slot the scenario lacks, a folder that cannot be written) it refuses with a
``SpecError`` that names the field.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

from hpsp.platform.fileio import unwritable_reason
from hpsp.platform.world.validation import Check, Where, validate_fields


class SpecError(ValueError):
    """A spec's value refused by its job: ``field`` names the field (the command line shows it
    as its option), the message says what is wrong and what would do."""

    def __init__(self, field: str, message: str):
        super().__init__(f"{field}: {message}")
        self.field, self.message = field, message


@dataclass(frozen=True)
class Arg:
    """How a field reads on the command line: ``positional`` given without a name (``hpsp run
    SCENARIO``); ``metavar`` what its value looks like in the help (``SLOT=POLICY``)."""

    positional: bool = False
    metavar: str | None = None


POSITIONAL = Arg(positional=True)
SCENARIO_HELP = "a shipped scenario name or the path of a .toml file"
SLOTS_HELP = (
    "drive a slot (blue_0) or a slot group (red) with a policy: fsm, fsm:hard, fsm-clearer, "
    "fsm-defender:easy, scripted, random, idle, ckpt:PATH, model:NAME (repeatable)"
)


@dataclass(frozen=True)
class Backend:
    """Where a job's processes run."""

    backend: Annotated[
        str,
        Check(choices=("local", "ray")),
        "local processes or Ray actors (pip install 'hpsp[ray]')",
    ] = "local"
    address: Annotated[str, Arg(metavar="auto|HOST:PORT"),
                       "with backend ray: the cluster to join (none: start one on this "
                       "machine, listening on loopback only)"] | None = None  # fmt: skip

    def __post_init__(self):
        validate_fields(self, Where("Backend"))
        if self.backend != "ray" and self.address is not None:
            raise SpecError("address", "give it with backend ray")

    def start(self) -> None:
        """Connects to Ray for backend ray before any work, so that a missing install or a
        cluster that is not there costs nothing; SpecError names the field."""
        if self.backend != "ray":
            return
        from hpsp.platform.env.remote import init_ray, require_ray

        with refuse("backend", ImportError):
            require_ray()
        with refuse("address", ValueError, ConnectionError):
            init_ray(self.address)


LOCAL = Backend()  # local processes


def output_folder(path: Path, field: str = "out") -> Path:
    """Creates the folder ``path`` (and its parents) and checks that files can be written
    there; called before any work, so that a bad path costs nothing."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise SpecError(field, f"'{path}' is a file, not a folder")
    reason = unwritable_reason(path)
    if reason is not None:
        raise SpecError(field, f"'{path}' is not a folder that can be written: {reason}")
    return path


def new_output_folder(path: Path, field: str = "out") -> Path:
    """``output_folder`` for a run folder, which must be new or empty (no run is written over)."""
    path = output_folder(path, field)
    if any(path.iterdir()):
        raise SpecError(field, f"'{path}' is not empty: give a new or empty folder")
    return path


@contextlib.contextmanager
def refuse(field: str, *errors: type[Exception]) -> Iterator[None]:
    """Turns ``errors`` raised inside into a SpecError for ``field``: wrap only the call that
    checks what the user gave, so that the same type from a bug keeps its traceback."""
    try:
        yield
    except SpecError:
        raise
    except errors as e:
        raise SpecError(field, str(e)) from e
