"""Command-line commands of the method: train, label, evaluate."""
from __future__ import annotations

import argparse


def add_commands(commands: argparse._SubParsersAction) -> None:
    """Register the method's subcommands on the `autolabel` parser."""


def run(args: argparse.Namespace) -> int:
    """Run a parsed command; errors are one clear line and a non-zero exit code."""
    return args.handler(args)
