"""The ``chester-qp`` command line."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from .errors import ChesterError


def _info(args: argparse.Namespace) -> int:
    from .robot import Chester

    print(Chester().describe())
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``chester-qp`` and its sub-commands."""
    parser = argparse.ArgumentParser(
        prog="chester-qp",
        description="QP-based task-priority control of Chester, the snowboarding SpotMicro.",
    )
    commands = parser.add_subparsers(dest="command", metavar="COMMAND")
    info = commands.add_parser("info", help="print the model's joints, limits and frames")
    info.set_defaults(handler=_info)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``chester-qp``; returns the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "handler", None):
        parser.print_help()
        return 0
    try:
        return args.handler(args)
    except ChesterError as error:
        print(f"chester-qp: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
