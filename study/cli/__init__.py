"""Command line: ``python -m study COMMAND ...``. Only this package prints.

Each command lives in its own module beside its parser (``add_parser(sub)`` and
``run(args)``); :func:`main` maps the library's errors to one line and an exit status.
"""

from __future__ import annotations

import os

# headless rendering; must be chosen before MuJoCo is first imported
os.environ.setdefault("MUJOCO_GL", "egl")

import argparse
import logging
import sys
from collections.abc import Callable, Sequence

import numpy as np

from sim.errors import PosecalError
from study.cli import (
    bench,
    blocks,
    calibrate,
    env_eval,
    env_train,
    export,
    import_logs,
    import_ndi,
    model,
    montecarlo,
    plan,
    render,
    reproduce,
    select,
    simulate,
    verify,
)
from study.cli.common import Parser, check_common, one_line

#: The commands in the order ``--help`` lists them.
COMMANDS = (model, blocks, plan, select, simulate, calibrate, export, verify, reproduce,
            montecarlo, env_eval, env_train, import_ndi, import_logs, render, bench)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    parser = Parser(
        prog="python -m study",
        description="Kinematic calibration and pose-selection study harness "
                    "(Horne & Notash 4-DOF wire-actuated manipulator).")
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress details")
    parser.add_argument("--debug", action="store_true",
                        help="show the full traceback of an internal error")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                                parser_class=Parser)
    for command in COMMANDS:
        command.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:          # usage errors print one line and exit 2; --help 0
        return int(exc.code or 0)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    np.set_printoptions(suppress=True)
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        check_common(args)
        return func(args)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except (PosecalError, ValueError, FileNotFoundError, RuntimeError) as exc:
        # PosecalError is the library's own; ValueError and RuntimeError are what numpy,
        # scipy and argparse-level checks raise for input a user can fix
        print(f"error: {one_line(exc)}", file=sys.stderr)
        return 2
    except BrokenPipeError:                      # `... | head` closed stdout: not an error
        _silence_stdout()
        return 141                               # 128 + SIGPIPE, as Unix tools end
    except OSError as exc:                       # permissions, full disk, path is a file ...
        where = f" ({exc.filename})" if getattr(exc, "filename", None) else ""
        print(f"error: {exc.strerror or exc}{where}; check the path and its permissions",
              file=sys.stderr)
        return 2
    except MemoryError:
        print("error: not enough memory for this size; use fewer poses, subsets or trials",
              file=sys.stderr)
        return 2
    except Exception as exc:                     # a bug of ours, not the user's
        if args.debug:
            raise
        print(f"error: internal error ({type(exc).__name__}: {one_line(exc)}); run with "
              "--debug for the traceback and please report it", file=sys.stderr)
        return 1


def _silence_stdout() -> None:
    """Point stdout at /dev/null, so the interpreter's final flush does not fail again."""
    import os

    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):               # no real stdout (captured): nothing to do
        pass
