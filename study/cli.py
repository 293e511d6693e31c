"""Command line: ``python -m study COMMAND ...``. Only this module prints."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Callable, Sequence

import numpy as np
import pandas as pd

from sim.parameters import DEFAULT_MODEL, MODELS, Parameters, get_model


class UsageError(Exception):
    """A problem with the user's input; reported as one line, exit status 2."""


def _model_table(model_name: str) -> pd.DataFrame:
    m = get_model(model_name)
    nominal = Parameters.nominal()
    return pd.DataFrame({
        "name": m.parameter_names,
        "unit": [s.unit for s in m.specs],
        "nominal": [round(nominal[s.name] * s.display_factor, 6) for s in m.specs],
        "group": [s.group for s in m.specs],
        "meaning": [s.description for s in m.specs],
    })


def cmd_model(args: argparse.Namespace) -> int:
    """Print the parameter table and the identifiability result of a calibration model."""
    from study.identifiability import analyse

    report = analyse(args.model, n_poses=args.poses, seed=args.seed)
    table = _model_table(args.model)
    if args.json:
        out = {
            "model": report.model.name,
            "n_parameters": report.model.n_parameters,
            "rank": report.rank,
            "full_column_rank": report.full_column_rank,
            "identifiable_full": report.identifiable_full,
            "n_chain_parameters": len(Parameters.nominal().vector),
            "n_poses": report.n_poses,
            "identifiable_set": list(report.identifiable_set),
            "dropped": [{"name": d.name, "equivalent_to": d.combination}
                        for d in report.dropped],
            "parameters": table[["name", "unit", "nominal"]].to_dict(orient="records"),
        }
        print(json.dumps(out, indent=2))
        return 0
    m = report.model
    print(f"Calibration model '{m.name}': {m.description}")
    print(f"{m.n_parameters} parameters (lengths in mm, angles in deg; internal units mm, rad)\n")
    print(table.to_markdown(index=False))
    sv = report.model_singular_values
    print(f"\nIdentifiability over {report.n_poses} random poses in the joint ranges "
          "(stacked Jacobian at nominal, unit-norm columns):")
    print(f"  rank of '{m.name}': {report.rank} of {m.n_parameters} "
          f"({'full column rank' if report.full_column_rank else 'RANK DEFICIENT'}); "
          f"condition number {sv[0] / sv[-1]:.3g}")
    print(f"  rank of the over-parameterised chain: {report.identifiable_full} of "
          f"{len(Parameters.nominal().vector)}")
    print("  dropped by the preference-order QR (and what reproduces their column):")
    for d in report.dropped:
        combo = ", ".join(f"{v:+.3f}*{k}" for k, v in d.combination.items())
        print(f"    {d.name:8s} = {combo}")
    print(f"  residual gap kept/dropped: {report.residual_gap:.1e}")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    """Run a benchmark and print medians and ratios."""
    from study.bench import BENCHMARKS

    result = BENCHMARKS[args.target](repeats=args.repeats)
    if args.json:
        print(json.dumps({"name": result.name, "rows": result.rows, "notes": result.notes},
                         indent=2, default=float))
        return 0
    print(f"benchmark: {result.name}")
    for row in result.rows:
        print(f"  {row['case']}")
        print(f"    median {row['median_s'] * 1e3:.3f} ms | reference median "
              f"{row['reference_median_s'] * 1e3:.1f} ms | ratio {row['speedup']:.0f}x | "
              f"target {row['target']}: {'met' if row['meets_target'] else 'NOT met'}")
    for note in result.notes:
        print(f"  note: {note}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    from study.bench import BENCHMARKS

    parser = argparse.ArgumentParser(
        prog="python -m study",
        description="Kinematic calibration and pose-selection study harness "
                    "(Horne & Notash 4-DOF wire-actuated manipulator).")
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress details")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("model", help="parameter table and identifiability of a model",
                       description="Print the calibration model's parameters (name, unit, "
                                   "nominal) and its identifiability over random poses.")
    p.add_argument("--model", choices=sorted(MODELS), default=DEFAULT_MODEL,
                   help="calibration model (default: %(default)s)")
    p.add_argument("--poses", type=int, default=200,
                   help="random poses stacked for the rank test (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="seed of the random poses")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_model)

    p = sub.add_parser("bench", help="speed benchmarks (medians, ratio to a reference)",
                       description="Time a part of the harness against a plain reference "
                                   "measured in the same run.")
    p.add_argument("target", choices=sorted(BENCHMARKS), help="what to benchmark")
    p.add_argument("--repeats", type=int, default=21, help="timed repeats (median is shown)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_bench)
    return parser


def _check_common(args: argparse.Namespace) -> None:
    for name in ("poses", "repeats"):
        value = getattr(args, name, None)
        if value is not None and value <= 0:
            raise UsageError(f"--{name} must be a positive integer, got {value}")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    np.set_printoptions(suppress=True)
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        _check_common(args)
        return func(args)
    except (UsageError, ValueError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
