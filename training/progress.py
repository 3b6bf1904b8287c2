"""The progress bar of every long job: tqdm on standard error, redrawn at most every 10 s when
that is not a terminal (a pipe or a log file gets a line per redraw, not one per update)."""

from __future__ import annotations

import sys
from typing import Any

from tqdm import tqdm

PIPE_INTERVAL_S = 10.0


def progress_bar(iterable: Any = None, *, progress: bool = True, **kwargs: Any) -> tqdm:
    """A tqdm bar (``kwargs`` as tqdm takes them), off without ``progress``."""
    if not sys.stderr.isatty():
        kwargs.setdefault("mininterval", PIPE_INTERVAL_S)
    return tqdm(iterable, disable=not progress, **kwargs)
