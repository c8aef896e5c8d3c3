"""The ``lvnav`` command: one entry point for the offline tools of every lvnav package.

Each package registers its subcommands in the ``lvnav.commands`` entry-point group
(see its ``setup.py``), so this module never imports a package above ``lvnav_sim``:

    'lvnav.commands': ['budget = lvnav_fusion.cli.budget:register']

A registered object is a callable ``register(subparsers) -> None`` that adds one
subparser and sets ``func`` (a callable taking the parsed ``argparse.Namespace`` and
returning an exit code) with ``parser.set_defaults(func=...)``; it may also set
``errors``, a tuple of its package's error classes (``set_defaults(func=...,
errors=(LvnavFusionError,))``). Those, every lvnav_sim error (``LvnavSimError``: bags,
configuration, resources, road maps, trajectories) and the OS errors of a missing or
unreadable file end the command with one line on stderr, ``lvnav COMMAND: <what is
wrong>``, and exit code 2 (:data:`EXIT_CODES`). Any other exception is a bug and keeps
its traceback.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from importlib.metadata import EntryPoint, entry_points
from typing import NoReturn

from lvnav_sim.errors import LvnavSimError, one_line

ENTRY_POINT_GROUP = 'lvnav.commands'

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2
#: The exit codes of every lvnav command (also in ``lvnav --help`` and docs/bags.md).
EXIT_CODES = {
    EXIT_OK: 'done',
    EXIT_FAILED: 'the command ran but part of the work failed (e.g. sweep points)',
    EXIT_BAD_INPUT: 'bad arguments, configuration or input file (missing, damaged, '
                    'wrong format); one line on stderr names it',
}
#: OS errors that mean "this path cannot be used", not a bug.
FILE_ERRORS: tuple[type[OSError], ...] = (
    FileNotFoundError, FileExistsError, IsADirectoryError, NotADirectoryError,
    PermissionError)


class Parser(argparse.ArgumentParser):
    """argparse, with a usage error on one line: ``PROG: error: MESSAGE (PROG --help)``,
    exit code 2. Subcommand parsers are of this class too."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_BAD_INPUT, f'{self.prog}: error: {one_line(message)} '
                                  f'(see {self.prog} --help)\n')


def finite_float(text: str) -> float:
    """argparse ``type=``: a finite number."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a number') from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f'{text!r} is not a finite number')
    return value


def seconds(text: str) -> float:
    """argparse ``type=``: a finite time in seconds, >= 0."""
    value = finite_float(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f'{text} s is negative; give a time >= 0 s')
    return value


def positive(text: str) -> float:
    """argparse ``type=``: a finite number > 0 (a standard deviation, a length)."""
    value = finite_float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f'{text} is not > 0')
    return value


def _commands() -> dict[str, EntryPoint]:
    """The registered subcommands' entry points by name (the first of a name: the same
    package may be visible twice on sys.path)."""
    out: dict[str, EntryPoint] = {}
    for entry in sorted(entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name):
        out.setdefault(entry.name, entry)
    return out


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """Build the top-level parser. With ``argv`` naming a registered subcommand first,
    only that one is loaded (a subcommand's module imports its package: all of them
    cost every command ~1 s); otherwise (``--help``, no or an unknown command) all."""
    commands = _commands()
    first = next(iter(argv), None) if argv else None
    wanted = [first] if first in commands else sorted(commands)
    parser = Parser(
        prog='lvnav',
        description='lvnav: land-vehicle navigation (GPS / dead reckoning) '
        'simulation, fusion, error budgets and map-matching.',
        epilog='exit codes: ' + '; '.join(f'{k} {v}' for k, v in EXIT_CODES.items()),
    )
    subparsers = parser.add_subparsers(dest='command', metavar='COMMAND')
    for name in wanted:
        commands[name].load()(subparsers)
    return parser


def input_errors(args: argparse.Namespace) -> tuple[type[BaseException], ...]:
    """The exceptions that are the user's bad input, not a bug: lvnav_sim's own errors
    (:class:`~lvnav_sim.errors.LvnavSimError`: bags, configuration, resources, road maps,
    trajectories), :data:`FILE_ERRORS`, and the ``errors`` the subcommand declared."""
    return (LvnavSimError, *FILE_ERRORS, *getattr(args, 'errors', ()))


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``lvnav COMMAND ...``; returns the process exit code (:data:`EXIT_CODES`)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    if getattr(args, 'func', None) is None:
        parser.print_help()
        return EXIT_BAD_INPUT
    errors = input_errors(args)
    try:
        return int(args.func(args) or 0)
    except errors as exc:
        print(f'lvnav {args.command}: {one_line(exc)}', file=sys.stderr, flush=True)
        return EXIT_BAD_INPUT


if __name__ == '__main__':
    sys.exit(main())
