"""The `autolabel` console script: the method's commands plus the service's."""
from __future__ import annotations

import argparse
import sys

from autolabel import cli as method_cli


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="autolabel", description="Label motion-capture markers.")
    commands = parser.add_subparsers(dest="command", required=True)
    method_cli.add_commands(commands)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return method_cli.run(args)


if __name__ == "__main__":
    sys.exit(main())
