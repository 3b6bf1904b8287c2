"""The hpsp command line: ``hpsp <command> --help`` for each command."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from hpsp.training.commands import COMMAND_MODULES, UsageError
from hpsp.training.specs import SpecError


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hpsp",
        description="hpsp: a MuJoCo simulation platform for close-quarters combat agents.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(f"hpsp.training.commands.{name}").register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``hpsp`` console script. Bad input exits 2 with a one-line error.

    Bad input is a ``UsageError`` or a job's ``SpecError`` (argparse's own errors exit 2 too);
    anything else is a bug and keeps its traceback.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (UsageError, SpecError) as e:
        print(f"{args.prog}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
