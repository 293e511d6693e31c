"""What every command shares: the error type, the parser class, shared options, checks."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING, Any

from sim.errors import InputError
from sim.inputs import MAX_SEED
from study import choices

if TYPE_CHECKING:
    from study.identification.conventions import Conventions

#: What ``add_subparsers`` returns; each command module registers its parser on it.
Subparsers = argparse._SubParsersAction


class UsageError(InputError):
    """A problem with the user's command line; reported as one line, exit status 2."""


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr (exit status 2)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        """Print ``message`` as one line and exit with status 2."""
        self.exit(2, f"error: {message} (see {self.prog} --help)\n")


def one_convention(conventions: list[Conventions]) -> Conventions:
    """The single conventions preset of a command that takes one."""
    if len(conventions) != 1:
        raise UsageError("this command takes one --conventions preset; montecarlo takes a "
                         "comma-separated list")
    return conventions[0]


def convention_options(conv: Conventions) -> str:
    """The options that reproduce ``conv`` on the command line."""
    from study.identification.conventions import FIELDS, PRESETS

    if conv.name != "custom":
        return f"--conventions {conv.name}"
    values = " ".join(f"--{f.replace('_', '-')} {getattr(conv, f)}" for f in FIELDS)
    return f"--conventions {next(iter(PRESETS))} {values}"


def add_force(parser: argparse.ArgumentParser) -> None:
    """``--force``: replace an output that is not this command's own."""
    parser.add_argument("--force", action="store_true",
                        help="replace an existing output that is not this command's own "
                             "output for the same inputs")


def add_objective_argument(parser: argparse.ArgumentParser, default: str) -> None:
    """``--objective weighted|unweighted`` (see study.calibration.fit)."""
    from study.choices import OBJECTIVES

    parser.add_argument("--objective", choices=OBJECTIVES, default=default,
                        help="calibration objective: weighted (noise-weighted least squares) | "
                             "unweighted (the paper's plain sum of squared pose errors, m and "
                             "rad); default: %(default)s")


#: Largest pose count a command simulates or stacks (about 1 GB of blocks at 1e6 poses).
#: The gym environments ``env-eval`` and ``env-train`` offer.
ENV_IDS: tuple[str, ...] = ("posecal/PoseSelection-v0", "posecal/PoseSelection-v1",
                            "posecal/ActivePose-v0", "posecal/ActivePose-v1")

MAX_POSES = 1_000_000
#: Largest worker count (processes beyond this only add start-up time on one machine).
MAX_WORKERS = 256


def check_common(args: argparse.Namespace) -> None:
    """Checks every command shares: counts, seeds, workers, sizes (before any work)."""
    for name in ("poses", "repeats", "trials", "episodes"):
        value = getattr(args, name, None)
        if isinstance(value, int) and value <= 0:
            raise UsageError(f"--{name} must be a positive integer, got {value}")
    for name in ("poses", "verification", "sweep_pool"):
        value = getattr(args, name, None)
        if isinstance(value, int) and value > MAX_POSES:
            raise UsageError(f"--{name.replace('_', '-')} {value:,} is more than the "
                             f"{MAX_POSES:,} poses this machine can hold; use fewer")
    for name in ("seed", "replicate"):
        seed = getattr(args, name, None)
        if isinstance(seed, int) and not 0 <= seed <= MAX_SEED:
            raise UsageError(f"--{name} must be between 0 and 2^63 - 1, got {seed}")
    workers = getattr(args, "workers", None)
    if workers is not None and not 1 <= workers <= MAX_WORKERS:
        raise UsageError(f"--workers must be between 1 and {MAX_WORKERS}, got {workers}")
    out = getattr(args, "out", None)
    if isinstance(out, str) and not out.strip():
        raise UsageError("--out is empty; give a folder or file name")
    if "robot" in vars(args) and "measure" in vars(args) and args.robot is None:
        refuse_serial_options(args)


def refuse_serial_options(args: argparse.Namespace) -> None:
    """Without ``--robot`` (the platform) refuse the serial robots' options in one line.

    The platform's tracker measures its marker body's pose, its frames are its own and
    its tool point is its marker body's origin: the options would be ignored.
    """
    given = [f"--{name.replace('_', '-')}" for name in ("base", "tool", "tool_offset")
             if getattr(args, name, None) is not None]
    if getattr(args, "measure", "pose") != "pose":
        given.append(f"--measure {args.measure}")
    if given:
        verb = "is" if len(given) == 1 else "are"
        raise UsageError(f"{', '.join(given)} {verb} for a serial robot (--robot FILE or "
                         "NAME); the platform's tracker measures its marker body's pose")


def one_line(exc: BaseException) -> str:
    """An exception's message on one line (its type name if it has none)."""
    return " ".join(str(exc).split()) or type(exc).__name__


def add_convention_arguments(parser: argparse.ArgumentParser, several: bool = False) -> None:
    """The four convention options plus ``--conventions``, on every command with indices."""
    parser.add_argument(
        "--conventions", default=choices.DEFAULT_PRESET,
        metavar="PRESET" + (",..." if several else ""),
        help=("comma-separated presets, each evaluated on the same trials: "
              if several else "preset: ") + f"{'|'.join(choices.CONVENTION_PRESETS)} (default: "
        "%(default)s; paper = m, gram, none, none; raw = mm, singular, none, none; weighted = "
        "m, gram, noise, expected)")
    parser.add_argument("--length-unit", choices=choices.LENGTH_UNITS,
                        help="override the preset's unit of lengths in the blocks")
    parser.add_argument("--spectrum", choices=choices.SPECTRA,
                        help="override the preset's spectrum: singular (of J) | gram (of JᵀJ)")
    parser.add_argument("--row-weighting", choices=choices.ROW_WEIGHTINGS,
                        help="override the preset's row weighting")
    parser.add_argument("--column-scaling", choices=choices.COLUMN_SCALINGS,
                        help="override the preset's column scaling")


def refuse_conventions(args: argparse.Namespace, why: str) -> None:
    """One line if any convention option was given (``why``: what ignores them).

    The message names the options to drop: the overrides given, or ``--conventions`` when
    only the preset differs from the default.
    """
    from study.identification.conventions import FIELDS

    given = [f"--{f.replace('_', '-')}" for f in FIELDS if getattr(args, f, None) is not None]
    if args.conventions != choices.DEFAULT_PRESET or given:
        raise UsageError(f"{why}; drop {', '.join(given) or '--conventions'}")


def from_arguments(args: argparse.Namespace) -> list[Conventions]:
    """The conventions the parsed options ask for (one per preset, overrides applied)."""
    from study.identification.conventions import FIELDS, get_conventions, parse_presets

    overrides = {f: getattr(args, f, None) for f in FIELDS}
    return [get_conventions(c, **overrides) for c in parse_presets(args.conventions)]


def strict_json(value: Any) -> Any:
    """``value`` with every NaN or infinite number replaced by None (JSON's ``null``)."""
    import math

    import numpy as np

    if isinstance(value, dict):
        return {str(k): strict_json(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [strict_json(v) for v in value]
    if isinstance(value, np.ndarray):
        return strict_json(value.tolist())
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        return float(value) if math.isfinite(value) else None
    return value


def print_json(value: Any) -> None:
    """Print one strict JSON object: NaN and infinities are ``null`` (valid JSON, RFC 8259)."""
    import json

    print(json.dumps(strict_json(value), indent=2, allow_nan=False, default=str))
