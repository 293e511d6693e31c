"""``python -m study select``: select poses from blocks (a .npy file or a data set folder)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from sim.parameters import DEFAULT_MODEL, MODELS
from study.cli.common import (
    Subparsers,
    UsageError,
    add_force,
    one_convention,
    one_line,
    print_json,
)

if TYPE_CHECKING:
    from study.selection.core import SelectionResult




def add_parser(sub: Subparsers) -> None:
    """Register the command's parser on the subparsers ``sub``."""
    from study.choices import ACCURACY_CRITERIA, CRITERIA, SEARCHES, WORST_CASE_CRITERIA
    from study.cli.common import add_convention_arguments

    p = sub.add_parser(
        "select", help="choose calibration poses by an observability index",
        description="Choose k poses from per-pose identification Jacobian blocks, from a "
                    ".npy file (used as given) or a data set folder (blocks at nominal).")
    p.add_argument("dataset", nargs="?", help="data set folder with poses.csv")
    p.add_argument("--blocks", metavar="FILE.npy",
                   help="float array (n_poses, rows_per_pose, n_params)")
    p.add_argument("-k", type=int, required=True, help="number of poses to select")
    p.add_argument("--criterion", default="O1", type=str.upper,
                   choices=[*CRITERIA, *ACCURACY_CRITERIA, *WORST_CASE_CRITERIA, "ALL"],
                   help="index to maximise, or 'all' (exhaustive, elimination, exact: every "
                        "index in one JSON object), or IA / GA: the predicted mean / worst "
                        "pose error over the workspace (or --region) to minimise (default: "
                        "%(default)s)")
    p.add_argument("--region", metavar="FILE.csv",
                   help="IA, GA: the joint values to predict the error at (a column per "
                        "joint, <joint>_deg|_rad|_mm|_m: the platform's j1_deg ... j5_deg; "
                        "default: where calibrate scores accuracy)")
    p.add_argument("--rotation-weight", type=float, default=None, metavar="MM_PER_DEG",
                   help="IA, GA: mm of translation error that weigh as 1 deg of rotation "
                        "(default: 1; 0 = translation only)")
    p.add_argument("--search", default="elimination", choices=SEARCHES,
                   help="search (default: %(default)s)")
    p.add_argument("--iterations", type=int, default=100,
                   help="random subsets drawn by --search random (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="seed of the numpy Generator")
    add_convention_arguments(p)
    p.add_argument("--model", choices=sorted(MODELS),
                   help=f"the platform's parameters of the blocks computed from a data set "
                        f"(default: {DEFAULT_MODEL}); a serial robot's columns are its base "
                        "set and it refuses --model")
    p.add_argument("--no-bound", action="store_true",
                   help="skip the certified relaxation bound (O1, O3, O5)")
    p.add_argument("--export-blocks", metavar="FILE.npy", help="also write the blocks used")
    p.add_argument("--time-limit", type=float, default=60.0,
                   help="exact: stop after this many seconds with the certified gap "
                        "(default: %(default)g)")
    p.add_argument("--node-limit", type=int, default=None,
                   help="exact: stop after this many branch-and-bound nodes")
    p.add_argument("--starts", type=int, default=1,
                   help="greedy, exchange: independent seeded starts, best kept (default: 1)")
    p.add_argument("--start", choices=("greedy", "relaxation"), default="greedy",
                   help="exchange: start from the greedy subset or the convex relaxation's "
                        "k largest weights (default: %(default)s)")
    p.add_argument("--max-subsets", type=float, default=1e9,
                   help="refuse an exhaustive search over more subsets (default: %(default)g, "
                        "about 1.5 h)")
    add_force(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def _load_blocks(path: str) -> np.ndarray:
    from sim.inputs import MAX_BLOCKS_BYTES, input_file

    try:
        arr = np.load(input_file(path, "blocks file", MAX_BLOCKS_BYTES), allow_pickle=False)
    except FileNotFoundError:
        raise UsageError(f"blocks file {path!r} not found") from None
    except (ValueError, OSError, EOFError) as exc:
        raise UsageError(f"blocks file {path!r} is not a readable .npy array "
                         f"({one_line(exc)})") from None
    if not isinstance(arr, np.ndarray) or arr.ndim != 3:
        shape = getattr(arr, "shape", None)
        raise UsageError(f"blocks file {path!r} must hold an array of shape (n_poses, "
                         f"rows_per_pose, n_params), got shape {shape}")
    from study.selection import check_blocks

    try:
        return check_blocks(arr)
    except ValueError as exc:
        raise UsageError(f"blocks file {path!r}: {exc}") from None


def run(args: argparse.Namespace) -> int:
    """Select poses from blocks (a .npy file or a data set folder)."""
    from sim.outputs import check_output_file, output_file
    from study.cli.common import from_arguments
    from study.cli.search_options import search_options
    from study.selection import select

    criterion = args.criterion                   # checked by the parser (choices)
    if criterion in ("IA", "GA"):
        from study.cli.select_accuracy import run_accuracy

        return run_accuracy(args)
    if args.region is not None or args.rotation_weight is not None:
        raise UsageError("--region and --rotation-weight belong to --criterion IA or GA")
    conv = one_convention(from_arguments(args))
    if args.blocks and args.dataset:
        raise UsageError("give either --blocks FILE.npy or a data set folder, not both")
    if args.blocks:
        blocks, source = _load_blocks(args.blocks), args.blocks
        if (args.length_unit or args.row_weighting or args.column_scaling) is not None:
            raise UsageError("--length-unit, --row-weighting and --column-scaling apply to "
                             "blocks the harness computes from a data set; blocks from "
                             "--blocks are used as given (only --spectrum applies)")
        conventions = {"name": "as given", "length_unit": "as given",
                       "spectrum": conv.spectrum, "row_weighting": "as given",
                       "column_scaling": "as given"}
    elif args.dataset:
        from study.identification.dataset_blocks import dataset_blocks

        pool = dataset_blocks(args.dataset, model=args.model, conventions=conv)
        blocks, source, conventions = pool.blocks, args.dataset, conv.to_dict()
    else:
        raise UsageError("no input: give --blocks FILE.npy or a data set folder")
    if args.iterations < 1:
        raise UsageError(f"--iterations must be >= 1, got {args.iterations}")
    read = _inputs_of(args)
    if args.export_blocks is not None:
        check_output_file(args.export_blocks, args.force, read)
    rng = np.random.default_rng(args.seed)
    options = search_options(args)
    results: dict[str, SelectionResult | str]
    if criterion == "ALL":
        results = _all_criteria(args, blocks, conv.spectrum, rng, options)
    else:
        results = {criterion: select(blocks, args.k, criterion, args.search, rng=rng,
                                     iterations=args.iterations, spectrum=conv.spectrum,
                                     with_bound=not args.no_bound, progress=not args.json,
                                     **options)}
    if args.export_blocks is not None:
        with output_file(args.export_blocks, args.force, read) as staging:
            np.save(staging, blocks)
    extra = {"source": source, "conventions": conventions, "seed": args.seed}
    if args.json:
        if criterion == "ALL":
            body = {"results": {c: r.to_dict() if not isinstance(r, str) else {"skipped": r}
                                for c, r in results.items()}, **extra}
        else:
            only = results[criterion]
            assert not isinstance(only, str)
            body = {**only.to_dict(), **extra}
        print_json(body)
        return 0
    print(f"{args.search} search, {args.k} of {len(blocks)} poses from {source}; "
          + ", ".join(f"{k} {v}" for k, v in conventions.items()))
    for name, result in results.items():
        if isinstance(result, str):
            print(f"  {name}: skipped ({result})")
            continue
        _print_result(name, result)
    if args.export_blocks:
        print(f"  blocks written to {args.export_blocks} (shape {blocks.shape})")
    return 0


def _inputs_of(args: argparse.Namespace) -> tuple[Path, ...]:
    """The files this run reads (``--export-blocks`` must not write over one of them)."""
    if args.blocks:
        return (Path(args.blocks),)
    folder = Path(args.dataset)
    return tuple(folder / name for name in ("poses.csv", "verification.csv", "robot.json",
                                            "truth.json"))


def _all_criteria(args: argparse.Namespace, blocks: np.ndarray, spectrum: str,
                  rng: np.random.Generator, options: dict[str, Any]
                  ) -> dict[str, SelectionResult | str]:
    """Every criterion's result for ``--criterion all`` (exhaustive: one pass for all)."""
    from study.identification.indices import CRITERIA
    from study.selection import BOUNDED_CRITERIA, Problem, exhaustive_all, select

    if args.search not in ("exhaustive", "elimination", "exact"):
        raise UsageError(f"--criterion all works with --search exhaustive, elimination or "
                         f"exact, not {args.search}")
    if args.search == "exhaustive":
        found = exhaustive_all(Problem(blocks, "O1", spectrum), args.k, progress=not args.json,
                               **options)
        return dict(found)
    out: dict[str, SelectionResult | str] = {}
    for c in CRITERIA:
        if args.search == "exact" and c not in BOUNDED_CRITERIA:
            out[c] = (f"exact search needs a concave criterion ({', '.join(BOUNDED_CRITERIA)});"
                      f" use --search exhaustive for {c}")
            continue
        out[c] = select(blocks, args.k, c, args.search, rng=rng, iterations=args.iterations,
                        spectrum=spectrum, with_bound=not args.no_bound,
                        progress=not args.json, **options)
    return out


def _print_result(criterion: str, result: SelectionResult) -> None:
    out = result.to_dict()
    print(f"  {criterion}: value {result.value:.6g} (rank {result.rank})"
          + (f", certified bound {result.bound:.6g}, gap {100 * result.gap:.3g} %"
             if result.gap is not None else ""))
    if result.search == "exact":
        info = result.info
        print(f"    {'proved optimal' if info['exact'] else 'stopped by ' + info['stopped_by']}"
              f" after {info['nodes']} nodes ({info['fixed']} poses fixed by reduced costs); "
              f"certified gap {100 * info['gap']:.3g} %")
    print(f"    selected (0-based): {out['selected']}")
    label = "removed in order" if result.search == "elimination" else "not selected"
    print(f"    {label} (0-based): {out['removed']}")
    print(f"    {result.seconds * 1e3:.1f} ms, {result.evaluations} spectra evaluated")
