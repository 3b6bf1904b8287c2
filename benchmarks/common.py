"""What every benchmark script does the same way: pin to one core, print and write its JSON."""

from __future__ import annotations

import json
import os
from pathlib import Path

from hpsp.platform.fileio import atomic_write_text


def pin_to_one_core() -> None:
    """Pins this process to one core (DESIGN.md section 7), where the OS allows it."""
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})


def emit(result: dict, out: Path | str | None) -> None:
    """Prints the result as JSON and, with ``out``, writes it there atomically."""
    text = json.dumps(result, indent=2)
    print(text)
    if out:
        atomic_write_text(Path(out), text + "\n")
